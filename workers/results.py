"""The results store in Redis: one hash per run, one field per call, so a result written twice is still one.

Keys (``bluelight:run:<run_id>:…``): ``meta`` (hash: total calls, parameters, data set, created), ``results``
(hash: incident id -> JSON of the call's evaluation), ``details`` (hash: incident id -> JSON of its
explanation, for runs submitted with ``detail``), ``failures`` (hash: job id -> reason), ``chunks`` (hash:
chunk number -> its incident ids); ``bluelight:lease:<job id>`` exists while a worker is running that job.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from redis import Redis

from core.study.call_detail import CallDetail, parse_detail

__all__ = [
    "BENCHMARK_KEY",
    "CONTROL_KEY",
    "LEASE_S",
    "LFB_KEY",
    "WORLD_KEY",
    "Progress",
    "key",
    "lease_key",
    "read_detail",
    "read_meta",
    "read_progress",
    "read_results",
    "read_table_result",
    "record_failure",
    "renew_lease",
    "result_json",
    "store_results",
]

BENCHMARK_KEY = "benchmark"
"""The one "call" of an engine-benchmark run: its result is the whole journeys table."""
CONTROL_KEY = "negative-control"
"""The one "call" of a negative-control run: its result is the table of the control's evaluated calls."""
WORLD_KEY = "closed-loop-world"
"""The one "call" of a closed-loop world run (SYNTHETIC): the closed loop's responses, and its ``moves`` log."""
LFB_KEY = "lfb-2009"
"""The one "call" of a run on the bundled LFB records (REAL DATA): its result is the whole table of fires."""
LEASE_S = 30
"""A running job renews its lease at least this often; a started job without one has lost its worker, seconds."""


def lease_key(job_id: str) -> str:
    """The Redis key of a running job's lease."""
    return f"bluelight:lease:{job_id}"


def renew_lease(conn: Redis, job_id: str) -> None:
    """Say "this job's worker is alive" for another :data:`LEASE_S` seconds."""
    conn.set(lease_key(job_id), 1, ex=LEASE_S)


def key(run_id: str, part: str) -> str:
    """The Redis key of one part (``meta``, ``results``, ``failures``, ``submitted``) of a run."""
    return f"bluelight:run:{run_id}:{part}"


@dataclass(frozen=True)
class Progress:
    """How far a run is: calls with a result out of all, and any job failures with their reasons."""

    done: int
    total: int
    failures: dict[str, str]

    @property
    def complete(self) -> bool:
        """Every call has its result."""
        return self.total > 0 and self.done >= self.total


def result_json(calls: pd.DataFrame) -> dict[str, str]:
    """An evaluated calls table (:meth:`core.study.evaluation.CallEvaluator.evaluate_many`) as the JSON stored per call.

    Incident id -> the call's fields as its evaluation has them (:data:`core.study.calls.CALL_COLUMNS`): plain
    values, null where a text is missing, the call time as its text; byte for byte ``json.dumps`` of that row as a
    dict. Made a column at a time (numbers by one ``json.dumps`` of the column, texts by the C encoder ``json.dumps``
    uses), not a dict and a ``json.dumps`` per call: a worker's share of the year is 220,000 calls.
    """
    if calls.empty:
        return {}
    columns = []
    for name in calls.columns:
        field = json.dumps(str(name)) + ": "
        columns.append([field + v for v in _encoded(name, calls[name])])
    rows = ["{" + ", ".join(row) + "}" for row in zip(*columns, strict=True)]
    return dict(zip(calls["incident_id"].astype(str), rows, strict=True))


def _encoded(name: str, column: pd.Series) -> list[str]:
    """Each value of ``column`` as ``json.dumps`` writes it in a call's row."""
    if name == "call_time":
        return [f'"{t}"' for t in _times_text(column)]
    if column.dtype.kind in "biuf":  # a number's (or a flag's) text never holds ", ": one dump, then split
        return json.dumps(column.tolist())[1:-1].split(", ")
    text = json.encoder.encode_basestring_ascii
    # a missing text is NaN (or None) in a column of texts
    return [
        text(v) if isinstance(v, str) else "null" if v is None or v != v else json.dumps(v, default=str)
        for v in column.tolist()
    ]


