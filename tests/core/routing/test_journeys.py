from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import DataError
from core.io.journeys import read_journeys, write_journeys
from core.routing.journeys import INCLUDES, MAX_OBSERVED_S, ObservedJourneys, date_block_folds

HEADER = "journey_id,origin_lat,origin_lon,dest_lat,dest_lon,depart_time,observed_s,includes"
GOOD = [
    "a,51.5033,-0.1131,51.5133,-0.0890,2009-01-05T08:30:00,300,attendance",
    "b,51.5133,-0.0890,51.4995,-0.1248,2009-07-06T08:30:00,250.5,travel",
    "c,51.4995,-0.1248,51.5080,-0.1281,2009-07-06T09:00:00+01:00,90,",
]


def _write(tmp_path: Path, rows: list[str], header: str = HEADER) -> Path:
    path = tmp_path / "journeys.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_reads_the_documented_format(tmp_path: Path) -> None:
    j = read_journeys(_write(tmp_path, GOOD))
    t = j.table
    assert t["journey_id"].tolist() == ["a", "b", "c"]
    assert t["includes"].tolist() == ["attendance", "travel", "travel"]  # blank means travel
    assert j.is_attendance.tolist() == [True, False, False]
    assert j.observed_s.tolist() == [300.0, 250.5, 90.0]
    # naive = London local time: GMT in January, BST in July; an explicit offset is kept
    assert t["depart_time"].dt.strftime("%Y-%m-%dT%H:%M").tolist() == [
        "2009-01-05T08:30",
        "2009-07-06T07:30",
        "2009-07-06T08:00",
    ]


def test_easting_northing_are_accepted_for_either_end(tmp_path: Path) -> None:
    header = "journey_id,origin_easting,origin_northing,dest_lat,dest_lon,depart_time,observed_s"
    j = read_journeys(_write(tmp_path, ["x,530300,179600,51.5133,-0.0890,2009-01-05T08:30,200"], header))
    assert j.table["origin_lat"].iloc[0] == pytest.approx(51.5007, abs=0.001)
    assert j.table["origin_lon"].iloc[0] == pytest.approx(-0.1246, abs=0.001)


ROW = "row 4 \\(line 5\\), field"


@pytest.mark.parametrize(
    ("row", "message"),
    [
        (",51.5,-0.1,51.51,-0.09,2009-01-05T08:30,300,", ROW + r" 'journey_id': is empty"),
        (
            "a,51.5,-0.1,51.51,-0.09,2009-01-05T08:30,300,",
            ROW + r" 'journey_id': 'a' already appears in row 1",
        ),
        ("d,51.5,-0.1,51.51,-0.09,yesterday,300,", ROW + r" 'depart_time': 'yesterday' is not an ISO"),
        ("d,51.5,-0.1,51.51,-0.09,2009-01-05T08:30,0,", ROW + r" 'observed_s': 0 is not in \(0, 7200\]"),
        ("d,51.5,-0.1,51.51,-0.09,2009-01-05T08:30,9000,", r"field 'observed_s': 9000 is not in \(0, 7200\]"),
        ("d,51.5,-0.1,51.51,-0.09,2009-01-05T08:30,fast,", r"field 'observed_s': 'fast' is not a number"),
        ("d,51.5,-0.1,51.51,-0.09,2009-01-05T08:30,300,teleport", r"'includes': 'teleport' is not travel or"),
        (
            "d,52.2053,0.1218,51.51,-0.09,2009-01-05T08:30,300,",
            ROW + r" 'origin': \(52.205300, 0.121800\) is outside",
        ),
        ("d,51.5,-0.1,,-0.09,2009-01-05T08:30,300,", r"field 'dest_lat': is empty"),
    ],
)
def test_every_bad_value_names_file_row_and_field(tmp_path: Path, row: str, message: str) -> None:
    with pytest.raises(DataError, match=r"journeys\.csv.*" + message):
        read_journeys(_write(tmp_path, [*GOOD, row]))


def test_all_problems_are_listed_at_once(tmp_path: Path) -> None:
    rows = [*GOOD, "d,51.5,-0.1,51.51,-0.09,never,-5,", "e,51.5,-0.1,51.51,-0.09,2009-01-05T08:30,99999,"]
    with pytest.raises(DataError) as err:
        read_journeys(_write(tmp_path, rows))
    text = str(err.value)
    assert "3 problem(s), nothing was loaded" in text
    assert "row 4 (line 5), field 'depart_time'" in text
    assert "row 4 (line 5), field 'observed_s'" in text and "row 5 (line 6), field 'observed_s'" in text


