"""Starting a worker: load the data set once, then take jobs from the queues until told to stop.

A :class:`rq.SimpleWorker` runs jobs in its own process rather than a fork per job, so the warm state of
:mod:`workers.jobs` (data, routing engine, idle-fleet routes) carries from one job to the next. A worker that dies
mid-job leaves the job to rq's abandoned-job handling (retried while retries are left) and to
:func:`workers.queue.reconcile`.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from pathlib import Path
from types import FrameType

from redis import Redis
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError
from rq import SimpleWorker
from rq.exceptions import StopRequested
from rq.serializers import JSONSerializer

from workers import jobs
from workers.queue import DEFAULT_QUEUE, RedisUnavailable, connect

__all__ = ["MAINTENANCE_INTERVAL_S", "run_worker"]

logger = logging.getLogger(__name__)

MAINTENANCE_INTERVAL_S = 15
"""How often a worker looks for jobs abandoned by dead workers (rq's default is 10 minutes), seconds."""
BURST_WAIT_S = 20.0
"""How long a burst worker waits for Redis before it gives up (a long-running worker waits as long as it takes)."""


def run_worker(
    url: str, *, queues: list[str] | None = None, data_dir: Path | None = None, burst: bool = False
) -> None:
    """Serve the data set and work the queues (``burst``: until they are empty).

    If Redis goes away (restarted, unreachable), rq's worker quits; this loop waits for Redis to come back and
    starts a fresh rq worker in the same process, so the warm data set, engine and routes are kept. A stop
    request (SIGTERM, Ctrl-C) ends it. A burst worker waits at most :data:`BURST_WAIT_S` for Redis.

    Raises
    ------
    RedisUnavailable
        For a burst worker whose Redis cannot be reached within :data:`BURST_WAIT_S`.
    """
    stop = threading.Event()
    fingerprint = jobs.serve(data_dir)
    names = queues or [DEFAULT_QUEUE]
    while True:
        _stop_on_signals(stop)  # between rq workers (waiting for Redis) the stop request is ours to keep
        conn = _connect_when_up(url, stop, give_up_s=BURST_WAIT_S if burst else None)
        if conn is None:
            logger.warning("stop requested while waiting for Redis; stopping")
            return
        worker = _Worker(
            names, connection=conn, serializer=JSONSerializer, maintenance_interval=MAINTENANCE_INTERVAL_S
        )
        worker.stop_event = stop
        logger.info("worker %s on %s serving data set %s", worker.name, names, fingerprint)
        try:
            worker.work(
                burst=burst, logging_level="WARNING", with_scheduler=True
            )  # the scheduler runs delayed retries
        except (RedisConnectionError, RedisTimeoutError) as err:
            if stop.is_set():  # told to stop as Redis went away: rq could not say goodbye to it, and need not
                logger.warning("stopping; Redis at %s is gone (%s)", url, err)
                return
            logger.warning("lost Redis at %s (%s); reconnecting", url, err)
            continue
        if (
            burst or stop.is_set() or worker._shutdown_requested_date is not None
        ):  # a stop, a signal or rq's command
            return
        logger.warning("rq worker stopped (Redis lost?); reconnecting to %s", url)


class _Worker(SimpleWorker):
    """rq's worker, whose stop request (SIGTERM, SIGINT) is also ours.

    rq handles the signal while it works, and then tells Redis it is stopping. With Redis gone that fails, the
    worker's loop sees only a lost connection, and without this it would wait for Redis again instead of stopping.
    """

    stop_event: threading.Event

    def request_stop(self, signum: int, frame: FrameType | None) -> None:
        """The warm stop of rq, with an idle worker's stop raised as SystemExit, which no ``except Exception`` takes.

        rq stops an idle worker by raising StopRequested (an Exception) from the signal handler, wherever the main
        thread is. With Redis gone, rq's dequeue retries, logging each failure; a signal landing inside logging's
        emit has its StopRequested caught there (logging reports its own errors and goes on), and the worker
        retries forever. A SystemExit reaches rq's work loop, which tears down as for StopRequested.
        """
        self.stop_event.set()
        try:
            super().request_stop(signum, frame)  # type: ignore[no-untyped-call]
        except StopRequested:
            raise SystemExit(0) from None


def _stop_on_signals(stop: threading.Event) -> None:
    """Make SIGTERM and SIGINT set ``stop`` (rq installs its own handlers while it works)."""

    def handle(signum: int, _frame: FrameType | None) -> None:
        logger.warning("%s received", signal.Signals(signum).name)
        stop.set()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handle)
        signal.signal(signal.SIGINT, handle)


def _connect_when_up(
    url: str, stop: threading.Event, poll_s: float = 1.0, give_up_s: float | None = None
) -> Redis | None:
    """Connect, waiting for Redis to accept connections; None once ``stop`` is set.

    The first failure is logged with its reason, so a worker pointed at the wrong port says so instead of hanging
    in silence. With ``give_up_s`` the last failure is raised once that long has passed.
    """
    waited = 0
    deadline = None if give_up_s is None else time.monotonic() + give_up_s
    while not stop.is_set():
        try:
            return connect(url)
        except RedisUnavailable as err:
            if deadline is not None and time.monotonic() >= deadline:
                msg = f"{err} (a burst worker waits {give_up_s:g} s at most)"
                raise RedisUnavailable(msg) from err
            if waited == 0:
                logger.warning("waiting for Redis: %s; retrying every %g s", err, poll_s)
            waited += 1
            stop.wait(poll_s)
    return None
