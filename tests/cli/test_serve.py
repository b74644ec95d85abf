"""``bluelight serve`` and the Procfile, run for real: HTTP answers, and everything stops with the app."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from rq import Worker

from tests.cli.runner import run
from tests.conftest import demo_day
from workers.embedded import free_port, private_redis
from workers.queue import connect

pytestmark = pytest.mark.slow  # real processes (run with BLUELIGHT_SLOW=1, as CI does)

ROOT = Path(__file__).resolve().parents[2]


def _get(url: str, timeout_s: float = 90) -> str:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as answer:
                return str(answer.read().decode())
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "REDIS_URL"}
    env["PATH"] = f"{Path(sys.executable).parent}:{env.get('PATH', '')}"
    return {**env, **extra}


def test_serve_runs_the_app_with_an_embedded_redis_and_stops_it_all() -> None:
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "bluelight", "serve", "--port", str(port), "--tiles", "off", "--workers", "1"],
        env=_env(),
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        layout = _get(f"http://127.0.0.1:{port}/_dash-layout")
        assert "SYNTHETIC DATA" in layout and "OpenStreetMap" in layout
        assert "Bluelight" in _get(f"http://127.0.0.1:{port}/")
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired as late:  # say what hung, and leave nothing behind for later tests
            alive = proc.poll() is None
            proc.kill()
            _, rest = proc.communicate()
            seen = (
                (late.stderr or b"").decode(errors="replace")
                if isinstance(late.stderr, bytes)
                else late.stderr
            )
            pytest.fail(
                f"no EOF on serve's stderr 60 s after SIGTERM (serve itself still running: {alive}); "
                f"stderr: {(seen or '') + (rest or '')}"
            )
    assert proc.returncode == 0, err
    found = re.search(r"embedded Redis at (redis://127\.0\.0\.1:(\d+)/0) with 1 worker", err)
    assert found, err
    with pytest.raises(OSError):  # the private Redis is gone ...
        connect(found.group(1)).ping()
    left = subprocess.run(["pgrep", "-f", f"worker --url {found.group(1)}"], capture_output=True, text=True)
    assert left.stdout == ""  # ... and so are its workers


def test_serve_with_an_unreachable_redis_is_one_message() -> None:
    code, _, err = run("serve", "--url", f"redis://127.0.0.1:{free_port()}/0", "--tiles", "off")
    assert code == 1 and "cannot reach Redis" in err and "Traceback" not in err


@pytest.mark.skipif(shutil.which("honcho", path=str(Path(sys.executable).parent)) is None, reason="honcho")
def test_the_procfile_runs_web_and_worker_under_honcho() -> None:
    port = free_port()
    with private_redis() as url:
        honcho = str(Path(sys.executable).parent / "honcho")
        proc = subprocess.Popen(
            [honcho, "start", "-f", str(ROOT / "Procfile")],
            cwd=ROOT,
            env=_env(REDIS_URL=url, PORT=str(port), BLUELIGHT_TILE_URL="off"),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        try:
            assert "SYNTHETIC DATA" in _get(
                f"http://127.0.0.1:{port}/_dash-layout"
            )  # gunicorn serves the app
            conn, deadline = connect(url), time.monotonic() + 60
            while Worker.count(connection=conn) < 1:  # and the worker line registered a worker
                assert time.monotonic() < deadline, "no worker registered"
                time.sleep(0.2)
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            out, _ = proc.communicate(timeout=60)
        assert f"Listening at: http://127.0.0.1:{port}" in out  # bound to this machine only
        assert not (
            Path.home() / ".gunicorn" / "gunicorn.ctl"
        ).exists()  # --no-control-socket: nothing in $HOME


def test_a_headless_replay_evaluates_a_day_with_the_corrected_estimator(tmp_path: Path) -> None:
    """``bluelight replay`` with its own Redis and a worker: the day's Category A calls, judged the corrected way
    (as the core judges them: the same mean travel times)."""
    from core.io import bundled_demo_path, open_engine, read_dataset
    from core.study.calls import category_a_gains
    from core.study.evaluation import CallEvaluator

    code, stdout, stderr = run("replay", "--date", str(demo_day(1)), "--ccg", "haringey", "--workers", "1")
    assert code == 0, stderr
    assert "estimator: corrected, neighbourhood: london" in stdout and "SYNTHETIC" in stdout
    demo = read_dataset(bundled_demo_path())
    ids = demo.calls_on(demo_day(1), ccgs=["haringey"])["incident_id"].tolist()
    calls = CallEvaluator(demo, open_engine(), estimator="corrected", neighbourhood="london").evaluate_many(
        ids
    )
    cat_a = calls[calls["category"].isin(["red1", "red2"])]
    assert f"Category A: {len(cat_a):,} ({len(category_a_gains(calls)):,} with an idle bidder)" in stdout
    assert f"historical {cat_a['historical_travel_s'].mean():,.0f} s" in stdout
