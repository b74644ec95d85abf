from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import DataError
from core.io.lfb import bundled_lfb_paths, read_lfb_records, read_lfb_stations

RECORDS, STATIONS = bundled_lfb_paths()

SHARED = (
    "incident_number,call_time_local,easting_rounded,northing_rounded,station_ground,first_pump_station,"
    "first_pump_attendance_s"
)
DATASTORE = (
    "IncidentNumber,DateOfCall,TimeOfCall,Easting_rounded,Northing_rounded,IncidentStationGround,"
    "FirstPumpArriving_DeployedFromStation,FirstPumpArriving_AttendanceTime"
)


def test_the_bundled_records_convert_whole() -> None:
    recs = read_lfb_records(RECORDS, STATIONS)
    assert len(recs.fires) == recs.rows_read == 6708 and recs.skipped == []
    j = recs.journeys()
    assert len(j) == 6708 and j.is_attendance.all()
    assert j.table["journey_id"].is_unique
    # 80% of first pumps came from the fire's own station ground (the shared README's figure)
    own = (recs.fires["station_ground"] == recs.fires["first_pump_station"]).mean()
    assert own == pytest.approx(0.80, abs=0.005)
    # each origin is its station's exact position
    st = recs.stations.set_index("name")
    first = recs.fires["first_pump_station"].iloc[0]
    assert j.table["origin_lat"].iloc[0] == st.loc[first, "lat"]


def test_the_datastore_columns_give_the_same_journeys(tmp_path: Path) -> None:
    shared = pd.read_csv(RECORDS).head(50)
    call = pd.to_datetime(shared["call_time_local"])
    datastore = pd.DataFrame(
        {
            "IncidentNumber": shared["incident_number"],
            "DateOfCall": call.dt.strftime("%d-%b-%Y"),
            "TimeOfCall": call.dt.strftime("%H:%M:%S"),
            "Easting_rounded": shared["easting_rounded"],
            "Northing_rounded": shared["northing_rounded"],
            "IncidentStationGround": shared["station_ground"].str.upper(),
            "FirstPumpArriving_DeployedFromStation": shared[
                "first_pump_station"
            ].str.upper(),  # case does not matter
            "FirstPumpArriving_AttendanceTime": shared["first_pump_attendance_s"],
        }
    )
    shared.to_csv(tmp_path / "shared.csv", index=False)
    datastore.to_csv(tmp_path / "datastore.csv", index=False)
    a = read_lfb_records(tmp_path / "shared.csv", STATIONS).journeys().table
    b = read_lfb_records(tmp_path / "datastore.csv", STATIONS).journeys().table
    pd.testing.assert_frame_equal(a, b)


def _records(tmp_path: Path, rows: list[str], header: str = SHARED) -> Path:
    path = tmp_path / "records.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_unusable_rows_are_skipped_each_with_file_row_and_field(tmp_path: Path) -> None:
    rows = [
        "1,2009-01-01T00:16:02,531350,195850,Southgate,Southgate,663",
        "2,2009-01-01T00:16:02,531350,195850,Southgate,Atlantis,300",
        "3,,531350,195850,Southgate,Southgate,300",
        "4,2009-01-01T00:16:02,531350,195850,Southgate,Southgate,",
        "5,2009-01-01T00:16:02,531350,195850,Southgate,Southgate,9000",
        "6,2009-01-01T00:16:02,431350,295850,Southgate,Southgate,300",
        "7,2009-01-01T00:16:02,,195850,Southgate,Southgate,300",
        "1,2009-01-01T00:16:02,531350,195850,Southgate,Southgate,663",
        "9,2009-01-01T00:16:02,531350,195850,Southgate,,300",
    ]
    recs = read_lfb_records(_records(tmp_path, rows), STATIONS)
    assert recs.fires["incident_id"].tolist() == ["1"]
    assert recs.skipped == [
        "records.csv row 2 (line 3), field 'first_pump_station': the station is not in lfb_fire_stations_2009.csv",
        "records.csv row 3 (line 4), field 'call_time_local': is missing or not a date and time",
        "records.csv row 4 (line 5), field 'first_pump_attendance_s': the attendance time is missing or not a number",
        "records.csv row 5 (line 6), field 'first_pump_attendance_s': the attendance time is not in (0, 7200] s",
        "records.csv row 6 (line 7), field 'easting_rounded': the location is outside London",
        "records.csv row 7 (line 8), field 'easting_rounded': the location is missing or not a number",
        "records.csv row 8 (line 9), field 'incident_number': is empty or repeats an earlier row",
        "records.csv row 9 (line 10), field 'first_pump_station': no station is given",
    ]


