"""Locust: a CAD playing the demo week's calls and vehicle statuses into the live API at a multiple of real time.

    BLUELIGHT_API_TOKEN=T BLUELIGHT_LOAD_SPEED=10 locust -f bench/locustfile.py --headless -u 40 -r 40 -t 10m \\
        --host http://127.0.0.1:8050

Run by ``bench/bench_load.py`` (which starts the Procfile's gunicorn web process and two workers on a private Redis).
Every message of the bundled demo week's second day from 08:00 is due at its recorded time divided by
``BLUELIGHT_LOAD_SPEED``; the users take the messages in order, each waiting for its due time, and a user that
posted a call polls it until its recommendation is readable: that wait is recorded as the request
``recommendation`` (type ``READABLE``), from the POST to the first answer that is not pending. Refusals are
failures; the posted calls are checked stored at the end (``BLUELIGHT_LOAD_OUT``: a JSON summary).
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import Any

from locust import HttpUser, events, task
from locust.exception import StopUser

from bluelight.feed import Message, timeline
from core.io import bundled_demo_start, read_dataset
from core.io.dataset import bundled_demo_path

SPEED = float(os.environ.get("BLUELIGHT_LOAD_SPEED", "10"))
TOKEN = os.environ.get("BLUELIGHT_API_TOKEN", "")
_DAY = bundled_demo_start().toordinal() + 1
_MESSAGES: list[Message] = []
_NEXT = [0]
_LOCK = threading.Lock()
_START: list[float] = []
_POSTED: set[str] = set()


@events.test_start.add_listener
def _load(environment: Any, **_kw: Any) -> None:
    from datetime import date

    ds = read_dataset(bundled_demo_path())
    _MESSAGES[:] = timeline(ds, date.fromordinal(_DAY), start_hour=8.0, hours=16.0)
    _START[:] = [time.monotonic()]


def _take() -> tuple[Message, float] | None:
    """The next message and when it is due (monotonic seconds), or None when the day is played."""
    with _LOCK:
        k = _NEXT[0]
        if k >= len(_MESSAGES):
            return None
        _NEXT[0] += 1
    m = _MESSAGES[k]
    due = _START[0] + (m.time - _MESSAGES[0].time).total_seconds() / SPEED
    return m, due


class Cad(HttpUser):
    """One of the CAD's connections: posts the next message when it is due; follows a call to its recommendation."""

    def on_start(self) -> None:
        self.client.headers["Authorization"] = f"Bearer {TOKEN}"

    @task
    def next_message(self) -> None:
        taken = _take()
        if taken is None:
            raise StopUser
        m, due = taken
        time.sleep(max(0.0, due - time.monotonic()))
        name = "/api/v1/calls" if m.incident_id else "/api/v1/vehicles/{id}/status"
        with self.client.post(m.path, json=m.body, name=name, catch_response=True) as answer:
            if answer.status_code != 202:
                answer.failure(f"{answer.status_code}: {answer.text[:200]}")
                return
        if m.incident_id is None:
            return
        with _LOCK:
            _POSTED.add(m.incident_id)
        posted = time.perf_counter()
        while True:
            got = self.client.get(f"/api/v1/calls/{m.incident_id}", name="/api/v1/calls/{id}")
            body = got.json() if got.status_code == 200 else {}
            if body.get("status") not in (None, "pending"):
                events.request.fire(
                    request_type="READABLE",
                    name="recommendation",
                    response_time=(time.perf_counter() - posted) * 1000,
                    response_length=0,
                    exception=None if body.get("status") == "ready" else RuntimeError(body.get("status")),
                    context={},
                )
                return
            if time.perf_counter() - posted > 60:
                events.request.fire(
                    request_type="READABLE",
                    name="recommendation",
                    response_time=60_000,
                    response_length=0,
                    exception=TimeoutError("no recommendation within 60 s"),
                    context={},
                )
                return
            time.sleep(0.05)


@events.test_stop.add_listener
def _report(environment: Any, **_kw: Any) -> None:
    """Every posted call read back (stored?), and the summary written where ``BLUELIGHT_LOAD_OUT`` says."""
    import urllib.request

    host = environment.host
    stored = 0
    for iid in sorted(_POSTED):
        ask = urllib.request.Request(
            f"{host}/api/v1/calls/{iid}", headers={"Authorization": f"Bearer {TOKEN}"}
        )
        try:
            with urllib.request.urlopen(ask, timeout=10) as answer:
                stored += answer.status == 200
        except OSError:
            pass
    s = environment.stats.get("recommendation", "READABLE")
    total = environment.stats.total
    out = {
        "speed": SPEED,
        "messages_offered": _NEXT[0],
        "calls_posted": len(_POSTED),
        "calls_stored": stored,
        "requests": total.num_requests,
        "failures": total.num_failures,
        "recommendations": s.num_requests,
        "recommendation_failures": s.num_failures,
        "p50_s": s.get_response_time_percentile(0.5) / 1000 if s.num_requests else None,
        "p95_s": s.get_response_time_percentile(0.95) / 1000 if s.num_requests else None,
        "p99_s": s.get_response_time_percentile(0.99) / 1000 if s.num_requests else None,
        "elapsed_s": time.monotonic() - _START[0],
    }
    path = os.environ.get("BLUELIGHT_LOAD_OUT")
    if path:
        Path(path).write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
