from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import pandas as pd
import pytest
from redis import Redis
from rq import Queue
from rq.job import Job
from rq.serializers import JSONSerializer

from core.errors import ConfigError
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.evaluation import CallEvaluator
from workers.embedded import spawn_workers
from workers.queue import (
    CHUNK_SIZE,
    MAX_PLAIN_CHUNK_SIZE,
    PLAIN_CHUNK_SIZE,
    PLAIN_JOBS,
    STRANDED_S,
    RedisUnavailable,
    chunk_size_for,
    connect,
    reconcile,
    submit_calls,
    wait,
)
from workers.results import read_meta, read_progress, read_results


def day_calls(demo: Dataset, n: int, offset: int = 0) -> list[str]:
    return demo.incidents["incident_id"].tolist()[offset : offset + n]


def test_a_day_goes_in_small_jobs_and_a_year_in_about_a_hundred() -> None:
    assert chunk_size_for(3_338) == PLAIN_CHUNK_SIZE  # a day: 17 jobs of 200, for the dashboard's second
    assert chunk_size_for(3_338, detail=True) == CHUNK_SIZE
    year = chunk_size_for(439_557)
    assert year == 4_396 and -(-439_557 // year) == PLAIN_JOBS  # every call in a job, about 100 jobs
    assert chunk_size_for(10**8) == MAX_PLAIN_CHUNK_SIZE  # never more than a few seconds of work in one job
    assert chunk_size_for(0) == PLAIN_CHUNK_SIZE


def test_a_long_run_is_submitted_in_the_default_chunks(conn: Redis, demo: Dataset, fingerprint: str) -> None:
    ids = demo.incidents["incident_id"].tolist()
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="long")
    assert len(run.job_ids) == -(-len(ids) // chunk_size_for(len(ids)))
    assert read_meta(conn, run.run_id)["estimator"] == "corrected"  # the default, recorded with the run
    for bad in ({"estimator": "best"}, {"neighbourhood": "europe"}):  # refused before anything is queued
        with pytest.raises(ConfigError, match="is not one of"):
            submit_calls(conn, dataset=fingerprint, incident_ids=ids[:5], label="bad", **bad)


@pytest.mark.slow
def test_a_run_through_real_workers_matches_the_core(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str, engine: RoutingEngine
) -> None:
    ids = day_calls(demo, 120)
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="test", chunk_size=25)
    assert run.enqueued == 5 and len(run.job_ids) == 5
    assert read_progress(conn, run.run_id).done == 0
    with spawn_workers(redis_url, 2):
        assert wait(conn, run.run_id, timeout_s=120)
    got = read_results(conn, run.run_id).set_index("incident_id")
    assert sorted(got.index) == sorted(ids)
    corrected = CallEvaluator(
        demo, engine, estimator="corrected", neighbourhood="london"
    )  # submit_calls' default
    direct = corrected.evaluate_many(ids).set_index("incident_id")
    for col in ("historical_travel_s", "winner_travel_s", "n_bidders"):
        assert got[col].to_numpy(float) == pytest.approx(
            direct.loc[got.index, col].to_numpy(float), nan_ok=True
        )
    assert (got["winner_vehicle"].fillna("") == direct.loc[got.index, "winner_vehicle"].fillna("")).all()
    # the workers kept their state warm: later jobs of a worker report more jobs done by that process
    results = [Job.fetch(j, connection=conn, serializer=JSONSerializer).return_value() for j in run.job_ids]
    assert max(r["worker_jobs"] for r in results) >= 2


@pytest.mark.slow
def test_double_submission_at_once_gives_one_set_of_results(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str
) -> None:
    ids = day_calls(demo, 60, 500)
    runs: list[object] = []
    barrier = threading.Barrier(2)

    def submit() -> None:
        barrier.wait()
        runs.append(
            submit_calls(
                connect(redis_url), dataset=fingerprint, incident_ids=ids, label="twice", chunk_size=20
            )
        )

    threads = [threading.Thread(target=submit) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    a, b = runs
    assert a.run_id == b.run_id  # type: ignore[attr-defined]
    assert a.enqueued + b.enqueued == 3  # type: ignore[attr-defined]  # each chunk enqueued exactly once
    assert conn.llen("rq:queue:dispatch") == 3
    with spawn_workers(redis_url, 1):
        assert wait(conn, a.run_id, timeout_s=120)  # type: ignore[attr-defined]
        # submitting again after completion enqueues nothing and changes nothing
        again = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="twice", chunk_size=20)
        assert again.enqueued == 0
    assert len(read_results(conn, a.run_id)) == 60  # type: ignore[attr-defined]


