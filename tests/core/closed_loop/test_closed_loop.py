from __future__ import annotations

from datetime import date, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from core.closed_loop.loop import ClosedLoopResult, run_closed_loop
from core.dispatch import Bidders, CallInfo, read_weights
from core.dispatch.batch import BatchRules
from core.dispatch.bids import coverage_loss
from core.dispatch.coverage import DemandSurface
from core.dispatch.policies import AuctionPolicy
from core.dispatch.policy import Candidates, Request
from core.io import read_dataset, write_dataset
from core.io.geography import load_geography
from core.records.incidents import Dataset
from core.records.kpis import response_times
from core.routing.engine import RoutingEngine
from core.simulation.synth import generate_dataset
from core.study.idle import shift_began


@pytest.fixture(scope="module")
def result(engine: RoutingEngine) -> ClosedLoopResult:
    return run_closed_loop(engine, start=date(2016, 1, 6), days=1, seed=5, weights=read_weights("study"))


def test_same_calls_three_ways(result: ClosedLoopResult) -> None:
    pd.testing.assert_frame_equal(result.historical_data.incidents, result.closed_loop_data.incidents)
    assert result.historical.n == result.independent.n == result.closed_loop.n > 800
    # the study's independent auction can only improve on history (it swaps in the fastest idle vehicle) ...
    assert result.independent.mean_s < result.historical.mean_s
    # ... and promises more than the closed loop delivers once chosen vehicles really become busy
    assert result.independent.mean_s < result.closed_loop.mean_s
    assert "closed-loop auction" in result.table()


def test_closed_loop_never_dispatches_a_busy_vehicle(result: ClosedLoopResult, tmp_path: Path) -> None:
    r = result.closed_loop_data.responses.sort_values(["vehicle_id", "dispatch_time"])
    same = r["vehicle_id"].to_numpy()[1:] == r["vehicle_id"].to_numpy()[:-1]
    assert (r["dispatch_time"].to_numpy()[1:][same] >= r["clear_time"].to_numpy()[:-1][same]).all()
    # and the whole data set passes validation, overlap check included
    write_dataset(result.closed_loop_data, tmp_path / "closed")
    back = read_dataset(tmp_path / "closed")
    assert "closed-loop auction" in back.meta.name and back.meta.synthetic
    assert (result.closed_loop_data.responses["vehicle_id"] != "").all()
    assert not result.closed_loop_data.responses.equals(result.historical_data.responses)


def test_conveyance_auction_in_the_simulation_takes_strokes_to_stroke_units(engine: RoutingEngine) -> None:
    from core.dispatch.conveyance import read_conveyance_model

    model = read_conveyance_model()
    plain = generate_dataset(engine, start=date(2016, 1, 8), days=1, seed=12)
    bidding = generate_dataset(engine, start=date(2016, 1, 8), days=1, seed=12, conveyance=model)
    shares = []
    for ds in (plain, bidding):
        r = ds.responses[ds.responses["conveyed"].astype(bool)]
        stroke = r[r["incident_id"].map(ds.incidents.set_index("incident_id")["chief_complaint"]) == "stroke"]
        assert len(stroke) > 20
        shares.append(stroke["hospital_id"].isin(model.specialties["stroke"]).mean())
    assert shares[1] == 1.0 and shares[0] < 0.6


def test_the_closed_loop_auction_bids_with_live_coverage_and_the_shifts_workload(
    engine: RoutingEngine, demo: Dataset
) -> None:
    day = date(2016, 1, 11)  # the Monday after the demo week, whose calls are its history
    epoch = pd.Timestamp(day.isoformat(), tz="Europe/London").tz_convert("UTC")
    demand = DemandSurface.of(demo)
    auction = AuctionPolicy(
        engine, read_weights("balanced"), ccg_codes=load_geography().ccg_codes, demand=demand, epoch=epoch
    )
    seen: list[tuple[Request, Candidates]] = []

    class Recorder:
        def choose(self, request: Request, candidates: Candidates) -> int | None:
            seen.append((request, candidates))
            return auction.choose(request, candidates)

    ds = generate_dataset(engine, start=day, days=1, seed=5, policy=Recorder())
    # every other idle vehicle of the type is known London-wide, the candidates apart
    assert all(len(c.idle_lat) >= len(c.vehicle) == len(c.idle_pos) for _, c in seen)
    losses = np.concatenate([coverage_loss_of(auction, r, c) for r, c in seen[::50]])
    assert (losses >= 0).all() and (losses > 0).mean() > 0.05  # live: some candidates alone cover demand
    # workload: the jobs each candidate was sent to on its shift so far, as the record says
    r = ds.responses
    vid = ds.vehicles["vehicle_id"].to_numpy()
    shift = ds.vehicles.set_index("vehicle_id")["shift"]
    checked = 0
    for request, c in seen[::40]:
        when = epoch + pd.Timedelta(seconds=request.t_s)
        for v, jobs in zip(vid[c.vehicle], c.jobs_on_shift, strict=True):
            began = shift_began(int(shift[v].split("-")[0]), when)
            mine = r.loc[r["vehicle_id"] == v, "dispatch_time"]
            before = mine < when.round(
                "s"
            )  # the record keeps whole seconds; the request's own dispatch is not before
            assert jobs == int(((mine >= began) & before).sum())
            checked += jobs > 0
    assert checked > 20


