"""Runs for the dashboard: each call's explanation stored with its result; the engine benchmark as a job."""

from __future__ import annotations

import json

import pytest
from redis import Redis

from core.call_detail import explain
from core.evaluation import CallEvaluator
from core.experiments import benchmark_engines
from core.incidents import Dataset
from core.routing import RoutingEngine
from workers.embedded import spawn_workers
from workers.queue import submit_benchmark, submit_calls, wait
from workers.results import key, read_benchmark, read_detail, read_progress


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
    assert read_benchmark(conn, bench.run_id) is None
    with spawn_workers(redis_url, 2):
        for run in (plain, detailed, bench):
            assert wait(conn, run.run_id, timeout_s=120)
    assert conn.hlen(key(plain.run_id, "details")) == 0
    assert conn.hlen(key(detailed.run_id, "details")) == len(ids) == read_progress(conn, detailed.run_id).done
    evaluator = CallEvaluator(demo, engine)
    for iid in ids[::15]:
        stored = read_detail(conn, detailed.run_id, iid)
        assert stored is not None
        assert stored == json.loads(json.dumps(explain(evaluator, evaluator.evaluate(iid))))
    journeys = read_benchmark(conn, bench.run_id)
    direct = benchmark_engines(demo, engine, n=50, seed=3).journeys
    assert journeys is not None and list(journeys["incident_id"]) == list(direct["incident_id"])
    assert journeys["blue-light_s"].to_numpy() == pytest.approx(
        direct["blue-light_s"].to_numpy(), nan_ok=True
    )