@pytest.mark.slow
def test_a_job_that_raises_fails_with_its_reason_and_others_finish(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str
) -> None:
    good = day_calls(demo, 40, 900)
    ids = [*good[:20], "NO-SUCH-CALL", *good[20:]]  # chunks of 20: the bad id opens the second chunk
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="bad", chunk_size=20)
    bad_job = run.job_ids[1]
    with spawn_workers(redis_url, 1):
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            progress = read_progress(conn, run.run_id)
            bad = Job.fetch(bad_job, connection=conn, serializer=JSONSerializer)
            if progress.done >= 21 and bad.get_status() == "failed":
                break
            time.sleep(0.2)
    assert bad.get_status() == "failed" and bad.retries_left == 0  # bad input is not retried
    assert "NO-SUCH-CALL" in (bad.latest_result().exc_string or "")
    assert "is not in data set" in progress.failures[bad_job]
    done = set(read_results(conn, run.run_id)["incident_id"])
    assert set(good[:20]) <= done and good[39] in done  # the other chunks are unaffected
    assert not set(good[20:39]) & done  # the failed chunk stored nothing
    # a job for a data set the worker does not serve fails clearly too
    other = submit_calls(conn, dataset="not-this-one", incident_ids=good[:5], label="other")
    with spawn_workers(redis_url, 1):
        deadline = time.monotonic() + 60
        while not read_progress(conn, other.run_id).failures and time.monotonic() < deadline:
            time.sleep(0.2)
    assert "the job asks for not-this-one" in next(iter(read_progress(conn, other.run_id).failures.values()))


@pytest.mark.slow
def test_a_killed_worker_loses_no_result_and_duplicates_none(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str
) -> None:
    ids = day_calls(demo, 1500, 2000)
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="kill", chunk_size=50)
    with spawn_workers(redis_url, 1) as procs:
        until(lambda: read_progress(conn, run.run_id).done >= 300)
        procs[0].send_signal(signal.SIGKILL)
        procs[0].wait()
    assert not read_progress(conn, run.run_id).complete
    with spawn_workers(redis_url, 1):
        finished = wait(conn, run.run_id, timeout_s=150)
    statuses = {j: Job.fetch(j, connection=conn, serializer=JSONSerializer).get_status() for j in run.job_ids}
    assert finished, f"not finished: {read_progress(conn, run.run_id)}; jobs: {statuses}"
    results = read_results(conn, run.run_id)
    assert (
        len(results) == 1500 and results["incident_id"].is_unique and set(results["incident_id"]) == set(ids)
    )
    assert reconcile(conn, run.run_id) == 0


@pytest.mark.slow
def test_a_job_taken_by_a_worker_that_died_before_starting_it_is_run(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str
) -> None:
    """The state a SIGKILL leaves between rq's dequeue (a move to its intermediate list) and the job's start."""
    ids = day_calls(demo, 60, 3600)
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="stranded", chunk_size=20)
    queue = Queue("dispatch", connection=conn, serializer=JSONSerializer)
    _, taken = Queue.lmove(conn, queue.key, timeout=None)  # what a worker does first when it takes a job
    taken = taken.decode()
    assert taken == run.job_ids[0] and taken not in queue.get_job_ids()
    assert Job.fetch(taken, connection=conn, serializer=JSONSerializer).get_status() == "queued"
    assert reconcile(conn, run.run_id) == 0  # first sighting: a live worker could be in that gap
    time.sleep(STRANDED_S + 0.5)
    assert reconcile(conn, run.run_id) == 1 and reconcile(conn, run.run_id) == 0
    assert queue.get_job_ids().count(taken) == 1 and taken not in queue.intermediate_queue.get_job_ids()
    with spawn_workers(redis_url, 1):
        assert wait(conn, run.run_id, timeout_s=90)
    results = read_results(conn, run.run_id)
    assert len(results) == 60 and results["incident_id"].is_unique


def test_unreachable_redis_is_one_clear_message() -> None:
    from workers.embedded import free_port

    with pytest.raises(
        RedisUnavailable, match=r"cannot reach Redis at redis://127\.0\.0\.1:\d+/0 .* embedded one"
    ):
        connect(f"redis://127.0.0.1:{free_port()}/0")


