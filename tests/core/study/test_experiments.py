from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from core.dispatch import read_weights
from core.errors import DataError
from core.records.incidents import Dataset, first_sent
from core.routing.engine import RoutingEngine
from core.study.calls import calls_table
from core.study.evaluation import CallEvaluator
from core.study.experiments import CONDITIONS, benchmark_engines, calls_in, run_experiment


@pytest.fixture(scope="module")
def evaluator(demo: Dataset, engine: RoutingEngine) -> CallEvaluator:
    return CallEvaluator(demo, engine)


def test_a_call_evaluated_the_studys_way(
    evaluator: CallEvaluator, demo: Dataset, engine: RoutingEngine
) -> None:
    pool = calls_in(demo, CONDITIONS["1W-nC"])
    done = 0
    for iid in pool["incident_id"]:
        e = evaluator.evaluate(iid)
        if e.n_bidders < 2:
            continue
        table = e.bids
        assert table is not None and e.winner_vehicle == table.vehicle_id[int(np.argmin(table.bids))]
        assert e.winner_travel_s == pytest.approx(
            table.bids.min()
        )  # study weights: the bid is the travel time
        # the historical time is the engine's from the recorded dispatch point and time of the first sent
        sent = demo.responses[demo.responses["incident_id"] == iid]
        first = (
            sent[sent["dispatch_time"] == sent["dispatch_time"].min()]
            .sort_values("first_responder", ascending=False)
            .iloc[0]
        )
        inc = demo.incidents.set_index("incident_id").loc[iid]
        start = engine.net.snap([first["dispatch_lat"]], [first["dispatch_lon"]], max_snap_m=np.inf)
        start_on_road = type(start)(
            engine.net.node_lat[start.node_idx],
            engine.net.node_lon[start.node_idx],
            start.node_idx,
            np.zeros(1),
        )
        want = engine.router("blue-light").one_to_one(
            start_on_road,
            engine.snap([inc["lat"]], [inc["lon"]]),
            depart=first["dispatch_time"].to_pydatetime(),
        )
        assert e.historical_vehicle == first["vehicle_id"] and e.historical_travel_s == pytest.approx(want)
        assert e.different == (e.winner_vehicle != e.historical_vehicle)
        done += 1
        if done == 20:
            break
    assert done == 20


def test_experiment_is_deterministic_for_a_seed(evaluator: CallEvaluator) -> None:
    a = run_experiment(evaluator, CONDITIONS["1W-nC"], sample=150, seed=3)
    b = run_experiment(evaluator, CONDITIONS["1W-nC"], sample=150, seed=3)
    pd.testing.assert_frame_equal(a.calls, b.calls)
    c = run_experiment(evaluator, CONDITIONS["1W-nC"], sample=150, seed=4)
    assert set(c.calls["incident_id"]) != set(a.calls["incident_id"])
    assert len(a.calls) == 150 and a.calls["call_time"].is_monotonic_increasing
    assert a.calls["category"].isin(["red1", "red2"]).all()
    assert a.comparison.mean_b_s < a.comparison.mean_a_s  # the fastest idle vehicle beats the dispatcher's
    # the auction mostly picks another vehicle than the modelled dispatcher (66% over the whole demo week)
    assert 0.5 < a.share_different <= 1.0
    assert "paired two-tailed t-test" in a.summary()


def test_one_ccg_conditions_keep_to_haringey(evaluator: CallEvaluator) -> None:
    r = run_experiment(evaluator, CONDITIONS["1W-1C"], sample=None)
    assert (r.calls["ccg"] == "haringey").all() and len(r.calls) > 50


def test_conditions_longer_than_the_data_say_how_to_generate(evaluator: CallEvaluator) -> None:
    with pytest.raises(
        DataError, match=r"condition 12M-nC needs 366 days .* bluelight generate --start 2016-01-01"
    ):
        run_experiment(evaluator, CONDITIONS["12M-nC"])