def _times_text(column: pd.Series) -> list[str]:
    """``str`` of each time: in whole seconds of UTC (every call time Bluelight makes) by numpy at once."""
    if isinstance(column.dtype, pd.DatetimeTZDtype) and str(column.dt.tz) == "UTC" and column.notna().all():
        exact = column.dt.tz_localize(None).to_numpy()
        seconds = exact.astype("datetime64[s]")
        if (seconds == exact).all():
            return [t.replace("T", " ") + "+00:00" for t in np.datetime_as_string(seconds).tolist()]
    return [str(t) for t in column.tolist()]


def store_results(
    conn: Redis,
    run_id: str,
    rows: list[dict[str, Any]] | dict[str, str],
    details: list[CallDetail] | None = None,
) -> int:
    """Write one result per call (idempotent: the field is the incident id); return how many were written.

    ``rows``: dicts with their ``incident_id``, or incident id -> JSON already made (:func:`result_json`). A call's
    detail is written in the same transaction as its result, so a call with a result always has it.
    """
    encoded = rows if isinstance(rows, dict) else {r["incident_id"]: json.dumps(r, default=str) for r in rows}
    if encoded:
        pipe = conn.pipeline(transaction=True)
        if details:
            pipe.hset(key(run_id, "details"), mapping={d["incident_id"]: json.dumps(d) for d in details})
        pipe.hset(key(run_id, "results"), mapping=encoded)  # type: ignore[arg-type]  # redis wants a dict of its own key type
        pipe.execute()
    return len(encoded)


def read_detail(conn: Redis, run_id: str, incident_id: str) -> CallDetail | None:
    """One call's explanation (routes, bidders, bids), or None while it is pending or if the run has none."""
    raw = conn.hget(key(run_id, "details"), incident_id)
    return parse_detail(raw) if raw else None


def record_failure(conn: Redis, run_id: str, job_id: str, reason: str) -> None:
    """Remember why a job failed, for the run's progress (rq keeps the traceback on the job itself)."""
    conn.hset(key(run_id, "failures"), job_id, reason)


def _text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else value


def read_meta(conn: Redis, run_id: str) -> dict[str, Any]:
    """The run's parameters as submitted (empty if there is no such run)."""
    raw = conn.hget(key(run_id, "meta"), "json")
    return dict(json.loads(raw)) if raw else {}


def read_progress(conn: Redis, run_id: str) -> Progress:
    """Calls done and total, readable while the run is in progress."""
    meta = read_meta(conn, run_id)
    failures = {_text(k): _text(v) for k, v in conn.hgetall(key(run_id, "failures")).items()}
    return Progress(int(conn.hlen(key(run_id, "results"))), int(meta.get("total", 0)), failures)


def read_results(conn: Redis, run_id: str) -> pd.DataFrame:
    """Every stored result of a run, one row per call, in call-time order."""
    rows = [json.loads(v) for v in conn.hgetall(key(run_id, "results")).values()]
    frame = pd.DataFrame(rows)
    return frame.sort_values("call_time", ignore_index=True) if len(frame) else frame


def read_table_result(conn: Redis, run_id: str, result_key: str, part: str = "table") -> pd.DataFrame | None:
    """A table a one-job run stored as its one result (its ``part``), or None until it is done.

    ``result_key`` is the run's one "call": :data:`BENCHMARK_KEY`, :data:`CONTROL_KEY`, :data:`LFB_KEY`,
    :data:`WORLD_KEY` (whose ``moves`` is a second part).
    """
    raw = conn.hget(key(run_id, "results"), result_key)
    return pd.DataFrame(json.loads(raw)[part]) if raw else None
