"""The embedded default: a private Redis on 127.0.0.1 and worker subprocesses, for a machine with neither.

:func:`private_redis` starts ``redis-server`` on a free loopback port if the binary is installed (nothing kept on
disk, or, given a state directory, an append-only file there fsynced every second, so that ``bluelight serve``
restarted after a crash finds what it stored), otherwise fakeredis's TCP server in a thread (nothing kept);
:func:`spawn_workers` starts ``bluelight worker`` processes against it, the very same code path as a production
worker. Both stop when their context ends, and
neither outlives the process that started it: on Linux each child asks the kernel for SIGTERM when its parent
dies (``prctl(PR_SET_PDEATHSIG)``), so a ``kill -9`` of ``bluelight serve`` or ``replay`` leaves nothing behind.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

from redis import Redis
from redis.exceptions import ConnectionError as RedisConnectionError

from core.errors import BluelightError

__all__ = ["StateInUse", "die_with_parent", "free_port", "private_redis", "spawn_workers", "web_process"]

logger = logging.getLogger(__name__)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_PR_SET_PDEATHSIG = 1


def die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that makes the child get SIGTERM when this process dies (Linux; None elsewhere).

    A pool's forked workers call it too, to the same end (:func:`workers.worker.run_worker`), and so does a
    spawned process at its start (:mod:`bluelight.beside`): it pickles, being a partial of a module's function.
    """
    if not sys.platform.startswith("linux"):
        return None
    return functools.partial(_arm, os.getpid())


def _arm(parent: int) -> None:
    """In the child (between fork and exec, or first thing): SIGTERM when ``parent`` dies."""
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def _wait_for(url: str, timeout_s: float = 10.0, alive: subprocess.Popen[bytes] | None = None) -> None:
    """Until ``url`` answers a ping; raises at the deadline, or at once when the server ``alive`` has exited."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            Redis.from_url(url, socket_connect_timeout=0.5).ping()
            return
        except (RedisConnectionError, OSError):
            if time.monotonic() > deadline or (alive is not None and alive.poll() is not None):
                raise
            time.sleep(0.05)


def _stop(server: subprocess.Popen[bytes]) -> None:
    server.terminate()
    server.wait(timeout=10)


_PORT_TRIES = 5
LOCK_WAIT_S = 10.0
"""How long a server waits for a state folder another is letting go of, seconds."""


def _persistence(state_dir: Path | None) -> list[str]:
    """``redis-server``'s arguments: nothing on disk, or an append-only file in ``state_dir`` (fsync each second)."""
    if state_dir is None:
        return ["--save", "", "--appendonly", "no"]
    return ["--save", "", "--dir", str(state_dir), "--appendonly", "yes", "--appendfsync", "everysec"]


@contextmanager
def _locked(state_dir: Path) -> Iterator[int]:
    """Hold ``state_dir``'s lock (two servers on one append-only file would corrupt it); yield its descriptor.

    The ``redis-server`` is handed the descriptor too, so that the lock outlives a killed parent until its server
    has stopped as well.

    Raises
    ------
    StateInUse
        When another process holds it.
    """
    import fcntl

    state_dir.mkdir(parents=True, exist_ok=True)
    with (state_dir / "bluelight.lock").open("w") as lock:
        deadline = time.monotonic() + LOCK_WAIT_S  # a server still stopping (its parent killed) lets go soon
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError as err:
                if time.monotonic() > deadline:
                    msg = f"{state_dir}: another bluelight serve keeps its state there; stop it or use another --state"
                    raise StateInUse(msg) from err
                time.sleep(0.2)
        yield lock.fileno()


class StateInUse(BluelightError, RuntimeError):
    """The state directory is another running ``serve``'s."""


