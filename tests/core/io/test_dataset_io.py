from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.coords import to_bng
from core.errors import DataError
from core.io.dataset import bundled_demo_path, read_dataset, write_dataset
from core.records.incidents import as_text, first_row_of
from tests.conftest import DATA

TINY = DATA / "datasets" / "tiny"


@pytest.fixture
def tiny_dir(tmp_path: Path) -> Path:
    dest = tmp_path / "tiny"
    shutil.copytree(TINY, dest)
    return dest


def edit(folder: Path, table: str, change: Callable[[pd.DataFrame], pd.DataFrame]) -> None:
    path = folder / f"{table}.csv"
    change(pd.read_csv(path, dtype=str, keep_default_na=False)).to_csv(path, index=False)


def test_reads_the_tiny_data_set() -> None:
    ds = read_dataset(TINY)
    assert len(ds.incidents) == 2 and len(ds.responses) == 3
    inc = ds.incidents.set_index("incident_id")
    assert inc.loc["I1", "ccg"] == "haringey" and inc.loc["I2", "ccg"] == "city-and-hackney"
    assert inc.loc["I2", "category"] == "green2"  # case-insensitive
    assert str(inc["call_time"].dtype) == "datetime64[ns, UTC]"
    assert ds.responses["conveyed"].tolist() == [False, True, False]
    assert ds.responses["hospital_id"].tolist()[1] == "RAL01" and pd.isna(ds.responses["hospital_id"][0])
    assert ds.meta.synthetic is False and ds.meta.name == "tiny"


def test_naive_times_are_london_local(tiny_dir: Path) -> None:
    """Winter: local = UTC. Summer: 08:30 BST is 07:30Z. Offsets are honoured."""

    def summer(df: pd.DataFrame) -> pd.DataFrame:
        return df.assign(call_time=["2016-07-04T08:30:00", "2016-07-04T09:30:00+02:00"])

    edit(tiny_dir, "incidents", summer)
    edit(
        tiny_dir,
        "responses",
        lambda df: df.assign(
            dispatch_time=["2016-07-04T08:31:00", "2016-07-04T08:31:30", "2016-07-04T08:31:00Z"],
            arrival_time=["2016-07-04T08:37:00", "2016-07-04T08:36:00", "2016-07-04T08:45:00Z"],
            clear_time=["2016-07-04T09:00:00", "2016-07-04T09:00:30", "2016-07-04T09:30:00Z"],
        ),
    )
    ds = read_dataset(tiny_dir)
    assert ds.incidents["call_time"].dt.strftime("%H:%M").tolist() == ["07:30", "07:30"]


def test_easting_northing_locations(tiny_dir: Path) -> None:
    inc = pd.read_csv(tiny_dir / "incidents.csv")
    x, y = to_bng(inc["lat"], inc["lon"])
    inc = inc.drop(columns=["lat", "lon"]).assign(easting=np.round(x, -2), northing=np.round(y, -2))
    inc.to_csv(tiny_dir / "incidents.csv", index=False)
    ds = read_dataset(tiny_dir)
    assert np.allclose(ds.incidents["lat"], [51.58, 51.52], atol=0.001)


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_round_trip(tmp_path: Path, fmt: str) -> None:
    ds = read_dataset(TINY)
    write_dataset(ds, tmp_path / fmt, fmt=fmt)
    back = read_dataset(tmp_path / fmt)
    for table in ("incidents", "responses", "vehicles", "stations", "hospitals"):
        pd.testing.assert_frame_equal(back.table(table), ds.table(table), check_dtype=False, obj=table)
    # a CSV copy and a Parquet copy of the same data read back equal
    other = "csv" if fmt == "parquet" else "parquet"
    write_dataset(back, tmp_path / other, fmt=other)
    again = read_dataset(tmp_path / other)
    pd.testing.assert_frame_equal(again.responses, back.responses, check_dtype=False)


