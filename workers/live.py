"""Live mode's store in Redis: the calls a CAD sent, the vehicles' status histories, the events a page follows.

Keys (``bluelight:live:…``): ``calls`` (hash: incident id -> the call as first received), ``arrivals`` (list:
incident ids in the order received), ``vehicle:<id>`` (sorted set: the
vehicle's statuses scored by their time, so a call is evaluated with the fleet as it was at the call's time,
whatever arrived since), ``reported`` (set: vehicles that ever reported), ``events`` (stream: call,
recommendation, status and sent events, in order: a page asks for what came after the last one it saw), ``sent``
(hash: incident id -> the vehicle sent: the dispatcher's mark on the page, or the first status from the CAD that
names the call), ``received`` (hash: incident id -> when it was received, epoch seconds), ``evaluations`` (hash:
incident id -> how many times a worker evaluated it; 1 unless work was lost and redone), ``problems`` (list: the
newest requests the API refused, for the live page).

A call's recommendation is the one result of its run (:func:`workers.queue.submit_live_call`), so the run
machinery's guarantees hold: a repeated submission is one run, a dead worker's job is run again, and the first
result stored is the one kept.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, cast

import pandas as pd
from redis import Redis
from redis.exceptions import WatchError

from core.errors import BluelightError
from core.live.shadow import LiveCall, Reported, StatusUpdate
from core.study.call_detail import CallDetail, parse_detail
from workers.results import key

__all__ = [
    "EVENTS_KEPT",
    "DuplicateCall",
    "LiveRecord",
    "arrivals",
    "events_after",
    "last_event",
    "last_event_age_s",
    "latest_statuses",
    "mark_sent",
    "problems",
    "read_call",
    "read_live",
    "received",
    "record_problem",
    "reported_at",
    "reporting",
    "store_call",
    "store_recommendation",
    "store_status",
]

_PREFIX = "bluelight:live"
_CALLS, _ARRIVALS, _REPORTED, _EVENTS, _SENT, _EVALUATIONS, _PROBLEMS, _RECEIVED = (
    f"{_PREFIX}:{k}"
    for k in ("calls", "arrivals", "reported", "events", "sent", "evaluations", "problems", "received")
)
PROBLEMS_KEPT = 100
"""Refused requests kept for the live page."""
EVENTS_KEPT = 100_000
"""Events the stream keeps (about a day of a busy London at 10× speed): a page more behind than that reloads."""
WORKLOAD_WINDOW_S = 12 * 3600
"""A reported vehicle's workload: the jobs it was sent to in the 12 hours before the call (a shift)."""


class DuplicateCall(BluelightError, ValueError):
    """An incident id sent again with other content (the API's 409)."""


def _vehicle_key(vehicle_id: str) -> str:
    return f"{_PREFIX}:vehicle:{vehicle_id}"


def _text(raw: bytes | str | None) -> str:
    return raw.decode() if isinstance(raw, bytes) else str(raw)


def store_call(conn: Redis, call: LiveCall) -> bool:
    """Keep a new call and announce it (one transaction); False for an identical repeat (nothing changes).

    Raises
    ------
    DuplicateCall
        When the id is known with other content: the first version stays.
    """
    body = json.dumps(call.to_json(), sort_keys=True)
    with conn.pipeline() as pipe:
        while True:
            try:
                pipe.watch(_CALLS)  # type: ignore[no-untyped-call]
                old = pipe.hget(_CALLS, call.incident_id)
                if old is not None:
                    pipe.unwatch()
                    if _text(old) != body:
                        msg = f"incident {call.incident_id} was already received with other content"
                        raise DuplicateCall(msg)
                    return False
                pipe.multi()
                pipe.hset(_CALLS, call.incident_id, body)
                pipe.hset(_RECEIVED, call.incident_id, time.time())
                pipe.rpush(_ARRIVALS, call.incident_id)
                pipe.xadd(
                    _EVENTS, {"kind": "call", "id": call.incident_id}, maxlen=EVENTS_KEPT, approximate=True
                )
                pipe.execute()
                return True
            except WatchError:
                continue


def arrivals(conn: Redis, newest: int) -> list[str]:
    """The ids of the ``newest`` calls received, newest first."""
    return [_text(i) for i in reversed(conn.lrange(_ARRIVALS, -newest, -1))]