def coverage_loss_of(policy: AuctionPolicy, request: Request, candidates: Candidates) -> np.ndarray:
    """The coverage factor of a recorded request's candidates, as the policy's context gives it."""
    pos = candidates.true
    n = len(pos)
    bidders = Bidders([""] * n, ["AEU"] * n, pos, [None] * n, np.zeros(n, dtype=np.int64))
    return coverage_loss(
        bidders, CallInfo("", pos, datetime(2016, 1, 11), None, 0.6), policy._context(request, candidates)
    )


@pytest.fixture(scope="module")
def batched(engine: RoutingEngine) -> dict[str, Dataset]:
    """New Year's Day (the surge: many calls waiting at once) in the closed loop with 60 s decision epochs."""
    policy = AuctionPolicy(engine, read_weights("study"), ccg_codes=load_geography().ccg_codes)
    return {
        name: generate_dataset(
            engine,
            start=date(2016, 1, 1),
            days=1,
            seed=5,
            policy=policy,
            batch=BatchRules(every_s=60, mechanism=m),
        )
        for name, m in (("ssi", "ssi"), ("ssi again", "ssi"), ("osi", "osi"), ("rr", "rr"))
    }


def test_decision_epochs_allocate_several_calls_and_never_a_busy_vehicle(
    batched: dict[str, Dataset], tmp_path: Path
) -> None:
    ds = batched["ssi"]
    assert ds.meta.extra["batches_several"] > 100 < ds.meta.extra["batches"]
    # a vehicle sent and diverted in the same second has two rows at that time: the stood-down one (cleared at once)
    r = ds.responses.sort_values(["vehicle_id", "dispatch_time", "clear_time"])
    same = r["vehicle_id"].to_numpy()[1:] == r["vehicle_id"].to_numpy()[:-1]
    assert (r["dispatch_time"].to_numpy()[1:][same] >= r["clear_time"].to_numpy()[:-1][same]).all()
    write_dataset(ds, tmp_path / "batched")  # validation, the overlap check included
    assert read_dataset(tmp_path / "batched").meta.extra["batches"] == ds.meta.extra["batches"]


def test_decision_epochs_are_deterministic_and_the_mechanisms_differ(batched: dict[str, Dataset]) -> None:
    pd.testing.assert_frame_equal(batched["ssi"].responses, batched["ssi again"].responses)
    pairs = {
        name: set(zip(ds.responses["incident_id"], ds.responses["vehicle_id"], strict=True))
        for name, ds in batched.items()
    }
    assert pairs["ssi"] != pairs["osi"] and pairs["ssi"] != pairs["rr"] and pairs["osi"] != pairs["rr"]
    waits = {name: response_times(ds)["response_s"].mean() for name, ds in batched.items()}
    assert waits["rr"] > waits["ssi"]  # ignoring the bids costs time: round robin sends far vehicles


def test_decision_epochs_weigh_the_risk_of_missing_category_as_target(engine: RoutingEngine) -> None:
    """``late_risk`` in an epoch: each (ambulance, Category A call) pair's chance of missing 8 minutes, a share."""
    weights = {"travel_time": 1.0, "late_risk": 300.0}
    result = run_closed_loop(
        engine,
        start=date(2016, 1, 5),
        days=1,
        seed=2,
        weights=weights,
        batch=BatchRules(every_s=60, mechanism="ssi", weights=tuple(weights.items())),
    )
    assert result.factor_bids["late_risk"] > 100
    assert 0.0 < result.factor_means["late_risk"] < 1.0
