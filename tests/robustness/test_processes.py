"""Process hygiene: what we start stops on one SIGTERM, even while Redis is away."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from tests.conftest import demo_day
from workers.embedded import free_port

pytestmark = pytest.mark.slow  # real processes (run with BLUELIGHT_SLOW=1, as CI does)


def test_a_worker_waiting_for_redis_says_so_and_stops_on_one_sigterm() -> None:
    """A long-running worker waits for Redis as long as it takes; a burst worker gives up and fails within 30 s."""
    url = f"redis://127.0.0.1:{free_port()}/0"  # nothing listens there
    started = time.monotonic()
    burst = subprocess.Popen(
        [sys.executable, "-m", "bluelight", "worker", "--url", url, "--burst"],
        stderr=subprocess.PIPE,
        text=True,
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "bluelight", "worker", "--url", url], stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stderr is not None
        deadline, seen = time.monotonic() + 90, ""
        while "waiting for Redis" not in seen:  # after loading its data set (a few seconds)
            assert time.monotonic() < deadline, seen
            line = proc.stderr.readline()
            assert line or proc.poll() is None, seen
            seen += line
        assert url in seen and "retrying" in seen
        _, said = burst.communicate(timeout=60)
        assert burst.returncode == 1 and time.monotonic() - started <= 30, said
        assert url in said and "a burst worker waits 20 s at most" in said
        assert proc.poll() is None  # the long-running one still waits
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        for p in (proc, burst):
            if p.poll() is None:
                p.kill()
                p.wait()
            if p.stderr is not None:
                p.stderr.close()


def _children(pid: int) -> list[int]:
    """The live (not zombie) child processes of ``pid``, from /proc."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"  # a zombie has exited; only its parent's reaper is missing


def _kill_9_leaves_none(proc: subprocess.Popen[str] | subprocess.Popen[bytes], children: list[int]) -> None:
    """``kill -9`` of ``proc``; then none of ``children`` may be alive 10 s later."""
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _none_alive_soon(children)


def _none_alive_soon(children: list[int]) -> None:
    """None of ``children`` may be alive 10 s from now."""
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children):
        assert time.monotonic() < deadline, [c for c in children if _alive(c)]
        time.sleep(0.1)


def _stderr_until(proc: subprocess.Popen[str], text: str) -> float:
    """Read ``proc``'s stderr until ``text`` (within 60 s, while it runs); the deadline, for what waits next."""
    assert proc.stderr is not None
    deadline, seen = time.monotonic() + 60, ""
    while text not in seen:
        assert time.monotonic() < deadline and proc.poll() is None, seen
        seen += proc.stderr.readline()
    return deadline


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signals are Linux's")
@pytest.mark.parametrize(
    "command",
    [
        ["replay", "--date", str(demo_day(1)), "--workers", "1", "--timeout", "300"],
        ["serve", "--workers", "1", "--port", "0", "--tiles", "off"],
    ],
)
def test_nothing_outlives_a_kill_9_of_its_embedded_parent(command: list[str], tmp_path: Path) -> None:
    if command[0] == "serve":
        command[command.index("0")] = str(free_port())
    with subprocess.Popen(
        [sys.executable, "-m", "bluelight", *command], stderr=subprocess.PIPE, text=True, cwd=tmp_path
    ) as proc:
        _stderr_until(proc, "embedded Redis at")
        children = _children(proc.pid)
        assert len(children) >= 2, children  # redis-server (or fakeredis in-process) and the worker
        _kill_9_leaves_none(proc, children)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signals are Linux's")
def test_the_control_worlds_beside_generate_do_not_outlive_a_kill_9_of_it(tmp_path: Path) -> None:
    """``generate``'s process beside it (bluelight.beside) stops when ``generate`` is killed, half a world kept none."""
    env = {**os.environ, "BLUELIGHT_WORLDS": str(tmp_path / "worlds")}
    cmd = [
        sys.executable,
        "-m",
        "bluelight",
        "generate",
        "--start",
        "2016-01-04",
        "--days",
        "7",
        "--out",
        "week",
    ]
    with subprocess.Popen(cmd, stderr=subprocess.DEVNULL, cwd=tmp_path, env=env) as proc:
        deadline, beside = time.monotonic() + 60, []
        while not beside:  # the process beside, not multiprocessing's resource tracker
            assert time.monotonic() < deadline and proc.poll() is None
            beside = [
                c for c in _children(proc.pid) if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()
            ]
            time.sleep(0.1)
        time.sleep(3)  # into its simulation
        children = _children(proc.pid)
        _kill_9_leaves_none(proc, children)
    assert not list((tmp_path / "worlds").glob("*/truth.json"))  # nothing half made is taken for a world