def _own_redis_server(
    binary: str, state_dir: Path | None = None, keep_fds: tuple[int, ...] = ()
) -> tuple[subprocess.Popen[bytes], str]:
    """A ``redis-server`` on a free port, and its URL, once it answers there as itself.

    Between :func:`free_port` and the server's bind another process may take the port (tests run side by side
    each start their own Redis); the server then exits, and a ping would be answered by the other's. So the
    answer must come from our process id, and a lost port is tried again with another.
    """
    for _ in range(_PORT_TRIES):
        port = free_port()
        url = f"redis://127.0.0.1:{port}/0"
        proc = subprocess.Popen(
            [
                binary,
                "--bind",
                "127.0.0.1",
                "--port",
                str(port),
                *_persistence(state_dir),
                "--protected-mode",
                "yes",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=die_with_parent(),
            pass_fds=keep_fds,
            start_new_session=True,  # a terminal's Ctrl-C is for us: we stop the server last, after our workers
        )
        try:
            _wait_for(url, alive=proc)
            with Redis.from_url(url) as probe:
                if probe.info("server")["process_id"] == proc.pid:
                    return proc, url
        except (RedisConnectionError, OSError):
            if proc.poll() is None:  # alive, yet not answering in time: a real failure
                _stop(proc)
                raise
        _stop(proc)
        logger.info("port %d was taken before redis-server bound it; trying another", port)
    msg = f"redis-server lost its port to another process {_PORT_TRIES} times in a row"
    raise OSError(msg)


@contextmanager
def private_redis(
    *,
    prefer_binary: bool = True,
    on_exit: Callable[[int], None] | None = None,
    state_dir: Path | None = None,
) -> Iterator[str]:
    """A Redis only this process knows about; yields its URL.

    ``on_exit(returncode)`` is called (from a watcher thread) if the ``redis-server`` dies while the context is
    still open: everything not yet on disk is gone with it, so the caller should stop rather than carry on.
    ``state_dir``: keep the data there (an append-only file, locked against a second server), and find it there
    when started again; fakeredis, the fallback, keeps nothing and says so.

    Raises
    ------
    StateInUse
        When another server keeps its state in ``state_dir``.
    """
    binary = shutil.which("redis-server") if prefer_binary else None
    if binary:
        with ExitStack() as stack:
            lock = () if state_dir is None else (stack.enter_context(_locked(state_dir)),)
            proc, url = _own_redis_server(binary, state_dir, lock)
            closing = threading.Event()

            def watch() -> None:
                code = proc.wait()
                if not closing.is_set() and on_exit is not None:
                    on_exit(code)

            try:
                logger.info("embedded redis-server on %s", url)
                threading.Thread(target=watch, name="redis-watch", daemon=True).start()
                yield url
            finally:
                closing.set()
                _stop(proc)
        return
    if state_dir is not None:
        logger.warning(
            "no redis-server on this machine: the embedded fakeredis keeps nothing across restarts"
        )
    from fakeredis import TcpFakeServer  # the fallback only: no redis-server on this machine

    port = free_port()
    url = f"redis://127.0.0.1:{port}/0"
    server = TcpFakeServer(("127.0.0.1", port))  # a port taken meanwhile fails here, loudly
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        _wait_for(url)
        logger.info("embedded fakeredis on %s", url)
        yield url
    finally:
        server.shutdown()
        server.server_close()


@contextmanager
def spawn_workers(
    url: str,
    n: int,
    *,
    data_dir: Path | None = None,
    queues: list[str] | None = None,
    pool: bool = False,
) -> Iterator[list[subprocess.Popen[bytes]]]:
    """Start ``n`` worker processes (``python -m bluelight worker``); stop them all when the context ends.

    ``pool``: one ``bluelight worker --processes n`` instead, whose workers share one read of the data set.
    """
    cmd = [sys.executable, "-m", "bluelight", "worker", "--url", url]
    if data_dir is not None:
        cmd += ["--data", str(data_dir)]
    for q in queues or []:
        cmd += ["--queue", q]
    if pool and n > 1:
        cmd, n = [*cmd, "--processes", str(n)], 1
    procs = [subprocess.Popen(cmd, preexec_fn=die_with_parent()) for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@contextmanager
def web_process(
    url: str,
    port: int,
    *,
    data_dir: Path | None = None,
    env: dict[str, str] | None = None,
    timeout_s: float = 120,
) -> Iterator[subprocess.Popen[bytes]]:
    """``bluelight serve`` on 127.0.0.1:``port`` against ``url``'s Redis, its API answering when this yields.

    Its workers are the caller's. It stops when the context ends, and with this process if that dies. For the live
    benchmark and the fault tests, which restart the web process under a feed.
    """
    cmd = [sys.executable, "-m", "bluelight", "serve", "--url", url, "--port", str(port), "--tiles", "off"]
    if data_dir is not None:
        cmd += ["--data", str(data_dir)]
    proc = subprocess.Popen(
        cmd,
        env={**os.environ, **(env or {})},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=die_with_parent(),
    )
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/api/v1/openapi.json", timeout=2).read()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    msg = f"bluelight serve did not answer on port {port} within {timeout_s:.0f} s"
                    raise RuntimeError(msg) from None
                time.sleep(0.2)
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
