"""A call explained: both journeys routed, every bidder with its breakdown, all plain JSON."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from core.coords import haversine_m
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.call_detail import explain
from core.study.evaluation import CallEvaluator
from core.study.experiments import CONDITIONS, calls_in


@pytest.fixture(scope="module")
def evaluator(demo: Dataset, engine: RoutingEngine) -> CallEvaluator:
    return CallEvaluator(demo, engine)


@pytest.fixture(scope="module")
def calls(demo: Dataset) -> list[str]:
    return calls_in(demo, CONDITIONS["1W-1C"])["incident_id"].head(40).tolist()


def test_explanations_agree_with_the_evaluation(evaluator: CallEvaluator, calls: list[str]) -> None:
    seen_winner = 0
    for iid in calls:
        e = evaluator.evaluate(iid)
        d = json.loads(json.dumps(explain(evaluator, e), allow_nan=False))  # plain JSON, no NaN or inf
        assert d["incident_id"] == iid and d["different"] == e.different
        assert len(d["bidders"]) == e.n_bidders
        bids = [b["bid"] for b in d["bidders"] if b["bid"] is not None]
        assert bids == sorted(bids)  # lowest bid first
        for b in d["bidders"]:  # each bid is the sum of its contributions
            if b["bid"] is not None:
                assert b["bid"] == pytest.approx(sum(c for c in b["contributions"]), abs=0.2)
        if e.historical_vehicle is not None:
            h = d["historical"]
            assert h["vehicle_id"] == e.historical_vehicle
            assert h["travel_s"] == pytest.approx(
                e.historical_travel_s, abs=0.1
            )  # the route is the timed journey
        if e.winner_vehicle is not None:
            seen_winner += 1
            w = d["winner"]
            assert w["vehicle_id"] == e.winner_vehicle == d["bidders"][0]["vehicle_id"]  # study weights
            assert w["travel_s"] == pytest.approx(e.winner_travel_s, abs=0.1)
            start, end = w["route"][0], w["route"][-1]
            assert (
                haversine_m(start[0], start[1], w["lat"], w["lon"]) < 1500
            )  # from the bidder's position ...
            assert haversine_m(end[0], end[1], d["lat"], d["lon"]) < 1500  # ... to the call
            assert all(a != b for a, b in zip(w["route"], w["route"][1:], strict=False))  # no repeated points
    assert seen_winner > 10


def test_a_call_without_bidders_has_no_winner(evaluator: CallEvaluator, demo: Dataset) -> None:
    pool = calls_in(demo, CONDITIONS["1W-nC"])["incident_id"]
    lonely = next(i for i in pool if evaluator.evaluate(i).n_bidders == 0)
    d = explain(evaluator, evaluator.evaluate(lonely))
    assert d["winner"] is None and d["bidders"] == [] and d["factors"] == []


def test_workload_counts_the_jobs_of_the_shift_so_far(evaluator: CallEvaluator, demo: Dataset) -> None:
    r = demo.responses.sort_values("dispatch_time")
    shifts = demo.vehicles.set_index("vehicle_id")["shift"]
    checked = 0
    for vehicle in r["vehicle_id"].value_counts().index[:40]:
        times = r.loc[r["vehicle_id"] == vehicle, "dispatch_time"].reset_index(drop=True)
        start_h = int(shifts[vehicle].split("-")[0])
        for k in (3, len(times) // 2, len(times) - 1):
            when = times[k] + pd.Timedelta(seconds=1)
            local = when.tz_convert("Europe/London")
            began = local.floor("D") + pd.Timedelta(hours=start_h)  # no clock change in January
            began = began if began <= local else began - pd.Timedelta(days=1)
            expected = int(((times < when) & (times >= began)).sum())
            assert evaluator.jobs_done(vehicle, when) == expected, (vehicle, when)
            checked += expected > 1
    assert checked > 20  # most checks count several jobs of one shift