def test_serve_on_a_busy_port_says_so_before_starting_and_that_an_open_host_needs_a_sign_in() -> None:
    import socket

    with socket.socket() as busy:
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        port = busy.getsockname()[1]
        cmd = ["serve", "--host", "0.0.0.0", "--port", str(port), "--url", "redis://127.0.0.1:1/0"]
        done = subprocess.run(
            [sys.executable, "-m", "bluelight", *cmd], capture_output=True, text=True, timeout=60
        )
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "sign-in is on (--host 0.0.0.0)" in done.stderr
    assert f"--port {port}: cannot listen on 0.0.0.0:{port}" in done.stderr
    assert "Bluelight on http" not in done.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_serve_stops_with_a_message_when_its_embedded_redis_dies(tmp_path: Path) -> None:
    cmd = [
        sys.executable,
        "-m",
        "bluelight",
        "serve",
        "--workers",
        "1",
        "--port",
        str(free_port()),
        "--tiles",
        "off",
    ]
    with subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=tmp_path) as proc:
        _stderr_until(proc, "Bluelight on http")
        redis = [c for c in _children(proc.pid) if "redis-server" in Path(f"/proc/{c}/cmdline").read_text()]
        if not redis:
            proc.terminate()
            pytest.skip("no redis-server binary: the embedded Redis is fakeredis, in-process")
        os.kill(redis[0], signal.SIGKILL)
        assert proc.wait(timeout=15) is not None
        rest = proc.stderr.read()
    assert "the embedded Redis stopped unexpectedly" in rest and "Traceback" not in rest


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_serve_and_everything_it_started_without_a_false_alarm(tmp_path: Path) -> None:
    """A terminal's Ctrl-C signals the whole foreground group: the embedded Redis must not take it as its own stop
    and have ``serve`` report it died (and lost every result) while serve was stopping it anyway."""
    port = free_port()
    cmd = [sys.executable, "-m", "bluelight", "serve", "--workers", "1", "--port", str(port)]
    cmd += ["--tiles", "off", "--state", str(tmp_path / "state")]
    with subprocess.Popen(
        cmd, stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True
    ) as proc:
        deadline = _stderr_until(proc, "Bluelight on http")
        while True:  # serving pages, its workers up
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5).close()
                break
            except OSError:
                assert time.monotonic() < deadline and proc.poll() is None
                time.sleep(0.2)
        time.sleep(2)
        children = _children(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the shell's job is its own process group
        assert proc.wait(timeout=30) is not None
        rest = proc.stderr.read()
    assert "stopped" in rest and "unexpectedly" not in rest and "Traceback" not in rest, rest
    _none_alive_soon(children)


def test_an_idle_workers_stop_is_not_lost_in_code_that_catches_every_error() -> None:
    """The stop a signal raises in an idle worker gets through an ``except Exception`` it lands in (logging's emit,
    where a worker whose Redis died spends its retries), instead of being swallowed there."""
    import logging

    from workers.queue import connect
    from workers.worker import _Worker

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}  # rq's stop replaces them
    worker = _Worker(["stop-test"], connection=connect("redis://127.0.0.1:6379/0"))
    worker.stop_event = threading.Event()

    class SignalledWhileEmitting(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            try:  # as logging.StreamHandler.emit guards its write
                worker.request_stop(signal.SIGTERM, None)
            except Exception:
                self.handleError(record)

    log = logging.getLogger("test-stop-while-logging")
    log.addHandler(SignalledWhileEmitting())
    log.propagate = False
    try:
        with pytest.raises(SystemExit):
            log.error("could not connect to Redis, retrying")
        assert worker.stop_event.is_set()
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)


def test_a_worker_stops_on_one_sigterm_when_redis_died_under_it() -> None:
    """rq answers the signal by telling Redis it stops; with Redis gone that fails, and the worker must stop still."""
    from rq import Worker

    from workers.queue import connect

    port = free_port()
    redis = subprocess.Popen(
        ["redis-server", "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"],
        stdout=subprocess.DEVNULL,
    )
    url = f"redis://127.0.0.1:{port}/0"
    worker = None
    try:
        deadline = time.monotonic() + 10
        while True:
            try:
                conn = connect(url)
                break
            except Exception:
                assert time.monotonic() < deadline, "redis-server did not start"
                time.sleep(0.1)
        worker = subprocess.Popen(
            [sys.executable, "-m", "bluelight", "worker", "--url", url], stderr=subprocess.DEVNULL
        )
        deadline = time.monotonic() + 90
        while Worker.count(connection=conn) < 1:  # registered: working the queue
            assert time.monotonic() < deadline and worker.poll() is None, "the worker did not start"
            time.sleep(0.1)
        redis.kill()
        redis.wait()
        time.sleep(1.0)  # the worker notices and retries
        worker.send_signal(signal.SIGTERM)
        assert worker.wait(timeout=15) == 0
    finally:
        for proc in (worker, redis):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()


def test_a_private_redis_whose_port_was_taken_meanwhile_is_its_own(monkeypatch: pytest.MonkeyPatch) -> None:
    """Tests side by side each start a Redis: one that finds its port taken must not use the other's."""
    import shutil

    from redis import Redis

    from workers import embedded

    if shutil.which("redis-server") is None:
        pytest.skip("no redis-server binary")
    with embedded.private_redis() as other:
        taken = int(other.rsplit(":", 1)[1].split("/")[0])
        ports = iter([taken, free_port()])
        monkeypatch.setattr(embedded, "free_port", lambda: next(ports))
        with embedded.private_redis() as mine:
            assert mine != other
            with Redis.from_url(mine) as a, Redis.from_url(other) as b:
                a.set("owner", "mine")
                assert b.get("owner") is None
                assert a.info("server")["process_id"] != b.info("server")["process_id"]
