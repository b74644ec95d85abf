"""Starting a worker: load the data set once, then take jobs from the queues until told to stop.

A :class:`rq.SimpleWorker` runs jobs in its own process rather than a fork per job, so the warm state of
:mod:`workers.jobs` (data, routing engine, idle-fleet routes) carries from one job to the next. A worker that dies
mid-job leaves the job to rq's abandoned-job handling (retried while retries are left) and to
:func:`workers.queue.reconcile`.

With ``processes`` above one, the process loads the data set and builds the default evaluation's set-up once,
then forks that many workers, which share it copy-on-write (:func:`run_worker`): on a host with several cores,
one read and one set-up instead of one each, and one copy of the data set in memory.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType

from redis import Redis
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError
from rq import SimpleWorker
from rq.exceptions import StopRequested
from rq.serializers import JSONSerializer

from workers import jobs
from workers.embedded import die_with_parent
from workers.queue import DEFAULT_QUEUE, RedisUnavailable, connect

__all__ = ["MAINTENANCE_INTERVAL_S", "RESTART_DELAY_S", "run_worker"]

logger = logging.getLogger(__name__)

MAINTENANCE_INTERVAL_S = 15
"""How often a worker looks for jobs abandoned by dead workers (rq's default is 10 minutes), seconds."""
BURST_WAIT_S = 20.0
"""How long a burst worker waits for Redis before it gives up (a long-running worker waits as long as it takes)."""
RESTART_DELAY_S = 1.0
"""How long a pool waits before it forks a new worker in place of one that died (not one told to stop)."""
_STOP_SIGNALS = {signal.SIGTERM, signal.SIGINT}


def run_worker(
    url: str,
    *,
    queues: list[str] | None = None,
    data_dir: Path | None = None,
    burst: bool = False,
    processes: int = 1,
) -> None:
    """Serve the data set and work the queues (``burst``: until they are empty) with ``processes`` workers.

    If Redis goes away (restarted, unreachable), rq's worker quits; this loop waits for Redis to come back and
    starts a fresh rq worker in the same process, so the warm data set, engine and routes are kept. A stop
    request (SIGTERM, Ctrl-C) ends it. A burst worker waits at most :data:`BURST_WAIT_S` for Redis.

    With ``processes`` above one, the data set is read and the default evaluation set up here, once, before the
    workers are forked (:func:`_pool`).

    Raises
    ------
    RedisUnavailable
        For a burst worker whose Redis cannot be reached within :data:`BURST_WAIT_S`.
    """
    fingerprint = jobs.serve(data_dir)
    names = queues or [DEFAULT_QUEUE]
    if processes > 1:
        jobs.prepare_default()
        _pool(processes, lambda stop: _work(url, names, fingerprint, burst, stop), burst=burst)
    else:
        _work(url, names, fingerprint, burst, threading.Event())


def _work(url: str, names: list[str], fingerprint: str, burst: bool, stop: threading.Event) -> None:
    """Work the queues until ``stop`` is set (or, ``burst``, they are empty), reconnecting when Redis goes away."""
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


def _pool(n: int, work: Callable[[threading.Event], None], *, burst: bool) -> None:
    """Fork ``n`` processes that each run ``work(stop)``, and wait; one SIGTERM or SIGINT here stops them all.

    The workers share this process's memory as it was at the fork (the data set, the engine, the evaluator set up),
    copy-on-write. Each is in a process group of its own, so a Ctrl-C reaches only this process, which passes it on
    as one SIGTERM each (rq takes a second signal as "stop now, abandon the job"); each also gets SIGTERM if this
    process dies. A worker that dies unasked is replaced after :data:`RESTART_DELAY_S` (not in burst mode, where
    its queue may simply be empty). The stop signals are blocked across each fork, so one that comes as a worker
    starts is held until the worker's own handler can take it, never run by this process's handler in its copy.

    Raises
    ------
    SystemExit
        Non-zero, in burst mode, when a worker failed.
    """
    stop = threading.Event()
    children: dict[int, int] = {}
    arm = die_with_parent()

    def start(slot: int) -> None:
        signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        pid = os.fork()
        if pid == 0:  # the worker: its own stop request and group, gone with its parent
            children.clear()  # its copy names its elder siblings, which are not its to stop
            code = 1
            try:
                stop_worker = threading.Event()
                _stop_on_signals(stop_worker)
                signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # one already sent is taken now
                os.setpgid(0, 0)
                if arm is not None:
                    arm()
                work(stop_worker)
                code = 0
            except SystemExit as done:
                code = done.code if isinstance(done.code, int) else 1
            except BaseException:
                logger.exception("worker %d of the pool failed", slot)
            finally:
                logging.shutdown()
                os._exit(code)
        children[pid] = slot
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)

    def forward(signum: int, _frame: FrameType | None) -> None:
        if not stop.is_set():
            logger.warning("%s received; stopping %d worker(s)", signal.Signals(signum).name, len(children))
            stop.set()
            for pid in list(children):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGTERM)

    previous = {sig: signal.signal(sig, forward) for sig in _STOP_SIGNALS}
    gc.freeze()  # the collector would otherwise write to every shared object it visits, copying its page
    failed = 0
    try:
        for slot in range(n):
            start(slot)
        logger.info("a pool of %d workers: %s", n, ", ".join(map(str, children)))
        while children:
            pid, status = os.wait()
            if pid not in children:
                continue
            slot, code = children.pop(pid), os.waitstatus_to_exitcode(status)
            if code == 0 or stop.is_set():
                continue
            if burst:
                failed += 1
                continue
            logger.warning(
                "worker %d (pid %d) stopped with %d; a new one in %g s", slot, pid, code, RESTART_DELAY_S
            )
            if not stop.wait(RESTART_DELAY_S):
                start(slot)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if failed:
        raise SystemExit(1)


class _Worker(SimpleWorker):
    """rq's worker, whose stop request (SIGTERM, SIGINT) is also ours.

    rq handles the signal while it works, and then tells Redis it is stopping. With Redis gone that fails, the
    worker's loop sees only a lost connection, and without this it would wait for Redis again instead of stopping.
    """

    stop_event: threading.Event

    def _install_signal_handlers(self) -> None:
        """Install rq's handlers, keeping a stop requested before them (while rq was setting up), not losing it.

        A SIGTERM between our handler's and rq's (a pool's workers stopped as they start, say) would otherwise
        leave rq working on with our stop request unseen: rq's loop ends at once on its own flag.
        """
        super()._install_signal_handlers()  # type: ignore[no-untyped-call]
        if self.stop_event.is_set():
            self._stop_requested = True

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
    """Make SIGTERM and SIGINT set ``stop`` (rq installs its own handlers while it works).

    Only in this process: rq's scheduler process, forked as the worker starts, inherits the handler until it
    installs its own, and a stop sent it then would set a ``stop`` no one there reads, leaving it, and the worker
    waiting for it, running on. There the signal does what it does by default.
    """
    owner = os.getpid()

    def handle(signum: int, _frame: FrameType | None) -> None:
        if os.getpid() != owner:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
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
