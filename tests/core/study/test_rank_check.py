"""The engine's ranking check on real-format LFB records: a tiny file worked out by hand, and any file at all."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import BluelightError, DataError
from core.io.lfb import bundled_lfb_paths, read_lfb_records
from core.routing.engine import RoutingEngine
from core.study.rank_check import expected_real_gain, fit_relation, rank_check

_, STATIONS = bundled_lfb_paths()
AT = {"Acton": (519693, 180087), "Barnet": (525594, 195828)}
"""Two stations 17 km apart (BNG metres): a fire 100 m from one of them is the engine's to rank."""


def datastore_file(folder: Path, rows: list[tuple[str, str, str, int, str, int]]) -> Path:
    """Records in the London Datastore's own columns: (id, near which station, first pump's station, its
    attendance, second pump's station, its attendance)."""
    path = folder / "LFB Incident data 2024.csv"
    pd.DataFrame(
        [
            {
                "IncidentNumber": iid,
                "DateOfCall": "04 Jan 2024",
                "TimeOfCall": "10:00:00",
                "Easting_rounded": AT[near][0] + 100,
                "Northing_rounded": AT[near][1],
                "IncidentStationGround": near,
                "FirstPumpArriving_DeployedFromStation": first,
                "FirstPumpArriving_AttendanceTime": first_s,
                "SecondPumpArriving_DeployedFromStation": second,
                "SecondPumpArriving_AttendanceTime": second_s,
            }
            for iid, near, first, first_s, second, second_s in rows
        ]
    ).to_csv(path, index=False)
    return path


def test_a_tiny_file_gives_the_answer_worked_out_by_hand(engine: RoutingEngine, tmp_path: Path) -> None:
    path = datastore_file(
        tmp_path,
        [
            ("F1", "Acton", "Acton", 300, "Barnet", 1200),  # the engine ranks it right
            ("F2", "Barnet", "Barnet", 280, "Acton", 1300),  # right
            ("F3", "Acton", "Barnet", 900, "Acton", 1000),  # wrong: the far pump came first, 100 s ahead
            ("F4", "Acton", "Acton", 300, "Acton", 400),  # one station: not a pair
            ("F5", "Acton", "Acton", 300, "", 0),  # no second pump
        ],
    )
    check = rank_check(engine, read_lfb_records(path, STATIONS))
    f = check.figures()
    assert f["pairs"] == 3 and check.pairs["incident_id"].tolist() == ["F1", "F2", "F3"]
    assert f["ranking_accuracy"] == pytest.approx(2 / 3) and f["pairs_wrong"] == 1
    assert f["observed_loss_when_wrong_s"] == 100
    # the saving it claimed at F3: Barnet's time minus Acton's, as the engine has them one route at a time
    router = engine.router("blue-light")
    records = read_lfb_records(path, STATIONS)
    fire = records.fires.set_index("incident_id").loc["F3"]
    st_ = records.stations.set_index("name")
    target = engine.snap([fire["lat"]], [fire["lon"]])
    depart = fire["call_time"].to_pydatetime()
    acton, barnet = (
        router.one_to_one(engine.net.on_road([st_.loc[s, "lat"]], [st_.loc[s, "lon"]]), target, depart=depart)
        for s in ("Acton", "Barnet")
    )
    assert f["claimed_saving_when_wrong_s"] == pytest.approx(barnet - acton)


def test_the_relation_of_pairs_whose_real_gap_is_half_the_predicted() -> None:
    predicted = np.array([10.0, 20.0, 40.0, -30.0, 80.0])
    relation = fit_relation(predicted, predicted / 2, source="by hand")
    assert relation.slope == pytest.approx(0.5) and relation.slope_ci95 == pytest.approx((0.5, 0.5))
    np.testing.assert_allclose(
        relation.expected(np.array([20.0, -20.0, 0.0, 60.0])), [10.0, -10.0, 0.0, 30.0]
    )
    real = expected_real_gain(np.array([100.0, 40.0]), relation)
    assert real["n"] == 2 and real["mean_s"] == pytest.approx((40.0 + 20.0) / 2)
    with pytest.raises(DataError, match="a relation needs at least two"):
        fit_relation(np.array([1.0]), np.array([1.0]), source="one pair")


def test_records_without_second_pumps_are_refused_by_name(engine: RoutingEngine) -> None:
    records, stations = bundled_lfb_paths()
    first_only = read_lfb_records(records, stations)
    fires = first_only.fires.assign(second_pump_station=None, second_attendance_s=np.nan)
    with pytest.raises(DataError, match="second_pump_station"):
        rank_check(engine, type(first_only)(fires, first_only.stations, first_only.source))


NAMES = st.sampled_from(["Acton", "Barnet", "acton", "Nowhere", "", " "])
TEXT = st.one_of(st.integers(-100, 3000).map(str), st.sampled_from(["", "NaN", "x", "1e9", "-0"]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rows=st.lists(
        st.tuples(st.sampled_from(["Acton", "Barnet"]), NAMES, TEXT, NAMES, TEXT, st.booleans()),
        min_size=0,
        max_size=8,
    )
)
def test_any_records_file_gives_pairs_or_our_own_error(engine: RoutingEngine, rows: list[tuple]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "records.csv"
        pd.DataFrame(
            [
                {
                    "incident_number": f"I{k}",
                    "call_time_local": "2009-01-04T10:00:00" if ok else "yesterday",
                    "easting_rounded": AT[near][0],
                    "northing_rounded": AT[near][1],
                    "station_ground": near,
                    "first_pump_station": first,
                    "first_pump_attendance_s": first_s,
                    "second_pump_station": second,
                    "second_pump_attendance_s": second_s,
                }
                for k, (near, first, first_s, second, second_s, ok) in enumerate(rows)
            ],
            columns=[
                "incident_number",
                "call_time_local",
                "easting_rounded",
                "northing_rounded",
                "station_ground",
                "first_pump_station",
                "first_pump_attendance_s",
                "second_pump_station",
                "second_pump_attendance_s",
            ],
        ).to_csv(path, index=False)
        try:
            check = rank_check(engine, read_lfb_records(path, STATIONS))
        except BluelightError:
            return
        f = check.figures()
        assert f["pairs"] >= 2 and 0 <= f["ranking_accuracy"] <= 1
        assert (check.pairs["first_station"] != check.pairs["second_station"]).all()
        assert (
            np.isfinite(check.pairs["predicted_gap_s"]).all()
            and np.isfinite(check.pairs["observed_gap_s"]).all()
        )