def test_missing_columns_empty_file_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="missing column 'observed_s'"):
        read_journeys(
            _write(tmp_path, ["a,51.5,-0.1,51.51,-0.09,2009-01-05T08:30"], HEADER.rsplit(",", 2)[0])
        )
    with pytest.raises(DataError, match="needs columns 'dest_lat' and 'dest_lon', or 'dest_easting'"):
        read_journeys(
            _write(
                tmp_path,
                ["a,51.5,-0.1,2009-01-05T08:30,3"],
                "journey_id,origin_lat,origin_lon,depart_time,observed_s",
            )
        )
    with pytest.raises(DataError, match="has a header but no journeys"):
        read_journeys(_write(tmp_path, []))
    with pytest.raises(DataError, match="file not found"):
        read_journeys(tmp_path / "nope.csv")


def test_write_then_read_gives_the_same_journeys(tmp_path: Path) -> None:
    j = read_journeys(_write(tmp_path, GOOD))
    for name in ("again.csv", "again.parquet"):
        write_journeys(j, tmp_path / name)
        back = read_journeys(tmp_path / name)
        pd.testing.assert_frame_equal(back.table, j.table, check_dtype=False)
        assert back.fingerprint == j.fingerprint
    changed = ObservedJourneys(j.table.assign(observed_s=j.table["observed_s"] + 1), "x")
    assert changed.fingerprint != j.fingerprint


def _days(*days: str) -> pd.Series:
    return pd.Series(pd.to_datetime(list(days)).tz_localize("Europe/London").tz_convert("UTC"))


def test_folds_are_blocks_of_whole_consecutive_days() -> None:
    rng = np.random.default_rng(3)
    days = pd.date_range("2009-01-01", "2009-12-31", freq="D")
    times = pd.Series(rng.choice(days, size=2000)) + pd.to_timedelta(rng.integers(0, 86400, 2000), unit="s")
    utc = pd.Series(pd.DatetimeIndex(times).tz_localize("Europe/London", ambiguous="NaT", nonexistent="NaT"))
    utc = utc.dropna().dt.tz_convert("UTC").reset_index(drop=True)
    folds = date_block_folds(utc, 5)
    day = utc.dt.tz_convert("Europe/London").dt.date
    assert (pd.Series(folds).groupby(day).nunique() == 1).all()  # a day never straddles two folds
    order = pd.DataFrame({"day": day, "fold": folds}).sort_values("day")["fold"]
    assert order.is_monotonic_increasing  # blocks of consecutive dates
    sizes = np.bincount(folds, minlength=5)
    assert sizes.min() > 0.15 * len(utc) and sizes.max() < 0.25 * len(utc)


def test_folds_with_few_dates() -> None:
    # a big first day must not leave a fold empty
    assert sorted(
        set(date_block_folds(_days("2009-01-01", "2009-01-01", "2009-01-01", "2009-01-02"), 2))
    ) == [0, 1]
    assert date_block_folds(_days("2009-01-01", "2009-01-02", "2009-01-03"), 3).tolist() == [0, 1, 2]
    with pytest.raises(DataError, match="5 folds need at least 5 distinct dates; the journeys have 2"):
        date_block_folds(_days("2009-01-01", "2009-01-02"), 5)


_CELLS = st.one_of(
    st.sampled_from(
        [
            "",
            " ",
            "nan",
            "-1",
            "0",
            "1e309",
            "NaN",
            "inf",
            "51.5",
            "-0.1",
            "300",
            "7200.5",
            "2009-01-05T08:30",
            "2009-13-45T99:99",
            "attendance",
            "travel",
            "Travel",
            "x,y",
            '"',
        ]
    ),
    st.text(max_size=8),
    st.floats(allow_nan=True, allow_infinity=True).map(str),
)
_COLUMNS = [*HEADER.split(","), "origin_easting", "origin_northing", "extra"]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    columns=st.lists(st.sampled_from(_COLUMNS), min_size=1, max_size=9, unique=True),
    cells=st.lists(st.lists(_CELLS, min_size=9, max_size=9), max_size=5),
)
def test_any_file_gives_valid_journeys_or_our_error(
    tmp_path: Path, columns: list[str], cells: list[list[str]]
) -> None:
    frame = pd.DataFrame([row[: len(columns)] for row in cells], columns=columns)
    path = tmp_path / "any.csv"
    frame.to_csv(path, index=False)
    try:
        j = read_journeys(path)
    except DataError as err:
        assert "any.csv" in str(err)
        return
    t = j.table
    assert len(t) > 0 and t["journey_id"].is_unique
    assert ((t["observed_s"] > 0) & (t["observed_s"] <= MAX_OBSERVED_S)).all()
    assert t["includes"].isin(INCLUDES).all() and t["depart_time"].notna().all()
    for c in ("origin_lat", "origin_lon", "dest_lat", "dest_lon"):
        assert np.isfinite(t[c].to_numpy(float)).all()