def test_mechanisms_and_baselines(demo: Dataset, engine: RoutingEngine, evaluator: CallEvaluator) -> None:
    hist = CallEvaluator(demo, engine, mechanism="historical", idle=evaluator.idle)
    r = run_experiment(hist, CONDITIONS["1W-1C"], sample=30, seed=1)
    picked = r.calls[r.calls["winner_vehicle"].notna()]
    assert (picked["winner_vehicle"] == picked["historical_vehicle"]).all()  # the baseline is the dispatcher
    closest = CallEvaluator(demo, engine, mechanism="closest", idle=evaluator.idle)
    ssi = run_experiment(evaluator, CONDITIONS["1W-1C"], sample=30, seed=1)
    near = run_experiment(closest, CONDITIONS["1W-1C"], sample=30, seed=1)
    assert near.comparison.mean_b_s >= ssi.comparison.mean_b_s - 1e-9  # crow-flies can only be slower
    balanced = CallEvaluator(demo, engine, weights=read_weights("balanced"), idle=evaluator.idle)
    assert len(run_experiment(balanced, CONDITIONS["1W-1C"], sample=10, seed=1).calls) == 10


def test_benchmark_engines(demo: Dataset, engine: RoutingEngine) -> None:
    bench = benchmark_engines(demo, engine, n=300, seed=2)
    assert len(bench.journeys) == 300 and bench.journeys["observed_s"].gt(0).all()
    rows = {name: (mean, dist) for name, mean, dist in bench.rows()}
    assert set(rows) == {"observed", "blue-light", "civilian"}
    assert rows["blue-light"][0] < rows["civilian"][0]
    assert rows["blue-light"][1] > 0 and rows["observed"][1] == 0


def test_the_historical_vehicle_is_the_first_sent_and_ties_go_to_the_marked_first_responder() -> None:
    t = pd.Timestamp("2016-01-04 10:00", tz="UTC")
    responses = pd.DataFrame(
        {
            "incident_id": ["a", "a", "b", "b", "c", "c"],
            "vehicle_id": ["A1", "F1", "A2", "F2", "A3", "F3"],  # ids alone would pick the AEU every time
            "dispatch_time": [t, t, t + pd.Timedelta(seconds=5), t, t, t],
            "arrival_time": [t + pd.Timedelta(minutes=m) for m in (5, 6, 5, 6, 9, 4)],
            "first_responder": [False, True, False, True, False, False],
        }
    )
    first = first_sent(responses).set_index("incident_id")["vehicle_id"]
    # a: same second, the record marks F1; b: F2 was sent earlier; c: none marked, the first to arrive
    assert first.to_dict() == {"a": "F1", "b": "F2", "c": "F3"}


DEMO_WEEK_CALLS = "8920391e78760b73"
""":func:`core.study.calls.calls_fingerprint` of every Category A call of the demo week, evaluated the study's way
(blue-light, SSI, study weights) by the code before the evaluation's speed work (issue 16). A faster evaluation must
give the same table; a deliberate change of the method changes this constant, in its own commit, saying why.
Changed on 24 Dec 2026 with the data, not the method: the demo week is now 4-10 April, generated by the 2016 world
(issue 34); the old constant, 8c5913c03fd59e64, was 4-10 January's 9,352 calls. Changed again on 24 Dec 2026
(calibration rounds 12-16: green3's telephone assessment, a capped REAP hold, 1.5% vacancy), the same week, its
dispatches changed; the constant before, 0813c907853d187b. Changed again on 24 Dec 2026 (round 17: green3's
assessment a median 20 minutes with a wider spread), the same week and calls, their dispatches changed; the constant
before, 6dc1a56c711a6f43. Changed again on 24 Dec 2026 (issue 36): vehicles tied for a call (equally placed, the same
travel time) are now ordered by the vehicles table, not by how the idle intervals were built, so that a span of the
record gives the whole record's picks (:mod:`core.study.span`); 281 of the 8,555 winners are another vehicle at the
same place, no travel time changed, and the share of calls won by another vehicle than the dispatcher's went from
96.40% to 96.94% (54 calls); the constant before, 3950aefed56808b1."""


def test_the_demo_weeks_calls_table_is_what_it_was_before_the_speed_work(evaluator: CallEvaluator) -> None:
    from core.study.calls import calls_fingerprint
    from core.study.experiments import experiment_calls

    ids = experiment_calls(evaluator.ds, CONDITIONS["1W-nC"], sample=None, seed=0)
    calls = evaluator.evaluate_many(ids)
    assert len(calls) == 8555
    assert calls_fingerprint(calls) == DEMO_WEEK_CALLS


