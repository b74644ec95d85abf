"""``bluelight worker --processes N``: workers forked after one read of the data set, on a real Redis.

The pool's workers are found as the children the kernel lists for the pool's process (Linux's /proc), so the
tests see the processes themselves, not what they told Redis.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from redis import Redis
from rq import Worker
from rq.job import Job
from rq.serializers import JSONSerializer

from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.evaluation import CallEvaluator
from workers.embedded import spawn_workers
from workers.queue import submit_calls, wait
from workers.results import read_results

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads a process's children from /proc"),
]


def children_of(pid: int) -> set[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return {int(p) for p in path.read_text().split()} if path.exists() else set()


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"  # a zombie has exited


def until(check: Callable[[], bool], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


@contextmanager
def pool_of_two(redis_url: str) -> Iterator[tuple[subprocess.Popen[bytes], set[int]]]:
    """``bluelight worker --processes 2``, once both its workers work (rq lists them): the pool's process and theirs.

    Not sooner: a stop sent in a worker's first moments, while rq starts its scheduler process, can still be missed
    on a loaded machine (the closing note of 24 Dec says what is known of it)."""
    with spawn_workers(redis_url, 2, pool=True) as procs:
        assert len(procs) == 1  # one process: the pool
        conn = Redis.from_url(redis_url)
        until(lambda: len(children_of(procs[0].pid)) == 2 and len(Worker.all(connection=conn)) == 2)
        yield procs[0], children_of(procs[0].pid)


def test_a_pool_of_two_forked_workers_gives_the_cores_results(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str, engine: RoutingEngine
) -> None:
    ids = demo.incidents["incident_id"].tolist()[:240]
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="pool", chunk_size=20)
    with pool_of_two(redis_url) as (_, workers):
        assert wait(conn, run.run_id, timeout_s=120)
        assert {w.pid for w in Worker.all(connection=conn)} == workers  # the forks work, the pool does not
    got = read_results(conn, run.run_id).set_index("incident_id")
    direct = CallEvaluator(demo, engine, estimator="corrected", neighbourhood="london").evaluate_many(ids)
    direct = direct.set_index("incident_id").loc[got.index]
    assert sorted(got.index) == sorted(ids)
    for col in ("historical_travel_s", "winner_travel_s", "n_bidders"):
        assert got[col].to_numpy(float) == pytest.approx(direct[col].to_numpy(float), nan_ok=True)
    assert (got["winner_vehicle"].fillna("") == direct["winner_vehicle"].fillna("")).all()
    names = {Job.fetch(j, connection=conn, serializer=JSONSerializer).worker_name for j in run.job_ids}
    assert 1 <= len(names) <= 2


def test_one_sigterm_stops_the_pool_and_every_worker_of_it(redis_url: str) -> None:
    with pool_of_two(redis_url) as (pool, workers):
        pool.send_signal(signal.SIGTERM)
        assert pool.wait(timeout=30) == 0
    assert not any(alive(w) for w in workers)


def test_a_worker_that_dies_is_replaced_and_the_run_still_completes(
    conn: Redis, redis_url: str, demo: Dataset, fingerprint: str
) -> None:
    with pool_of_two(redis_url) as (pool, first):
        victim = min(first)
        os.kill(victim, signal.SIGKILL)
        until(lambda: len(children_of(pool.pid)) == 2 and victim not in children_of(pool.pid))
        assert len(children_of(pool.pid) & first) == 1  # the other one worked on
        ids = demo.incidents["incident_id"].tolist()[300:360]
        run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label="replaced", chunk_size=20)
        assert wait(conn, run.run_id, timeout_s=120)
    assert len(read_results(conn, run.run_id)) == 60


def test_the_workers_do_not_outlive_a_pool_killed_outright(redis_url: str) -> None:
    with pool_of_two(redis_url) as (pool, workers):
        pool.send_signal(signal.SIGKILL)
        pool.wait()
        until(lambda: not any(alive(w) for w in workers), timeout_s=30)
