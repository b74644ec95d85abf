"""``bluelight serve`` killed with ``kill -9`` mid-feed and mid-class, started again on its state folder, has lost
nothing: every call, the dispatcher's "sent" decisions, the training class with its trainee's session, the token."""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from redis import Redis

from bluelight.feed import FeedReport, play, timeline
from core.live import training
from core.records.incidents import Dataset
from tests.conftest import demo_day
from workers import classes, live
from workers.embedded import StateInUse, free_port, private_redis
from workers.queue import connect

pytestmark = pytest.mark.slow  # real processes (run with BLUELIGHT_SLOW=1, as CI does)


@contextmanager
def serving(state: Path, port: int) -> Iterator[tuple[subprocess.Popen[str], str, str | None]]:
    """``bluelight serve`` on ``state``; yields the process, its embedded Redis URL and the API token it generated
    (None: one generated before is still in use)."""
    cmd = ["serve", "--port", str(port), "--tiles", "off", "--workers", "1", "--state", str(state)]
    proc = subprocess.Popen([sys.executable, "-m", "bluelight", *cmd], stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        deadline, seen = time.monotonic() + 90, ""
        while "Bluelight on http" not in seen:
            assert time.monotonic() < deadline and proc.poll() is None, seen
            seen += proc.stderr.readline()
        url = re.search(r"embedded Redis at (redis://\S+) with", seen)
        token = re.search(r"live API token \(generated.*\): (\S+)", seen)
        assert url and f"keeping its data in {state}" in seen, seen
        assert token or "the one generated and printed before" in seen, seen
        yield proc, url.group(1), token.group(1) if token else None
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
        if proc.stderr is not None:
            proc.stderr.close()


def test_a_killed_serve_started_again_has_lost_nothing(tmp_path: Path, demo: Dataset) -> None:
    """Killed a third of the way through a feed, started again on the same port and folder: the feed, retrying
    through the restart with the same token, ends with every call stored once, and the class is still there."""
    state, port = tmp_path / "state", free_port()
    messages = timeline(demo, demo_day(1), start_hour=9, hours=0.5)
    calls = [m.incident_id for m in messages if m.incident_id is not None]
    sent: list[int] = []
    reports: list[FeedReport] = []
    with serving(state, port) as (proc, url, token):
        assert token is not None
        feed = threading.Thread(
            target=lambda: reports.append(
                play(
                    messages,
                    url=f"http://127.0.0.1:{port}",
                    token=token,
                    speed=90,
                    wait_s=150,
                    on_sent=sent.append,
                )
            ),
            daemon=True,
        )
        feed.start()
        conn = connect(url)
        code = classes.new_class(conn)
        classes.save_session(conn, code, "Ada", training.new_session("s1", demo_day(1), calls[:3], "r1", 3))
        deadline = time.monotonic() + 120
        while len(sent) < len(messages) // 3:
            assert time.monotonic() < deadline and feed.is_alive(), len(sent)
            time.sleep(0.05)
        first = live.arrivals(conn, 10_000)[0]
        live.mark_sent(conn, first, "A001", pd.Timestamp.now(tz="UTC"))  # the dispatcher's decision
        before = {"sent": conn.hgetall(live._SENT), "class": sorted(classes.sessions_of(conn, code))}
        conn.close()
        proc.send_signal(signal.SIGKILL)  # mid-feed, no goodbye: its children get SIGTERM from the kernel
        proc.wait()
    with serving(state, port) as (_proc, url2, token2):
        feed.join(timeout=240)
        assert not feed.is_alive() and reports, "the feed did not end"
        conn = connect(url2)
        assert token2 is None and not _holds(conn, token)  # not generated again, and not kept in plain text
        after = {"sent": conn.hgetall(live._SENT), "class": sorted(classes.sessions_of(conn, code))}
        arrived = live.arrivals(conn, 10_000)
        ask = urllib.request.Request(
            f"http://127.0.0.1:{port}/api/v1/calls/{first}", headers={"Authorization": f"Bearer {token}"}
        )
        with urllib.request.urlopen(ask) as answer:  # a call taken before the crash, read after it
            assert json.loads(answer.read())["call"]["incident_id"] == first
    report = reports[0]
    # the generated token survived (as its digest): the feed's posts after the restart were accepted
    assert not report.refused and not report.unanswered, (report.refused, report.unanswered)
    assert sorted(arrived) == sorted(calls), "every call stored, once"
    # every "sent" kept (the dispatcher's mark, and the CAD's allocations before the crash; the feed adds more after)
    assert before["sent"].items() <= after["sent"].items() and len(after["sent"]) > len(before["sent"])
    assert after["class"] == before["class"] == ["Ada"]


@pytest.mark.skipif(
    shutil.which("redis-server") is None, reason="the state folder is redis-server's (CI has it)"
)
def test_a_state_folder_keeps_its_data_and_is_one_servers_at_a_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from workers import embedded

    monkeypatch.setattr(embedded, "LOCK_WAIT_S", 0.5)
    with private_redis(state_dir=tmp_path) as url:
        connect(url).set("kept", "yes")
        with (
            pytest.raises(StateInUse, match="another bluelight serve keeps its state there"),
            private_redis(state_dir=tmp_path),
        ):
            pass
    with private_redis(state_dir=tmp_path) as url:
        assert connect(url).get("kept") == b"yes"
    with private_redis() as url:  # without a folder nothing is kept
        assert connect(url).get("kept") is None


def _holds(conn: Redis, text: str) -> bool:
    """Whether any string, hash, list, set or sorted set in Redis holds ``text`` (in a value or a hash field)."""
    read: dict[Any, Callable[[Any], Any]] = {
        b"string": lambda k: [conn.get(k)],
        b"hash": lambda k: [*conn.hkeys(k), *conn.hvals(k)],
        b"list": lambda k: conn.lrange(k, 0, -1),
        b"set": lambda k: list(conn.smembers(k)),
        b"zset": lambda k: conn.zrange(k, 0, -1),
    }
    for key in conn.scan_iter():
        values = read.get(conn.type(key), lambda _k: [])(key)
        if any(text.encode() in (v or b"") for v in [key, *values]):
            return True
    return False
