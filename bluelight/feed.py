"""A simulated CAD: a recorded day played into the live API, and how long each recommendation took to be readable.

:func:`timeline` turns a day of the data set into the messages a CAD would have sent: each call when it was
answered, and each vehicle's statuses from the responses (dispatched where it was sent from, on scene at the
incident, available where it cleared). :func:`play` sends them at ``speed`` times real time over one keep-alive
connection, in order, and a second connection polls each posted call until its recommendation is readable; the
latency of a call is from just before its POST to the first poll that finds it (polls every
:data:`POLL_S`, so it is over-stated by at most that). Connection errors (a web process restarting) and 429s are
waited out and the message sent again: the API takes a repeat as the same message.
"""

from __future__ import annotations

import http.client
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import date
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import pandas as pd

from core.clock import LONDON_TZ
from core.records.incidents import Dataset

__all__ = ["POLL_S", "FeedReport", "Message", "play", "timeline"]

POLL_S = 0.02
"""How often a pending call is asked for its recommendation, seconds."""
RETRY_FOR_S = 120.0
"""How long a message is retried while the API is unreachable, seconds."""


@dataclass(frozen=True)
class Message:
    """One request of the feed: when (the record's time), where to, what."""

    time: pd.Timestamp
    path: str
    body: dict[str, Any]
    incident_id: str | None = None
    """Set for a call (its latency is measured)."""


def _iso(t: pd.Timestamp) -> str:
    return t.tz_convert("UTC").isoformat()


def timeline(ds: Dataset, day: date, *, start_hour: float = 0.0, hours: float = 24.0) -> list[Message]:
    """The CAD messages of ``hours`` of a London-local ``day`` from ``start_hour``, in time order (calls first on ties).

    Statuses are every response's steps that fall in the window (a vehicle clearing from an earlier job reports
    too), so the fleet's picture builds up as the feed plays; vehicles that have not reported yet keep the data
    set's estimate on the server.
    """
    begin = pd.Timestamp(day, tz=LONDON_TZ) + pd.Timedelta(hours=start_hour)
    end = begin + pd.Timedelta(hours=hours)
    inc = ds.incidents
    calls = inc[(inc["call_time"] >= begin) & (inc["call_time"] < end)].sort_values(
        "call_time", kind="stable"
    )
    out: list[tuple[pd.Timestamp, int, Message]] = []
    for call in calls.to_dict("records"):
        t = call["call_time"]
        body = {
            "incident_id": str(call["incident_id"]),
            "call_time": _iso(t),
            "lat": float(call["lat"]),
            "lon": float(call["lon"]),
            "category": str(call["category"]),
        }
        out.append((t, 0, Message(t, "/api/v1/calls", body, str(call["incident_id"]))))
    r = ds.responses[(ds.responses["clear_time"] >= begin) & (ds.responses["dispatch_time"] < end)]
    where = inc.set_index("incident_id")[["lat", "lon"]]
    for row in r.to_dict("records"):
        steps = [(row["dispatch_time"], "dispatched", row["dispatch_lat"], row["dispatch_lon"])]
        if pd.notna(row["arrival_time"]):
            scene_lat, scene_lon = where.loc[row["incident_id"]]
            steps.append((row["arrival_time"], "on_scene", scene_lat, scene_lon))
        steps.append((row["clear_time"], "available", row["clear_lat"], row["clear_lon"]))
        for t, status, lat, lon in steps:
            if pd.isna(t) or not begin <= t < end or not (np.isfinite(lat) and np.isfinite(lon)):
                continue
            body = {"time": _iso(t), "status": status, "lat": float(lat), "lon": float(lon)}
            if status != "available":  # the CAD says which call the vehicle was sent to
                body["incident_id"] = str(row["incident_id"])
            out.append((t, 1, Message(t, f"/api/v1/vehicles/{row['vehicle_id']}/status", body)))
    out.sort(key=lambda m: (m[0], m[1]))
    return [m for _, _, m in out]


