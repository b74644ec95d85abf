"""Sweeps through the workers: each item of a sweep (:mod:`core.simulation.sweep`) is a job; the submitter gathers them.

A sweep is a run like the replay's (:mod:`workers.queue`): its id is a digest of its kind and items, so submitting
the same sweep twice, or again after Redis lost it, makes no second copy of any result; each job holds a lease
while it runs, so a dead worker's item is run again by :func:`workers.queue.reconcile`. Results are stored per item
and read back in the items' order, so what a sweep returns does not depend on which worker ran what, or when.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from redis import Redis
from rq.registry import StartedJobRegistry

from core.errors import BluelightError
from core.simulation.sweep import Item, Mapper, Result, check_kind
from workers.queue import DEFAULT_QUEUE, Run, _queue, _submit, wait
from workers.results import Progress, key, read_meta

__all__ = [
    "SWEEP_JOB_TIMEOUT_S",
    "SweepFailed",
    "SweepProgress",
    "submit_sweep",
    "sweep_results",
    "through_workers",
]

SWEEP_JOB_TIMEOUT_S = 4 * 3600
"""An item may simulate a week under a dozen configurations; its lease, not this, notices a dead worker."""


class SweepFailed(BluelightError, RuntimeError):
    """An item failed for good (its reason is the job's), or the sweep did not end in time."""


@dataclass(frozen=True)
class SweepProgress:
    """Items done, items running now, and all."""

    done: int
    running: int
    total: int


def submit_sweep(conn: Redis, kind: str, items: Sequence[Item], *, queue: str = DEFAULT_QUEUE) -> Run:
    """Record a sweep and enqueue a job per item without a result; idempotent for equal inputs.

    Raises
    ------
    ConfigError
        Before anything is queued, for a kind that is no sweep's.
    """
    check_kind(kind)
    params = {"job": "sweep", "kind": kind, "items": list(items), "timeout_s": SWEEP_JOB_TIMEOUT_S}
    label = f"sweep {kind} ({len(items)} items)"
    return _submit(conn, params, [[str(k)] for k in range(len(items))], label, queue)


def sweep_results(conn: Redis, run_id: str) -> list[Result] | None:
    """Every item's result in the items' order, or None while any is missing (or there is no such sweep)."""
    items = read_meta(conn, run_id).get("items")
    if not items:
        return None
    raw = conn.hmget(key(run_id, "results"), [str(k) for k in range(len(items))])
    if any(r is None for r in raw):
        return None
    return [json.loads(r) for r in raw if r is not None]


def _running(conn: Redis, queue: str, run: Run) -> int:
    started = StartedJobRegistry(queue=_queue(conn, queue))
    mine = set(run.job_ids)
    return sum(job_id in mine for job_id in started.get_job_ids())


def through_workers(
    conn: Redis,
    *,
    queue: str = DEFAULT_QUEUE,
    timeout_s: float = 24 * 3600,
    on_progress: Callable[[SweepProgress], None] | None = None,
) -> Mapper:
    """The :data:`~core.simulation.sweep.Mapper` that makes each item a job for the workers on ``queue``; waits for all.

    The mapper raises :class:`SweepFailed` when an item failed for good (the reason its job gave) or the sweep is
    not done within ``timeout_s``.
    """

    def run_sweep(kind: str, items: Sequence[Item]) -> list[Result]:
        def submit() -> Run:
            return submit_sweep(conn, kind, items, queue=queue)

        run = submit()

        def show(progress: Progress) -> None:
            if progress.failures:
                reasons = "; ".join(f"{j}: {r}" for j, r in progress.failures.items())
                msg = f"sweep {kind}, run {run.run_id}: {reasons}"
                raise SweepFailed(msg)
            if on_progress is not None:
                on_progress(SweepProgress(progress.done, _running(conn, queue, run), progress.total))

        if not wait(conn, run.run_id, timeout_s=timeout_s, on_progress=show, resubmit=submit):
            msg = f"sweep {kind}, run {run.run_id}: not done after {timeout_s:.0f} s; is a worker running?"
            raise SweepFailed(msg)
        results = sweep_results(conn, run.run_id)
        assert results is not None  # complete: every item has its result
        return results

    return run_sweep