BAD_CASES = [
    (
        "incidents",
        lambda df: df.assign(incident_id=["I1", ""]),
        r"incidents\.csv row 2 \(line 3\), field 'incident_id': is empty",
    ),
    (
        "incidents",
        lambda df: df.assign(incident_id=["I1", "I1"]),
        r"incidents\.csv row 2 \(line 3\), field 'incident_id': 'I1' already appears in row 1",
    ),
    (
        "incidents",
        lambda df: df.assign(call_time=["2016-01-04T08:00:00", "half past nine"]),
        r"incidents\.csv row 2 \(line 3\), field 'call_time': 'half past nine' is not an ISO date-time",
    ),
    (
        "incidents",
        lambda df: df.assign(category=["red2", "purple"]),
        r"field 'category': 'purple' is not a category",
    ),
    (
        "incidents",
        lambda df: df.assign(lat=["51.58", "52.2053"], lon=["-0.11", "0.1218"]),
        r"incidents\.csv row 2 \(line 3\), field 'lat/lon': \(52\.20530, 0\.12180\) is outside London",
    ),
    ("incidents", lambda df: df.assign(lat=["51.58", "north"]), r"field 'lat': 'north' is not a number"),
    ("incidents", lambda df: df.drop(columns=["category"]), r"incidents\.csv: missing column 'category'"),
    (
        "responses",
        lambda df: df.assign(vehicle_id=["F1", "A9", "A1"]),
        r"responses\.csv row 2 \(line 3\), field 'vehicle_id': 'A9' is not in vehicles\.csv",
    ),
    (
        "responses",
        lambda df: df.assign(incident_id=["I1", "I1", "I7"]),
        r"field 'incident_id': 'I7' is not in incidents\.csv",
    ),
    (
        "responses",
        lambda df: df.assign(
            arrival_time=["2016-01-04T07:59:00", "2016-01-04T08:06:00", "2016-01-04T09:45:00Z"]
        ),
        r"responses\.csv row 1 \(line 2\), field 'arrival_time': "
        r"2016-01-04 07:59:00Z is before the dispatch \(08:01:00Z\)",
    ),
    (
        "responses",
        lambda df: df.assign(
            dispatch_time=["2016-01-04T07:50:00", "2016-01-04T08:01:30", "2016-01-04T09:31:00Z"]
        ),
        r"field 'dispatch_time': 2016-01-04 07:50:00Z is before the call \(08:00:00Z\)",
    ),
    (
        "responses",
        lambda df: df.assign(
            clear_time=["2016-01-04T08:05:00", "2016-01-04T09:10:00", "2016-01-04T10:30:00Z"]
        ),
        r"field 'clear_time': 2016-01-04 08:05:00Z is before the arrival",
    ),
    (
        "responses",
        lambda df: df.assign(vehicle_type=["AEU", "AEU", "AEU"]),
        r"field 'vehicle_type': 'AEU' but vehicles\.csv says 'FRU'",
    ),
    (
        "responses",
        lambda df: df.assign(hospital_id=["", "", ""]),
        r"responses\.csv row 2 \(line 3\), field 'hospital_id': is empty but the patient was conveyed",
    ),
    (
        "responses",
        lambda df: df.assign(
            dispatch_time=["2016-01-04T08:01:00", "2016-01-04T08:01:30", "2016-01-04T09:00:00Z"]
        ),
        r"responses\.csv row 3 \(line 4\), field 'dispatch_time': "
        r"vehicle 'A1' is in two jobs at once: dispatched while still on the job of row 2",
    ),
    (
        "responses",
        lambda df: df.assign(conveyed=["0", "maybe", "0"]),
        r"field 'conveyed': 'maybe' is not 0 or 1",
    ),
    (
        "vehicles",
        lambda df: df.assign(home_station_id=["hornsey", "mars"]),
        r"vehicles\.csv row 2 \(line 3\), field 'home_station_id': 'mars' is not in stations\.csv",
    ),
    (
        "vehicles",
        lambda df: df.assign(vehicle_type=["AEU", "BIKE"]),
        r"field 'vehicle_type': 'BIKE' is not AEU or FRU",
    ),
    (
        "stations",
        lambda df: df.assign(lat=["51.5904", "51.30"], lon=["-0.1097", "-0.75"]),
        r"stations\.csv row 2 \(line 3\), field 'lat/lon'.*outside London",
    ),
]


@pytest.mark.parametrize(("table", "change", "message"), BAD_CASES)
def test_each_bad_input_names_file_row_and_field(
    tiny_dir: Path, table: str, change: Callable[[pd.DataFrame], pd.DataFrame], message: str
) -> None:
    edit(tiny_dir, table, change)
    with pytest.raises(DataError, match=message) as err:
        read_dataset(tiny_dir)
    assert "nothing was loaded" in str(err.value)


def test_a_missing_id_is_empty_not_a_repeat_nor_a_dangling_reference(tiny_dir: Path) -> None:
    """Repeats and references are tested on the candidate rows only: blanks must still be just "is empty"."""
    edit(tiny_dir, "incidents", lambda df: df.assign(incident_id=["", ""]))
    edit(tiny_dir, "responses", lambda df: df.assign(vehicle_id=["", "A1", ""]))
    with pytest.raises(DataError) as err:
        read_dataset(tiny_dir)
    text = str(err.value)
    assert text.count("field 'incident_id': is empty") == 2
    assert text.count("field 'vehicle_id': is empty") == 2
    assert "already appears" not in text
    assert "'vehicle_id': None" not in text and "None is not in" not in text