def read_call(conn: Redis, incident_id: str) -> LiveCall | None:
    """A stored call, or None."""
    raw = conn.hget(_CALLS, incident_id)
    return None if raw is None else LiveCall.from_json(json.loads(raw))


def store_status(conn: Redis, update: StatusUpdate) -> bool:
    """Add a status to its vehicle's history (an identical repeat adds nothing); True when it was new."""
    pipe = conn.pipeline(transaction=True)
    pipe.zadd(
        _vehicle_key(update.vehicle_id),
        {json.dumps(update.to_json(), sort_keys=True): update.time.timestamp()},
    )
    pipe.sadd(_REPORTED, update.vehicle_id)
    added, _ = pipe.execute()
    if added:
        conn.xadd(_EVENTS, {"kind": "status", "id": update.vehicle_id}, maxlen=EVENTS_KEPT, approximate=True)
        if update.incident_id is not None and conn.hexists(_CALLS, update.incident_id):
            sent = {"vehicle_id": update.vehicle_id, "at": update.time.isoformat(), "by": "CAD"}
            if conn.hsetnx(_SENT, update.incident_id, json.dumps(sent)):  # a dispatcher's mark stays
                conn.xadd(
                    _EVENTS, {"kind": "sent", "id": update.incident_id}, maxlen=EVENTS_KEPT, approximate=True
                )
    return bool(added)


def reporting(conn: Redis) -> list[str]:
    """Every vehicle that ever reported, in id order."""
    return sorted(_text(v) for v in conn.smembers(_REPORTED))


def reported_at(conn: Redis, when: pd.Timestamp) -> dict[str, Reported]:
    """Every vehicle that reported by ``when``: its latest status then, and its dispatches in the 12 h before."""
    vehicles = reporting(conn)
    t = when.timestamp()
    pipe = conn.pipeline(transaction=False)
    for v in vehicles:
        pipe.zrevrangebyscore(_vehicle_key(v), t, "-inf", start=0, num=1)
        pipe.zrangebyscore(_vehicle_key(v), t - WORKLOAD_WINDOW_S, t)
    raw = pipe.execute()
    out: dict[str, Reported] = {}
    for k, v in enumerate(vehicles):
        latest, recent = raw[2 * k], raw[2 * k + 1]
        if latest:
            jobs = sum(json.loads(r)["status"] == "dispatched" for r in recent)
            out[v] = Reported(StatusUpdate.from_json(json.loads(latest[0])), jobs)
    return out


def latest_statuses(conn: Redis) -> list[StatusUpdate]:
    """Each reported vehicle's newest status (for the live map)."""
    vehicles = reporting(conn)
    pipe = conn.pipeline(transaction=False)
    for v in vehicles:
        pipe.zrange(_vehicle_key(v), -1, -1)
    return [StatusUpdate.from_json(json.loads(r[0])) for r in pipe.execute() if r]


def store_recommendation(
    conn: Redis, run_id: str, call: LiveCall, detail: CallDetail, rec: dict[str, Any] | None
) -> bool:
    """Keep a call's first evaluation (result and detail together), count the evaluation, announce it.

    Returns whether this evaluation was the one kept (False: another worker's was stored first).
    """
    row = {"incident_id": call.incident_id, "call_time": call.call_time.isoformat(), "recommendation": rec}
    pipe = conn.pipeline(transaction=True)
    pipe.hsetnx(key(run_id, "details"), call.incident_id, json.dumps(detail))
    pipe.hsetnx(key(run_id, "results"), call.incident_id, json.dumps(row))
    pipe.hincrby(_EVALUATIONS, call.incident_id, 1)
    pipe.xadd(
        _EVENTS, {"kind": "recommendation", "id": call.incident_id}, maxlen=EVENTS_KEPT, approximate=True
    )
    _, kept, _, _ = pipe.execute()
    return bool(kept)


def record_problem(conn: Redis, status: int, path: str, message: str) -> None:
    """Keep an authenticated request the API refused (the newest :data:`PROBLEMS_KEPT`) and announce it."""
    entry = json.dumps(
        {"at": pd.Timestamp.now(tz="UTC").isoformat(), "status": status, "path": path, "error": message}
    )
    pipe = conn.pipeline(transaction=True)
    pipe.lpush(_PROBLEMS, entry)
    pipe.ltrim(_PROBLEMS, 0, PROBLEMS_KEPT - 1)
    pipe.xadd(_EVENTS, {"kind": "problem", "id": path}, maxlen=EVENTS_KEPT, approximate=True)
    pipe.execute()


