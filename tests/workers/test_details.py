"""Runs for the dashboard: each call's explanation stored with its result; the engine benchmark and the LFB
experiment as jobs."""

from __future__ import annotations

import json

import pytest
from redis import Redis

from core.io.lfb import bundled_lfb_paths, read_lfb_records
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.call_detail import explain
from core.study.evaluation import CallEvaluator
from core.study.experiments import benchmark_engines, fastest_station_calls
from workers.embedded import spawn_workers
from workers.queue import submit_benchmark, submit_calls, submit_lfb_experiment, wait
from workers.results import BENCHMARK_KEY, LFB_KEY, key, read_detail, read_progress, read_table_result


@pytest.mark.slow
def test_details_are_stored_with_their_results(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str, engine: RoutingEngine
) -> None:
    ids = demo.incidents["incident_id"].tolist()[200:260]
    plain = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="plain", chunk_size=20)
    detailed = submit_calls(
        conn, dataset=fingerprint, incident_ids=ids, label="map", chunk_size=20, detail=True
    )
    assert plain.run_id != detailed.run_id  # different work, different runs
    bench = submit_benchmark(conn, dataset=fingerprint, journeys=50, seed=3)
    assert submit_benchmark(conn, dataset=fingerprint, journeys=50, seed=3).enqueued == 0  # idempotent
    assert read_table_result(conn, bench.run_id, BENCHMARK_KEY) is None
    lfb = submit_lfb_experiment(conn, dataset=fingerprint, engine="blue-light", mechanism="ssi")
    assert (
        submit_lfb_experiment(conn, dataset=fingerprint, engine="blue-light", mechanism="ssi").enqueued == 0
    )
    with spawn_workers(redis_url, 2):
        for run in (plain, detailed, bench, lfb):
            assert wait(conn, run.run_id, timeout_s=120)
    assert conn.hlen(key(plain.run_id, "details")) == 0
    assert conn.hlen(key(detailed.run_id, "details")) == len(ids) == read_progress(conn, detailed.run_id).done
    evaluator = (
        CallEvaluator(  # details carry the live coverage, whatever its weight; the corrected estimator
            demo, engine, coverage=True, estimator="corrected", neighbourhood="london"
        )
    )
    for iid in ids[::15]:
        stored = read_detail(conn, detailed.run_id, iid)
        assert stored is not None
        assert stored == json.loads(json.dumps(explain(evaluator, evaluator.evaluate(iid))))
    journeys = read_table_result(conn, bench.run_id, BENCHMARK_KEY)
    direct = benchmark_engines(demo, engine, n=50, seed=3).journeys
    assert journeys is not None and list(journeys["incident_id"]) == list(direct["incident_id"])
    assert journeys["blue-light_s"].to_numpy() == pytest.approx(
        direct["blue-light_s"].to_numpy(), nan_ok=True
    )
    fires = read_table_result(conn, lfb.run_id, LFB_KEY)
    records = read_lfb_records(*bundled_lfb_paths())
    expected = fastest_station_calls(engine, records.fires, records.stations)
    assert fires is not None and len(fires) == len(expected) == 6708
    assert fires["winner_vehicle"].tolist() == expected["winner_vehicle"].tolist()
    assert fires["historical_travel_s"].to_numpy() == pytest.approx(
        expected["historical_travel_s"].to_numpy()
    )
