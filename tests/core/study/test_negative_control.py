"""The method's bias, measured where the answer is known: a hand-built world in which the estimator is exact."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pandas as pd
import pytest

from core.io.dataset import read_dataset
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.simulation.true_positions import TruePositions
from core.study.evaluation import CallEvaluator
from core.study.experiments import experiment_result
from tests.conftest import DATA

STATIONS = {"hornsey": (51.5904, -0.1097), "bank": (51.5155, -0.0922), "islington": (51.5362, -0.1033)}
CALLS = [(51.5700, -0.1050), (51.5250, -0.0950), (51.5450, -0.1100), (51.5600, -0.1000)]
T0 = pd.Timestamp("2016-01-04 06:00", tz="UTC")


def exact_world(engine: RoutingEngine, *, slower_first: bool = False) -> tuple[Dataset, TruePositions, float]:
    """Three ambulances; calls three hours apart, each answered by the truly fastest from its station.

    Every vehicle is home long before the next call, so the estimate of every idle position is its station, which
    is the truth. With ``slower_first`` the first call gets its second-fastest vehicle instead; the known gain of
    sending the fastest is returned (0 otherwise).
    """
    tiny = read_dataset(DATA / "datasets" / "tiny")
    ids = list(STATIONS)
    stations = pd.DataFrame(
        {
            "station_id": ids,
            "name": ids,
            "lat": [STATIONS[s][0] for s in ids],
            "lon": [STATIONS[s][1] for s in ids],
            "ccg": None,
        }
    )
    vehicles = pd.DataFrame(
        {"vehicle_id": [f"A-{s}" for s in ids], "vehicle_type": "AEU", "home_station_id": ids, "shift": None}
    )
    router = engine.router("blue-light")
    from_stations = engine.net.on_road(stations["lat"].to_numpy(float), stations["lon"].to_numpy(float))
    incidents, responses, moves, known_gain = [], [], [], 0.0
    for k, (lat, lon) in enumerate(CALLS):
        t = T0 + pd.Timedelta(hours=3 * k)
        times = router.many_to_one(from_stations, engine.snap([lat], [lon]), depart=t.to_pydatetime())
        order = np.argsort(times)
        pick = int(order[1] if slower_first and k == 0 else order[0])
        if slower_first and k == 0:
            known_gain = float(times[order[1]] - times[order[0]])
        incidents.append(
            {
                "incident_id": f"C{k}",
                "call_time": t,
                "lat": lat,
                "lon": lon,
                "category": "red1",
                "chief_complaint": None,
                "ccg": "haringey",
                "category_time": pd.NaT,
            }
        )
        clear = t + pd.Timedelta(minutes=40)
        responses.append(
            {
                "incident_id": f"C{k}",
                "vehicle_id": f"A-{ids[pick]}",
                "vehicle_type": "AEU",
                "dispatch_time": t
                + pd.Timedelta(minutes=1),  # idle at the call, sent a minute later (same time band)
                "dispatch_lat": stations["lat"][pick],
                "dispatch_lon": stations["lon"][pick],
                "arrival_time": t + pd.Timedelta(minutes=6),
                "clear_time": clear,
                "clear_lat": lat,
                "clear_lon": lon,
                "conveyed": False,
                "hospital_id": None,
                "first_responder": True,
            }
        )
        moves.append((pick, (clear - T0).total_seconds(), (clear - T0).total_seconds() + 3600, lat, lon))
    ds = dataclasses.replace(
        tiny,
        incidents=pd.DataFrame(incidents).astype({"category": tiny.incidents["category"].dtype}),
        responses=pd.DataFrame(responses),
        vehicles=vehicles,
        stations=stations,
    )
    truth = TruePositions(
        vehicles["vehicle_id"].tolist(),
        stations["lat"].to_numpy(float),
        stations["lon"].to_numpy(float),
        pd.DataFrame(moves, columns=["vehicle", "start_s", "end_s", "from_lat", "from_lon"]),
        T0,
    )
    return ds, truth, known_gain


def evaluate(engine: RoutingEngine, ds: Dataset, truth: TruePositions, idle_model: str) -> dict[str, Any]:
    evaluator = CallEvaluator(ds, engine, area_km2=400, truth=truth, idle_model=idle_model)
    result = experiment_result(
        evaluator.evaluate_many([f"C{k}" for k in range(len(CALLS))]),
        "exact",
        engine="blue-light",
        mechanism="ssi",
        seed=0,
    )
    return {
        **result.figures(),
        "different": result.calls["different"].tolist(),
        "n_bidders": result.calls["n_bidders"].tolist(),
    }


def test_an_exact_estimator_and_the_fastest_dispatcher_give_zero_bias(engine: RoutingEngine) -> None:
    ds, truth, _ = exact_world(engine)
    f = evaluate(engine, ds, truth, "home-then-wait")  # vehicles home and waiting: exactly the truth
    assert f["n_bidders"] == [3] * len(CALLS) and f["different"] == [False] * len(CALLS)
    assert f["n_with_bidders"] == len(CALLS) and f["mean_difference_s"] == pytest.approx(0.0, abs=1e-6)
    assert f["estimation_bias_s"] == pytest.approx(0.0, abs=1e-6)
    assert f["winner_position_error_m"]["p99"] == pytest.approx(0.0, abs=1e-6)
    # the study's interpolation still has the vehicles a little short of home: the check sees it
    study = evaluate(engine, ds, truth, "interpolate")
    assert study["winner_position_error_m"]["p99"] > 1.0


def test_a_worse_choice_in_the_same_world_is_found_exactly(engine: RoutingEngine) -> None:
    ds, truth, known = exact_world(engine, slower_first=True)
    assert known > 10  # the second-fastest station is really slower
    f = evaluate(engine, ds, truth, "home-then-wait")
    assert f["different"] == [True, False, False, False]
    assert f["mean_difference_s"] == pytest.approx(known / len(CALLS), abs=1e-6)
    assert f["estimation_bias_s"] == pytest.approx(0.0, abs=1e-6)
