"""A run submitted with its call times: each job a span of time, each worker reading only the record around it."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from redis import Redis
from rq.job import Job
from rq.serializers import JSONSerializer

import workers.queue
from core.io.dataset import bundled_demo_path
from core.records.categories import CATEGORY_A
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.calls import calls_fingerprint
from core.study.evaluation import CallEvaluator
from core.study.span import known
from workers.embedded import spawn_workers
from workers.queue import submit_calls, wait
from workers.results import key, read_results


@pytest.mark.slow
def test_a_run_in_spans_reads_only_its_spans_and_gives_the_cores_results(
    conn: Redis,
    redis_url: str,
    demo: Dataset,
    engine: RoutingEngine,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("BLUELIGHT_STAMPS", str(tmp_path / "stamps"))  # the workers inherit it
    monkeypatch.setattr(workers.queue, "SPAN_DAYS", 2)  # the week in 3 spans
    facts, _ = known(bundled_demo_path(), demo)  # what the submitter learnt, stamped for the workers
    inc = demo.incidents[demo.incidents["category"].isin([c.value for c in CATEGORY_A])]
    inc = inc.sample(frac=1.0, random_state=3)  # in no particular order: the run orders them
    ids, times = inc["incident_id"].tolist(), inc["call_time"].tolist()
    run = submit_calls(conn, dataset=facts.fingerprint, incident_ids=ids, label="spans", call_times=times)
    assert len(run.job_ids) == 3
    again = submit_calls(conn, dataset=facts.fingerprint, incident_ids=ids, label="spans", call_times=times)
    assert again.run_id == run.run_id and again.enqueued == 0  # idempotent, as every run
    with spawn_workers(redis_url, 2):
        assert wait(conn, run.run_id, timeout_s=300)
    summaries = [Job.fetch(j, connection=conn, serializer=JSONSerializer).return_value() for j in run.job_ids]
    assert [s["read"] for s in summaries] == ["span"] * 3
    assert sum(s["calls"] for s in summaries) == len(ids)
    core = CallEvaluator(demo, engine, estimator="corrected", neighbourhood="london").evaluate_many(ids)
    stored = read_results(conn, run.run_id)
    order = ["incident_id", *[c for c in core.columns if c != "incident_id"]]
    stored = stored[order].sort_values("incident_id").reset_index(drop=True)
    core = core[order].sort_values("incident_id").reset_index(drop=True)
    core["call_time"] = core["call_time"].astype(str)
    stored["call_time"] = stored["call_time"].astype(str)
    assert calls_fingerprint(stored.astype(core.dtypes.to_dict())) == calls_fingerprint(core)


def test_call_times_must_match_the_calls(conn: Redis) -> None:
    from core.errors import ConfigError

    with pytest.raises(ConfigError, match="2 call times for 3 calls"):
        submit_calls(
            conn,
            dataset="x",
            incident_ids=["a", "b", "c"],
            label="bad",
            call_times=[pd.Timestamp("2016-01-01", tz="UTC")] * 2,
        )


@pytest.mark.parametrize(("days", "spans"), [(366, 12), (730, 24), (140, 4), (84, 3)])
def test_a_long_run_has_spans_that_two_or_four_workers_share_evenly(
    conn: Redis, days: int, spans: int
) -> None:
    """13 spans of four weeks for a year left one of 2 workers a seventh span while the other stood idle."""
    start = pd.Timestamp("2016-01-01", tz="UTC")
    times = [start + pd.Timedelta(hours=6 * k) for k in range(4 * days)]
    ids = [f"c{k}" for k in range(len(times))]
    run = submit_calls(conn, dataset="x", incident_ids=ids, label="year", call_times=times)
    assert len(run.job_ids) == spans
    sizes = [len(json.loads(c)) for c in conn.hgetall(key(run.run_id, "chunks")).values()]
    assert sum(sizes) == len(ids) and max(sizes) - min(sizes) <= 1