def test_files_that_cannot_be_used_say_why(tmp_path: Path) -> None:
    with pytest.raises(
        DataError, match="needs a column 'first_pump_attendance_s' or 'FirstPumpArriving_AttendanceTime'"
    ):
        read_lfb_records(
            _records(
                tmp_path, ["1,2009-01-01T00:16,531350,195850,Southgate,Southgate"], SHARED.rsplit(",", 1)[0]
            ),
            STATIONS,
        )
    with pytest.raises(DataError, match="no usable record among 1 rows"):
        read_lfb_records(_records(tmp_path, ["1,2009-01-01T00:16:02,531350,195850,X,Atlantis,300"]), STATIONS)
    with pytest.raises(DataError, match="has a header but no records"):
        read_lfb_records(_records(tmp_path, []), STATIONS)
    (tmp_path / "st.csv").write_text("name,lat,lon\nA,51.5,-0.1\na,51.6,-0.1\n")
    with pytest.raises(
        DataError, match=r"st\.csv row 2 \(line 3\), field 'name': 'a' already appears in row 1"
    ):
        read_lfb_stations(tmp_path / "st.csv")
    (tmp_path / "st.csv").write_text("name,lat,lon\nA,north,-0.1\n")
    with pytest.raises(DataError, match=r"st\.csv row 1 \(line 2\), field 'lat': 'north' is not a number"):
        read_lfb_stations(tmp_path / "st.csv")
    (tmp_path / "st.csv").write_text("name,x,y\nA,1,2\n")
    with pytest.raises(DataError, match="needs columns 'name' and 'lat', 'lon'"):
        read_lfb_stations(tmp_path / "st.csv")


def test_stations_from_easting_northing_or_datastore_names(tmp_path: Path) -> None:
    (tmp_path / "en.csv").write_text("name,easting,northing\nWestminster Bridge,530300,179600\n")
    st = read_lfb_stations(tmp_path / "en.csv")
    assert st["lat"].iloc[0] == pytest.approx(51.5007, abs=0.001)
    (tmp_path / "ds.csv").write_text(
        "Station_Name,Station_Latitude,Station_Longitude\nPaddington,51.52,-0.17\n"
    )
    assert read_lfb_stations(tmp_path / "ds.csv").to_dict(orient="records") == [
        {"name": "Paddington", "lat": 51.52, "lon": -0.17}
    ]


_CELLS = st.one_of(
    st.sampled_from(
        [
            "",
            "Southgate",
            "SOUTHGATE",
            "Atlantis",
            "531350",
            "195850",
            "-1",
            "nan",
            "1e309",
            "2009-01-01T00:16:02",
            "01-Jan-2009",
            "00:16:02",
            "32-13-2009",
            "300",
            "0",
            "x",
        ]
    ),
    st.text(max_size=6),
)


def test_call_times_in_different_time_zones_get_our_error(tmp_path: Path) -> None:
    """Found by the property test below: pandas refused the column with its own ValueError."""
    path = tmp_path / "zones.csv"
    row = "1,{},530000,180000,Soho,Soho,300"
    lines = [SHARED, row.format("2016-01-05T10:00:00+01:00"), row.format("2016-01-05T11:00:00")]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"zones\.csv, call_time_local: the call times mix time zones"):
        read_lfb_records(path, STATIONS)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    datastore=st.booleans(),
    drop=st.sets(st.integers(0, 7), max_size=2),
    cells=st.lists(st.lists(_CELLS, min_size=8, max_size=8), max_size=5),
)
def test_any_records_file_gives_usable_fires_or_our_error(
    tmp_path: Path, datastore: bool, drop: set[int], cells: list[list[str]]
) -> None:
    header = (DATASTORE if datastore else SHARED).split(",")
    columns = [c for k, c in enumerate(header) if k not in drop]
    frame = pd.DataFrame([row[: len(columns)] for row in cells], columns=columns)
    path = tmp_path / "any.csv"
    frame.to_csv(path, index=False)
    try:
        recs = read_lfb_records(path, STATIONS)
    except DataError as err:
        assert "any.csv" in str(err)
        return
    assert len(recs.fires) + len(recs.skipped) == recs.rows_read == len(frame)
    f = recs.fires
    assert f["incident_id"].is_unique and f["call_time"].notna().all()
    assert ((f["attendance_s"] > 0) & (f["attendance_s"] <= 7200)).all()
    assert f["first_pump_station"].isin(recs.stations["name"]).all()
    assert np.isfinite(f[["lat", "lon"]].to_numpy(float)).all()
    assert all(line.startswith("any.csv row ") for line in recs.skipped)