def problems(conn: Redis, newest: int = 5) -> list[dict[str, Any]]:
    """The newest refused requests, newest first (``at, status, path, error``)."""
    return [json.loads(e) for e in conn.lrange(_PROBLEMS, 0, newest - 1)]


def mark_sent(conn: Redis, incident_id: str, vehicle_id: str, at: pd.Timestamp) -> None:
    """Record the vehicle the dispatcher says was sent (the latest mark counts) and announce it."""
    pipe = conn.pipeline(transaction=True)
    pipe.hset(_SENT, incident_id, json.dumps({"vehicle_id": vehicle_id, "at": at.isoformat()}))
    pipe.xadd(_EVENTS, {"kind": "sent", "id": incident_id}, maxlen=EVENTS_KEPT, approximate=True)
    pipe.execute()


@dataclass(frozen=True)
class LiveRecord:
    """What is known of a live call: the call, its recommendation and explanation once ready, what was sent."""

    call: LiveCall
    ready: bool
    recommendation: dict[str, Any] | None
    detail: CallDetail | None
    sent: dict[str, str] | None
    evaluations: int
    received_at: float | None = None
    """When the call was received (epoch seconds); None for a call stored before this was kept."""


def read_live(conn: Redis, calls: Mapping[str, str], *, detail: bool = True) -> dict[str, LiveRecord | None]:
    """Live calls' records (``calls``: incident id -> its run id) in one round trip; None for an id never received.

    ``detail=False`` leaves the explanations (routes, a few kB each) unread, for a list.
    """
    pipe = conn.pipeline(transaction=False)
    for incident_id, run_id in calls.items():
        pipe.hget(_CALLS, incident_id)
        pipe.hget(key(run_id, "results"), incident_id)
        if detail:
            pipe.hget(key(run_id, "details"), incident_id)
        pipe.hget(_SENT, incident_id)
        pipe.hget(_EVALUATIONS, incident_id)
        pipe.hget(_RECEIVED, incident_id)
    raw = pipe.execute()
    width = 6 if detail else 5
    out: dict[str, LiveRecord | None] = {}
    for k, incident_id in enumerate(calls):
        call, result, *rest = raw[k * width : (k + 1) * width]
        expl, sent, evaluations, received_at = rest if detail else (None, *rest)
        out[incident_id] = (
            None
            if call is None
            else LiveRecord(
                call=LiveCall.from_json(json.loads(call)),
                ready=result is not None,
                recommendation=None if result is None else json.loads(result)["recommendation"],
                detail=None if expl is None or result is None else parse_detail(expl),
                sent=None if sent is None else json.loads(sent),
                evaluations=int(evaluations or 0),
                received_at=None if received_at is None else float(received_at),
            )
        )
    return out


def last_event(conn: Redis) -> str | None:
    """The id of the newest event (None: none yet), where a page that has just drawn everything starts from."""
    newest = conn.xrevrange(_EVENTS, "+", "-", count=1)
    return _text(newest[0][0]) if newest else None


def last_event_age_s(conn: Redis) -> float | None:
    """Seconds since the newest event (call, status, recommendation, mark), by Redis's own clock; None: no event."""
    newest = last_event(conn)
    if newest is None:
        return None
    seconds, micros = conn.time()
    return max(0.0, seconds + micros / 1e6 - int(newest.split("-")[0]) / 1000)


def received(conn: Redis) -> int:
    """How many live calls were received."""
    return int(conn.llen(_ARRIVALS))


def events_after(conn: Redis, last: str | None, count: int = 1000) -> list[tuple[str, str, str]]:
    """``(event id, kind, incident or vehicle id)`` after the event ``last`` (None: from the start), oldest first."""
    start = "-" if not last else f"({last}"
    events = cast(list[tuple[bytes, dict[bytes, bytes]]], conn.xrange(_EVENTS, start, "+", count=count))
    return [(_text(eid), _text(f[b"kind"]), _text(f[b"id"])) for eid, f in events]
