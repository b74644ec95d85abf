"""Readers of user files: a malformed CSV row is named, never shifted into the wrong fields."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import DataError
from core.io.dataset import read_dataset
from core.io.points import read_points
from tests.conftest import DATA


def write(tmp_path: Path, text: str, name: str = "points.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_row_with_one_field_too_many_is_named(tmp_path: Path) -> None:
    path = write(tmp_path, "id,lat,lon\na,51.5,-0.1\nb,51.6,-0.2,7\n")
    with pytest.raises(DataError, match=r"points.csv row 2 \(line 3\): 4 fields, but the header has 3"):
        read_points(path)


def test_a_trailing_comma_on_every_row_is_harmless_but_a_value_there_is_not(tmp_path: Path) -> None:
    points = read_points(write(tmp_path, "id,lat,lon\na,51.5,-0.1,\nb,51.6,-0.2,\n"))
    assert points.ids == ["a", "b"] and points.lat.tolist() == [51.5, 51.6]  # ids stay ids, not an index
    path = write(tmp_path, "id,lat,lon\na,51.5,-0.1,\nb,51.6,-0.2,x\n")
    with pytest.raises(DataError, match=r"row 2 \(line 3\): 4 fields.*the extra value 'x' has no column"):
        read_points(path)


def test_a_blank_time_takes_the_default_departure(tmp_path: Path) -> None:
    points = read_points(write(tmp_path, "id,lat,lon,time\na,51.5,-0.1,2016-01-04T08:30\nb,51.6,-0.2,\n"))
    assert points.times is not None and points.times[1] is None and points.times[0] is not None


def test_a_shifted_data_set_table_and_two_files_for_one_table_are_problems(tmp_path: Path) -> None:
    folder = tmp_path / "tiny"
    shutil.copytree(DATA / "datasets" / "tiny", folder)
    lines = (folder / "hospitals.csv").read_text().splitlines()
    lines[1] += ",extra"
    (folder / "hospitals.csv").write_text("\n".join(lines) + "\n")
    (folder / "vehicles.parquet").write_bytes(b"")  # beside vehicles.csv
    with pytest.raises(DataError) as err:
        read_dataset(folder)
    text = str(err.value)
    assert "hospitals.csv row 1 (line 2)" in text and "but the header has" in text
    assert "vehicles.parquet, vehicles.csv are all in" in text


_CELL = st.text(alphabet=st.sampled_from(list('ab1.-,;" \t\n5')), max_size=8)


def _tiny_with(tmp_path: Path, table: str, header: str, rows: list[list[str]]) -> Path:
    """A fresh copy of the tiny data set with ``table``'s CSV replaced by (or added as) ``header`` and ``rows``."""
    folder = tmp_path / "any"
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(DATA / "datasets" / "tiny", folder)
    (folder / f"{table}.csv").write_text("\n".join([header, *(",".join(r) for r in rows)]) + "\n")
    return folder


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    header=st.sampled_from(["id,lat,lon", "id,easting,northing", "id,lat,lon,time", "lat,lon", ""]),
    rows=st.lists(st.lists(_CELL, max_size=5), max_size=5),
)
def test_any_points_file_gives_points_or_our_error(
    tmp_path: Path, header: str, rows: list[list[str]]
) -> None:
    path = write(tmp_path, "\n".join([header, *(",".join(r) for r in rows)]) + "\n")
    try:
        points = read_points(path)
    except DataError:
        return
    assert len(points.ids) == len(points.lat) == len(points.lon) > 0
    assert all(points.ids) and len(set(points.ids)) == len(points.ids)


_ROW = st.lists(
    st.sampled_from(
        [
            "I9",
            "2016-01-04T09:00",
            "51.55",
            "-0.1",
            "red1",
            "green4",
            "",
            "x",
            "haringey",
            "1e999",
            "nan",
            "2016-13-45",
            '"a,b"',
        ]
    ),
    max_size=9,
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    header=st.sampled_from(
        [
            "incident_id,call_time,lat,lon,category,chief_complaint,ccg,category_time",
            "incident_id,call_time,lat,lon,category",
            "incident_id,lat,lon",
            "",
        ]
    ),
    rows=st.lists(_ROW, max_size=4),
)
def test_any_incidents_file_gives_a_data_set_or_our_error(
    tmp_path: Path, header: str, rows: list[list[str]]
) -> None:
    try:
        ds = read_dataset(_tiny_with(tmp_path, "incidents", header, rows))
    except DataError as err:
        assert "problem" in str(err) or "incidents.csv" in str(err)
        return
    assert ds.incidents["incident_id"].is_unique and len(ds.incidents) > 0


_BREAK_CELL = st.one_of(
    st.sampled_from(
        ["A1", "F1", "Z9", "", "2016-01-04T10:00:00", "2016-01-04T09:00:00Z", "soon", "NaN", "1e9"]
    ),
    st.text(alphabet="0123456789:-T ", max_size=20),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    header=st.sampled_from(
        ["vehicle_id,start_time,end_time", "vehicle_id,start_time", "end_time,vehicle_id", ""]
    ),
    rows=st.lists(st.lists(_BREAK_CELL, min_size=3, max_size=3), max_size=4),
)
def test_any_breaks_file_gives_a_data_set_or_our_error(
    tmp_path: Path, header: str, rows: list[list[str]]
) -> None:
    """The optional sixth table: read whole, or refused naming breaks.csv, its row and field."""
    try:
        ds = read_dataset(_tiny_with(tmp_path, "breaks", header, rows))
    except DataError as err:
        assert "breaks.csv" in str(err)
        return
    assert ds.breaks is not None and len(ds.breaks) == len(rows)
    assert set(ds.breaks["vehicle_id"]) <= set(ds.vehicles["vehicle_id"])
    assert (ds.breaks["end_time"] >= ds.breaks["start_time"]).all()


_ROSTER_CELL = st.one_of(
    st.sampled_from(
        ["A1", "F1", "Z9", "", "2016-01-04T07:00:00", "2016-01-04T19:00:00Z", "0", "1", "yes", "2"]
    ),
    st.text(alphabet="0123456789:-T .", max_size=20),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    table=st.sampled_from(["shifts", "escalation"]),
    header=st.sampled_from(
        [
            "vehicle_id,start_time,end_time,logged_on",
            "vehicle_id,start_time,end_time",
            "start_time,level",
            "level,start_time",
            "",
        ]
    ),
    rows=st.lists(st.lists(_ROSTER_CELL, min_size=2, max_size=4), max_size=4),
)
def test_any_roster_or_escalation_file_gives_a_data_set_or_our_error(
    tmp_path: Path, table: str, header: str, rows: list[list[str]]
) -> None:
    """The optional roster and REAP tables: read whole, or refused naming their file."""
    try:
        ds = read_dataset(_tiny_with(tmp_path, table, header, rows))
    except DataError as err:
        assert f"{table}.csv" in str(err)
        return
    frame = ds.table(table)
    assert frame is not None and len(frame) == len(rows)
    if table == "shifts":
        assert set(frame["vehicle_id"]) <= set(ds.vehicles["vehicle_id"])
        assert (frame["end_time"] >= frame["start_time"]).all()
        assert frame["logged_on"].map(lambda v: isinstance(v, bool)).all()
    else:
        assert ((frame["level"] >= 1) & (frame["level"] % 1 == 0)).all()
