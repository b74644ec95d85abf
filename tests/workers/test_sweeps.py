"""Sweeps through real workers (a real redis-server, real rq worker processes) against the same sweep in-process."""

from __future__ import annotations

import signal
import time

import pytest
from redis import Redis

from core.closed_loop.comparison import comparison_items, comparison_table
from core.errors import ConfigError
from core.routing.engine import RoutingEngine
from core.simulation.sweep import in_process
from workers.embedded import spawn_workers
from workers.queue import reconcile
from workers.results import key, lease_key
from workers.sweeps import SweepFailed, SweepProgress, submit_sweep, sweep_results, through_workers


def _without_timings(results: list[dict]) -> list[dict]:
    """The results less each run's seconds, the one figure that depends on the machine and its load."""
    return [
        {**r, "configs": [{k: v for k, v in c.items() if k != "simulate_s"} for c in r["configs"]]}
        for r in results
    ]


@pytest.mark.slow
def test_a_sweep_through_two_workers_is_the_sweep_in_this_process(
    conn: Redis, redis_url: str, engine: RoutingEngine
) -> None:
    items = comparison_items(["surge"], ["closest", "ssi"], 3)
    here = in_process(engine)("closed-loop", items)
    seen: list[SweepProgress] = []
    with spawn_workers(redis_url, 2):
        there = through_workers(conn, on_progress=seen.append)("closed-loop", items)
        again = submit_sweep(conn, "closed-loop", items)  # the same sweep again: nothing new
    assert _without_timings(there) == _without_timings(here)
    table_here, table_there = (comparison_table(items, r).drop(columns="simulate_s") for r in (here, there))
    assert table_there.equals(table_here) and len(table_here) > 0
    assert again.enqueued == 0 and conn.hlen(key(again.run_id, "results")) == 3
    assert seen[-1].done == 3 and max(p.running for p in seen) >= 1


@pytest.mark.slow
def test_a_killed_workers_item_is_run_again_and_stored_once(conn: Redis, redis_url: str) -> None:
    items = comparison_items(["surge"], ["closest"], 2)
    run = submit_sweep(conn, "closed-loop", items)
    with spawn_workers(redis_url, 1) as procs:
        deadline = time.monotonic() + 120
        while not any(conn.exists(lease_key(j)) for j in run.job_ids) and time.monotonic() < deadline:
            time.sleep(0.1)
        procs[0].send_signal(signal.SIGKILL)  # mid-item: its lease lapses, its result was never written
        procs[0].wait()
    assert sweep_results(conn, run.run_id) is None
    with spawn_workers(redis_url, 1):
        results = through_workers(conn, timeout_s=300)("closed-loop", items)
    assert len(results) == 2 and conn.hlen(key(run.run_id, "results")) == 2
    assert reconcile(conn, run.run_id) == 0


def test_an_unknown_sweep_is_refused_before_anything_is_queued(conn: Redis) -> None:
    with pytest.raises(ConfigError, match="unknown sweep 'no-such'"):
        submit_sweep(conn, "no-such", [{"seed": 1}])
    assert conn.dbsize() == 0


@pytest.mark.slow
def test_an_item_that_cannot_run_fails_the_sweep_with_its_reason(conn: Redis, redis_url: str) -> None:
    (item,) = comparison_items(["surge"], ["closest"], 2)[:1]
    broken = {**item, "configs": [{**item["configs"][0], "mechanism": "no-such-mechanism"}]}
    with (
        spawn_workers(redis_url, 1),
        pytest.raises(SweepFailed, match="unknown mechanism 'no-such-mechanism'"),
    ):
        through_workers(conn, timeout_s=120)("closed-loop", [broken])