def test_the_demo_week_in_a_workers_chunks_is_the_same_table(evaluator: CallEvaluator) -> None:
    """A worker evaluates 500 calls a job with a fresh evaluator: its routes are timed ahead of its calls."""
    from core.study.calls import calls_fingerprint, calls_table
    from core.study.experiments import experiment_calls

    fresh = CallEvaluator(evaluator.ds, evaluator.engine)
    ids = experiment_calls(fresh.ds, CONDITIONS["1W-nC"], sample=None, seed=0)
    rows = [e for k in range(0, len(ids), 500) for e in fresh.evaluate_batch(ids[k : k + 500])]
    assert calls_fingerprint(calls_table(rows)) == DEMO_WEEK_CALLS


def test_rows_gathered_in_parts_make_the_same_table(
    evaluator: CallEvaluator, monkeypatch: pytest.MonkeyPatch
) -> None:
    import core.study.evaluation

    ids = calls_in(evaluator.ds, CONDITIONS["1W-nC"])["incident_id"].tolist()[:700]
    whole = evaluator.evaluate_many(ids)
    monkeypatch.setattr(core.study.evaluation, "ROWS_AT_ONCE", 300)
    pd.testing.assert_frame_equal(evaluator.evaluate_many(ids), whole)
    assert evaluator.evaluate_many([]).empty


@pytest.mark.parametrize("profile", ["blue-light", "straight-line"])
def test_the_study_auctions_table_is_its_calls_rows(evaluator: CallEvaluator, profile: str) -> None:
    """evaluate_many() makes the study auction's rows as columns: the same table as the calls' own records, also for
    a call alone without bidders, one with, and calls without a historical vehicle."""
    ev = CallEvaluator(evaluator.ds, evaluator.engine, profile=profile, idle=evaluator.idle)
    ids = calls_in(ev.ds, CONDITIONS["1W-nC"])["incident_id"].tolist()[::7]
    table = ev.evaluate_many(ids)
    pd.testing.assert_frame_equal(table, calls_table(ev.evaluate_batch(ids)))
    lonely, crowded = table[table["n_bidders"] == 0], table[table["n_bidders"] > 2]
    assert len(lonely) and len(crowded) and table["different"].any() and not table["different"].all()
    for one in (lonely["incident_id"].iloc[0], crowded["incident_id"].iloc[0]):
        pd.testing.assert_frame_equal(ev.evaluate_many([one]), calls_table([ev.evaluate(one)]))
    unsent = sorted(set(ev.ds.incidents["incident_id"]) - set(ev.ds.responses["incident_id"]))[:40]
    assert unsent  # (the demo week has calls no vehicle was sent to)
    rows = ev.evaluate_many(unsent)
    pd.testing.assert_frame_equal(rows, calls_table(ev.evaluate_batch(unsent)))
    assert rows["historical_vehicle"].isna().all() and rows["historical_travel_s"].isna().all()


@pytest.mark.parametrize(
    ("preset", "mechanism"), [("study", "ssi"), ("balanced", "ssi"), ("study", "closest")]
)
def test_a_call_alone_with_its_breakdown_is_the_row_of_the_batch(
    evaluator: CallEvaluator, preset: str, mechanism: str
) -> None:
    """evaluate() (every factor, for the reviewer) and evaluate_many() (the factors that weigh) agree call by call."""
    from core.dispatch import read_weights
    from core.study.evaluation import CallEvaluator as Evaluator

    ev = Evaluator(
        evaluator.ds, evaluator.engine, weights=read_weights(preset), mechanism=mechanism, idle=evaluator.idle
    )
    ids = calls_in(ev.ds, CONDITIONS["1W-nC"])["incident_id"].tolist()[::60]
    table = ev.evaluate_many(ids)
    alone = calls_table([ev.evaluate(i) for i in ids])
    pd.testing.assert_frame_equal(alone, table)
    assert table["n_bidders"].sum() > len(ids)  # not a trivial table: more than one bidder a call