def test_every_problem_is_reported_at_once(tiny_dir: Path) -> None:
    edit(tiny_dir, "incidents", lambda df: df.assign(category=["red9", "purple"]))
    edit(tiny_dir, "vehicles", lambda df: df.assign(vehicle_type=["AEU", "BIKE"]))
    with pytest.raises(DataError) as err:
        read_dataset(tiny_dir)
    text = str(err.value)
    assert "3 problem(s)" in text
    assert "'red9'" in text and "'purple'" in text and "'BIKE'" in text


def test_missing_files_and_folders(tiny_dir: Path, tmp_path: Path) -> None:
    (tiny_dir / "hospitals.csv").unlink()
    with pytest.raises(DataError, match=r"hospitals\.csv: missing: no hospitals\.parquet or hospitals\.csv"):
        read_dataset(tiny_dir)
    with pytest.raises(DataError, match="not a data set folder"):
        read_dataset(tmp_path / "nowhere")


def test_parquet_errors_name_the_parquet_file(tmp_path: Path) -> None:
    ds = read_dataset(TINY)
    write_dataset(ds, tmp_path / "p")
    frame = pd.read_parquet(tmp_path / "p" / "vehicles.parquet")
    frame.loc[1, "vehicle_type"] = "BIKE"
    frame.to_parquet(tmp_path / "p" / "vehicles.parquet", index=False)
    with pytest.raises(
        DataError, match=r"vehicles\.parquet row 2, field 'vehicle_type': 'BIKE' is not AEU or FRU"
    ):
        read_dataset(tmp_path / "p")


def test_the_fingerprint_follows_the_content_not_the_file(tmp_path: Path) -> None:
    demo = read_dataset(bundled_demo_path())
    write_dataset(demo, tmp_path / "csv", fmt="csv")
    again = read_dataset(tmp_path / "csv")
    assert again.fingerprint() == demo.fingerprint()  # the same data, read from CSV instead of Parquet
    # a folder edited in place: one recorded dispatch point moved by 100 m; same name, counts and times
    r = again.responses.copy()
    r.loc[5, "dispatch_lat"] += 0.001
    moved = dataclasses.replace(again, responses=r)
    assert moved.fingerprint() != demo.fingerprint()
    write_dataset(moved, tmp_path / "csv", fmt="csv")  # the file edited: a worker reading it sees new content
    edited = read_dataset(tmp_path / "csv").fingerprint()
    assert edited != demo.fingerprint() and edited == read_dataset(tmp_path / "csv").fingerprint()


def test_synthetic_as_text_is_read_as_what_it_says(tmp_path: Path) -> None:
    folder = tmp_path / "tiny"
    shutil.copytree(DATA / "datasets" / "tiny", folder)
    (folder / "dataset.json").write_text('{"name": "x", "synthetic": "false"}')
    assert read_dataset(folder).meta.synthetic is False  # a string "false" is not SYNTHETIC
    (folder / "dataset.json").write_text('{"name": "x", "synthetic": "true"}')
    assert read_dataset(folder).meta.synthetic is True


_IDS = st.one_of(st.none(), st.just(float("nan")), st.sampled_from(["a", "b", "c", "1", ""]), st.just(1))


@given(st.lists(_IDS, max_size=12), st.lists(_IDS, max_size=12))
def test_first_row_of_is_the_first_occurrence_or_minus_one(values: list[object], among: list[object]) -> None:
    def missing(x: object) -> bool:
        return x is None or x != x

    want = [
        -1 if missing(v) else next((i for i, a in enumerate(among) if not missing(a) and a == v), -1)
        for v in values
    ]
    assert first_row_of(values, among).tolist() == want


@given(st.lists(_IDS, max_size=12), st.sampled_from([object, "str"]))
def test_ids_as_text_are_what_astype_str_gives(values: list[object], dtype: object) -> None:
    """as_text skips astype(str) only where it would change nothing: the same strings, the same missing values."""
    column = pd.Series(values, dtype=object)
    if dtype == "str":
        column = column.astype(str)
    want = column.astype(str).to_numpy(dtype=object)
    got = as_text(column)
    assert got.dtype == object
    assert [type(x) for x in got] == [type(x) for x in want]
    assert [x if x == x else "NaN" for x in got] == [x if x == x else "NaN" for x in want]