def test_results_frame_is_plain_data(conn: Redis) -> None:
    from workers.results import store_results

    store_results(
        conn, "rX", [{"incident_id": "I2", "call_time": "2016-01-04 08:00:00+00:00", "n_bidders": 3}]
    )
    store_results(
        conn, "rX", [{"incident_id": "I2", "call_time": "2016-01-04 08:00:00+00:00", "n_bidders": 3}]
    )
    frame = read_results(conn, "rX")
    assert len(frame) == 1 and isinstance(frame, pd.DataFrame)


@pytest.mark.slow
def test_redis_restarted_during_a_run(demo: Dataset, fingerprint: str) -> None:
    """A Redis without persistence restarts mid-run: the worker reconnects (warm), the submitter notices the run has
    gone and submits it again, and the run completes with exactly one result per call."""
    import subprocess

    from workers.embedded import free_port
    from workers.queue import RunLost

    port = free_port()
    url = f"redis://127.0.0.1:{port}/0"
    cmd = ["redis-server", "--bind", "127.0.0.1", "--port", str(port), "--save", "", "--appendonly", "no"]
    server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    try:
        conn = _connect_soon(url)
        ids = day_calls(demo, 1500, 4000)

        def submit() -> object:
            return submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="restart", chunk_size=50)

        run = submit()
        with spawn_workers(url, 1) as procs:
            until(lambda: read_progress(conn, run.run_id).done >= 300)  # type: ignore[attr-defined]
            server.terminate()
            server.wait()
            time.sleep(2)
            server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
            _connect_soon(url)
            with pytest.raises(RunLost, match="no longer in Redis"):
                wait(conn, run.run_id, timeout_s=5)  # type: ignore[attr-defined]
            assert wait(conn, run.run_id, timeout_s=120, resubmit=submit)  # type: ignore[attr-defined,arg-type]
            assert procs[0].poll() is None  # the same worker process, reconnected
        results = read_results(conn, run.run_id)  # type: ignore[attr-defined]
        assert len(results) == 1500 and results["incident_id"].is_unique
    finally:
        server.terminate()
        server.wait()


def until(done: Callable[[], bool], timeout_s: float = 120.0) -> None:
    """Poll ``done`` until it holds; fail the test (rather than hang CI) after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, f"not done after {timeout_s:.0f} s"
        time.sleep(0.02)


def _connect_soon(url: str) -> Redis:
    deadline = time.monotonic() + 10
    while True:
        try:
            return connect(url)
        except RedisUnavailable:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def test_a_job_that_started_while_reconcile_looked_is_not_run_again(
    conn: Redis, fingerprint: str, demo: Dataset, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker may start a job between ``reconcile`` reading it and reading its status: "started", with no start
    time read yet, is a job starting, not one whose worker died. (Seen in CI: a live call evaluated twice.)"""
    run = submit_calls(conn, dataset=fingerprint, incident_ids=day_calls(demo, 5), label="start-race")
    fetch = Job.fetch

    def fetch_then_start(job_id: str, **kw: Any) -> Job:
        job = fetch(job_id, **kw)  # read while queued ...
        with conn.pipeline() as pipe:  # ... and started by a worker right after, as rq starts a job
            fetch(job_id, **kw).prepare_for_execution("a-worker", pipeline=pipe)
            pipe.execute()
        return job

    monkeypatch.setattr(
        Job, "fetch", staticmethod(fetch_then_start)
    )  # rq's class, which reconcile reads with
    assert reconcile(conn, run.run_id) == 0
    monkeypatch.undo()
    assert Job.fetch(run.job_ids[0], connection=conn, serializer=JSONSerializer).get_status() == "started"


@pytest.mark.slow
def test_a_job_that_finished_while_reconcile_looked_is_not_run_again(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``reconcile`` reads the stored results, then each job's status: a job may finish in between (it stores its
    results, then says "finished"). It must not take that for "finished without results" and run it again."""
    ids = day_calls(demo, 20)
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="race", chunk_size=20)
    with spawn_workers(redis_url, 1):
        assert wait(conn, run.run_id, timeout_s=120)
    hkeys = conn.hkeys
    monkeypatch.setattr(conn, "hkeys", lambda name: [] if str(name).endswith(":results") else hkeys(name))
    assert reconcile(conn, run.run_id) == 0
    assert Job.fetch(run.job_ids[0], connection=conn, serializer=JSONSerializer).get_status() == "finished"