@dataclass
class FeedReport:
    """What a feed did: messages sent and refused, and each call's latency to a readable recommendation."""

    sent: int = 0
    calls: int = 0
    refused: list[tuple[str, str]] = field(default_factory=list)
    """(path, the API's answer) of every message refused (a 4xx other than 429), in the order sent."""
    latency_s: dict[str, float] = field(default_factory=dict)
    """Incident id -> seconds from its POST to its recommendation being readable."""
    posted_at: dict[str, float] = field(default_factory=dict)
    """Incident id -> when its POST was sent (seconds since the epoch: a browser's clock can be set beside it)."""
    unanswered: list[str] = field(default_factory=list)
    """Calls with no recommendation when the feed stopped waiting."""
    lag_s: float = 0.0
    """How far behind its schedule the feed fell at worst, seconds (a slow API shows here)."""
    retries: int = 0
    wall_s: float = 0.0

    def percentiles(self) -> dict[str, float]:
        """p50, p95, p99 and the maximum of the latencies, seconds."""
        x = np.array(list(self.latency_s.values()), dtype=float)
        if not len(x):
            return {}
        return {
            "p50": float(np.percentile(x, 50)),
            "p95": float(np.percentile(x, 95)),
            "p99": float(np.percentile(x, 99)),
            "max": float(x.max()),
        }


class _Client:
    """One keep-alive HTTP connection to the API, which retries while the server is unreachable."""

    def __init__(self, url: str, token: str) -> None:
        parts = urlsplit(url)
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port or 80
        self.headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
        self.conn: http.client.HTTPConnection | None = None
        self.retries = 0

    def request(self, method: str, path: str, body: dict[str, Any] | None = None) -> tuple[int, Any]:
        deadline = time.monotonic() + RETRY_FOR_S
        payload = None if body is None else json.dumps(body)
        while True:
            try:
                if self.conn is None:
                    self.conn = http.client.HTTPConnection(self.host, self.port, timeout=30)
                self.conn.request(method, path, body=payload, headers=self.headers)
                answer = self.conn.getresponse()
                data = answer.read()
                if answer.status == 429 and time.monotonic() < deadline:
                    self.retries += 1
                    time.sleep(0.05)
                    continue
                return answer.status, json.loads(data) if data else None
            except (OSError, http.client.HTTPException):
                if self.conn is not None:
                    self.conn.close()
                self.conn = None
                if time.monotonic() > deadline:
                    raise
                self.retries += 1
                time.sleep(0.2)


def play(
    messages: list[Message],
    *,
    url: str,
    token: str,
    speed: float = 10.0,
    wait_s: float = 30.0,
    on_sent: Callable[[int], None] | None = None,
) -> FeedReport:
    """Send ``messages`` at ``speed`` × real time (module docstring); wait up to ``wait_s`` for the last answers."""
    report = FeedReport()
    sender, poller = _Client(url, token), _Client(url, token)
    pending: dict[str, float] = {}
    lock = threading.Lock()
    done = threading.Event()

    def poll() -> None:
        while True:
            with lock:
                waiting = list(pending.items())
            if not waiting and done.is_set():
                return
            for iid, posted in waiting:
                status, body = poller.request("GET", f"/api/v1/calls/{iid}")
                if status == 200 and body["status"] != "pending":
                    seen = time.perf_counter()
                    with lock:
                        report.latency_s[iid] = seen - posted
                        del pending[iid]
            time.sleep(POLL_S)

    watcher = threading.Thread(target=poll, name="feed-poll", daemon=True)
    watcher.start()
    started = time.perf_counter()
    t0 = messages[0].time if messages else pd.Timestamp(0, tz="UTC")
    for m in messages:
        due = started + (m.time - t0).total_seconds() / speed
        now = time.perf_counter()
        if due > now:
            time.sleep(due - now)
        report.lag_s = max(report.lag_s, time.perf_counter() - due)
        posted, posted_at = time.perf_counter(), time.time()
        status, body = sender.request("POST", m.path, m.body)
        report.sent += 1
        if on_sent is not None:
            on_sent(1)
        if status >= 400:
            report.refused.append(
                (m.path, f"{status}: {body.get('error') if isinstance(body, dict) else body}")
            )
            continue
        if m.incident_id is not None:
            report.calls += 1
            report.posted_at.setdefault(m.incident_id, posted_at)
            with lock:
                if m.incident_id not in report.latency_s:
                    pending.setdefault(m.incident_id, posted)
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        with lock:
            if not pending:
                break
        time.sleep(0.05)
    done.set()
    with lock:
        report.unanswered = sorted(pending)
        pending.clear()
    watcher.join(timeout=5)
    report.retries = sender.retries + poller.retries
    report.wall_s = time.perf_counter() - started
    return report
