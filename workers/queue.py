"""Submitting work to the workers: the connection, the queue, deterministic job ids, and every ``submit_*``.

The dashboard and the CLI use only this module. Job ids are ``<run>-c<chunk>``: the run id is a hash of the data
set's fingerprint and every parameter, so submitting the same run twice (even at the same moment) names the same
jobs, and rq's ``unique`` enqueue refuses the second copy atomically. Results are stored per call
(:mod:`workers.results`), so a chunk that runs twice (a retry after a dead worker) still leaves one result per
call. :func:`reconcile` re-enqueues the chunks that have neither results nor a live job.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from redis import Redis
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import ResponseError
from redis.exceptions import TimeoutError as RedisTimeoutError
from rq import Queue, Retry
from rq.exceptions import DuplicateJobError, NoSuchJobError
from rq.job import Job, JobStatus
from rq.registry import ScheduledJobRegistry
from rq.serializers import JSONSerializer

from core.closed_loop.comparison import Config
from core.dispatch import read_weights
from core.dispatch.bids import check_weights
from core.dispatch.mechanisms import Mechanism
from core.errors import BluelightError, ConfigError
from core.routing.profiles import PROFILE_NAMES
from core.study.evaluation import check_estimator
from workers.results import (
    BENCHMARK_KEY,
    CONTROL_KEY,
    LEASE_S,
    LFB_KEY,
    WORLD_KEY,
    Progress,
    key,
    lease_key,
    read_meta,
    read_progress,
)

__all__ = [
    "CHUNK_SIZE",
    "DEFAULT_QUEUE",
    "JOB_TIMEOUT_S",
    "MAX_PLAIN_CHUNK_SIZE",
    "PLAIN_CHUNK_SIZE",
    "PLAIN_JOBS",
    "SPANS_SHARED_BY",
    "SPAN_DAYS",
    "STRANDED_S",
    "RedisUnavailable",
    "Run",
    "RunLost",
    "check_parameters",
    "check_url",
    "chunk_size_for",
    "connect",
    "live_run_id",
    "reconcile",
    "submit_benchmark",
    "submit_calls",
    "submit_closed_loop_world",
    "submit_lfb_experiment",
    "submit_live_call",
    "submit_negative_control",
    "wait",
]

logger = logging.getLogger(__name__)

DEFAULT_QUEUE = "dispatch"
"""The queue name when none is configured."""
CHUNK_SIZE = 50
"""Calls per job of a run with details (a replay's map): each job's calls appear together."""
PLAIN_CHUNK_SIZE = 200
"""The fewest calls per job without details: RQ and Redis cost about 7 ms a job, and 200 calls take about 0.1 s (a
day of 3,338 calls through 2 warm workers: 0.9-1.0 s against 1.2-1.3 s in chunks of 50, bench/bench_workers.py)."""
PLAIN_JOBS = 100
"""A longer run without details is cut into about this many jobs (:func:`chunk_size_for`), which still share 2 or 8
workers evenly: a year in 100 jobs instead of 880 of 500 calls saves 780 jobs' RQ and Redis overhead (about 11 ms
each, bench/bench_workers.py)."""
MAX_PLAIN_CHUNK_SIZE = 10_000
"""The most calls per job without details: a few seconds of work, stored at once (a longer job, a span, stores
every :data:`workers.jobs.BATCH_CALLS` calls as it goes)."""
SPAN_DAYS = 28
"""Days of calls per job of a run submitted with its call times (:func:`submit_calls`), about: each job's worker
reads a margin of record on each side of its span (a day or two, :mod:`core.study.span`), so a year in 12 spans
reads about a tenth more than the year; in spans of a fortnight, a quarter more."""
SPANS_SHARED_BY = 4
"""A run of more spans than this has a multiple of this many, so that 1, 2 or 4 workers share them evenly: a year
in 13 spans of four weeks left one of 2 workers a seventh span while the other stood idle; in 12, each has 6."""
JOB_TIMEOUT_S = 600
"""Longest a chunk may run, seconds."""
RESULT_TTL_S = 7 * 24 * 3600
"""How long rq keeps job records (our per-call results have no expiry), seconds."""
RETRY = Retry(max=3, interval=[2, 10, 30])
"""Transient failures (a dead worker, a lost connection) are retried three times."""
STRANDED_S = 5.0
"""A job still "queued" this long after it was first seen in none of its queue's list was taken by a worker that
died before starting it, seconds (a live worker starts a job it has taken within milliseconds)."""


class RedisUnavailable(BluelightError, ConnectionError):
    """Redis cannot be reached: one clear message instead of a traceback."""


def check_url(url: str) -> None:
    """Refuse what is not a Redis URL before any work starts (a worker loads its data set first).

    Raises
    ------
    ConfigError
        For ``http://…``, a port that is not a number, and the like.
    """
    _client(url)


def _client(url: str) -> Redis:
    try:
        return Redis.from_url(url, socket_connect_timeout=3, socket_timeout=30, health_check_interval=10)
    except ValueError as err:
        msg = f"{url!r} is not a Redis URL ({err}); for example redis://127.0.0.1:6379/0"
        raise ConfigError(msg) from err


def connect(url: str) -> Redis:
    """A Redis connection, checked with a ping.

    Raises
    ------
    RedisUnavailable
        Naming the URL and saying how to start a server.
    ConfigError
        For a URL that is not a Redis URL (``http://…``, a port that is not a number, a database out of range).
    """
    conn = _client(url)
    try:
        conn.ping()
    except ResponseError as err:
        msg = f"Redis at {url} refused the connection: {err} (a database number is 0-15 by default)"
        raise ConfigError(msg) from err
    except (RedisConnectionError, RedisTimeoutError, OSError) as err:
        msg = (
            f"cannot reach Redis at {url} ({err}); start one (redis-server --bind 127.0.0.1) or leave REDIS_URL "
            "unset to use the embedded one"
        )
        raise RedisUnavailable(msg) from err
    return conn


def _queue(conn: Redis, name: str) -> Queue:
    return Queue(name, connection=conn, serializer=JSONSerializer)


@dataclass(frozen=True)
class Run:
    """A submitted run: its id, its jobs, and whether this call enqueued anything."""

    run_id: str
    job_ids: list[str]
    enqueued: int


def _run_id(params: dict[str, Any]) -> str:
    digest = hashlib.sha1(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return f"r{digest}"


def submit_calls(
    conn: Redis,
    *,
    dataset: str,
    incident_ids: list[str],
    label: str,
    engine: str = "blue-light",
    mechanism: str = "ssi",
    weights: dict[str, float] | None = None,
    area_km2: float = 20.0,
    chunk_size: int | None = None,
    queue: str = DEFAULT_QUEUE,
    detail: bool = False,
    estimator: str = "corrected",
    neighbourhood: str = "london",
    call_times: Sequence[pd.Timestamp] | None = None,
) -> Run:
    """Submit the evaluation of ``incident_ids`` (a day, an experiment) in chunks; idempotent for equal inputs.

    ``detail`` also stores each call's routes and bid breakdown (:func:`workers.results.read_detail`).
    ``estimator`` and ``neighbourhood``: :mod:`core.study.evaluation`'s (the corrected estimator by default).
    ``chunk_size``: calls per job (default: :func:`chunk_size_for`). ``call_times``: the calls' times, in the
    order of ``incident_ids``; a run without details is then cut into spans of time of about :data:`SPAN_DAYS`
    each instead, and each job carries its span, so that a worker reads only the record around it
    (:func:`workers.jobs.evaluate_calls`).
    """
    spans: list[list[str]] | None = None
    if call_times is not None and not detail:
        incident_ids, chunks, spans = _by_span(incident_ids, call_times)
        chunk_size = max(map(len, chunks), default=1)
    chunk_size = chunk_size or chunk_size_for(len(incident_ids), detail=detail)
    weights = (
        dict(weights) if weights is not None else read_weights("study")
    )  # the payload says what it bids with
    check_parameters(engine, mechanism, weights, estimator=estimator, neighbourhood=neighbourhood)
    params = {
        "dataset": dataset,
        "incidents": incident_ids,
        "engine": engine,
        "mechanism": mechanism,
        "weights": weights,
        "area_km2": area_km2,
        "chunk_size": chunk_size,
        "detail": detail,
        "estimator": estimator,
        "neighbourhood": neighbourhood,
    }
    if spans is None:
        chunks = [incident_ids[i : i + chunk_size] for i in range(0, len(incident_ids), chunk_size)]
    else:
        params["spans"] = spans
    return _submit(conn, params, chunks, label, queue)


def _by_span(
    incident_ids: list[str], call_times: Sequence[pd.Timestamp]
) -> tuple[list[str], list[list[str]], list[list[str]]]:
    """The calls in time order, cut into spans of about :data:`SPAN_DAYS` days, as many calls each.

    A multiple of :data:`SPANS_SHARED_BY` spans when more. Returns the ordered ids, the chunks, and each
    chunk's first and last call times (ISO 8601).
    """
    if len(call_times) != len(incident_ids):
        msg = f"{len(call_times)} call times for {len(incident_ids)} calls"
        raise ConfigError(msg)
    times = pd.DatetimeIndex(pd.to_datetime(list(call_times), utc=True))
    order = np.argsort(times.asi8, kind="stable")
    ids, times = [incident_ids[k] for k in order], times[order]
    days = (times[-1] - times[0]) / pd.Timedelta(days=1) if len(times) else 0.0
    n_jobs = max(1, min(len(ids), _shared_evenly(round(days / SPAN_DAYS))))
    cuts = [
        (a, b)
        for a, b in itertools.pairwise(np.linspace(0, len(ids), n_jobs + 1).round().astype(int))
        if b > a
    ]
    chunks = [ids[a:b] for a, b in cuts]
    spans = [[times[a].isoformat(), times[b - 1].isoformat()] for a, b in cuts]
    return ids, chunks, spans


def _shared_evenly(n_spans: int) -> int:
    """``n_spans``, or the nearest multiple of :data:`SPANS_SHARED_BY` when more than that."""
    return n_spans if n_spans <= SPANS_SHARED_BY else SPANS_SHARED_BY * round(n_spans / SPANS_SHARED_BY)


def chunk_size_for(n_calls: int, *, detail: bool = False) -> int:
    """Calls per job of a run of ``n_calls``: :data:`CHUNK_SIZE` with details.

    Without: :data:`PLAIN_CHUNK_SIZE`, or for a long run about :data:`PLAIN_JOBS` jobs of at most
    :data:`MAX_PLAIN_CHUNK_SIZE` calls each.
    """
    if detail:
        return CHUNK_SIZE
    return min(max(PLAIN_CHUNK_SIZE, -(-n_calls // PLAIN_JOBS)), MAX_PLAIN_CHUNK_SIZE)


def check_parameters(
    engine: str,
    mechanism: str,
    weights: dict[str, float] | None = None,
    *,
    estimator: str = "corrected",
    neighbourhood: str = "london",
) -> None:
    """Refuse, before anything is queued, parameters every job would fail on (they would only be retried).

    Raises
    ------
    ConfigError
        For an engine that is not a bundled profile, a mechanism that is not one, or weights that are no policy.
    """
    if engine not in PROFILE_NAMES:
        msg = f"unknown engine {engine!r} (profiles: {', '.join(PROFILE_NAMES)})"
        raise ConfigError(msg)
    if mechanism not in {m.value for m in Mechanism}:
        msg = f"unknown mechanism {mechanism!r} (mechanisms: {', '.join(m.value for m in Mechanism)})"
        raise ConfigError(msg)
    if weights is not None:
        check_weights(weights, "bid weights")
    check_estimator(estimator, neighbourhood)


def submit_benchmark(
    conn: Redis, *, dataset: str, journeys: int = 2000, seed: int = 0, queue: str = DEFAULT_QUEUE
) -> Run:
    """Submit the engine benchmark (:func:`core.study.experiments.benchmark_engines`) as one job; idempotent."""
    params = {"dataset": dataset, "job": "benchmark_engines", "journeys": journeys, "seed": seed}
    return _submit(conn, params, [[BENCHMARK_KEY]], f"engine benchmark ({journeys} journeys)", queue)


def submit_lfb_experiment(
    conn: Redis,
    *,
    dataset: str,
    engine: str = "blue-light",
    mechanism: str = "ssi",
    queue: str = DEFAULT_QUEUE,
) -> Run:
    """Submit the study's question on the bundled LFB records (REAL DATA) as one job; idempotent."""
    check_parameters(engine, mechanism)
    params = {"dataset": dataset, "job": "lfb_experiment", "engine": engine, "mechanism": mechanism}
    return _submit(conn, params, [[LFB_KEY]], f"LFB 2009 fastest station ({engine}, {mechanism})", queue)


def submit_closed_loop_world(conn: Redis, *, dataset: str, config: str, queue: str = DEFAULT_QUEUE) -> Run:
    """Submit the closed-loop world of the worker's data set as one job; idempotent.

    The world is :mod:`core.closed_loop.replay_world`'s.

    Raises
    ------
    ConfigError
        Before anything is queued, for a configuration that is none.
    """
    name = Config.parse(config).name
    params = {"dataset": dataset, "job": "closed_loop_world", "config": name}
    return _submit(conn, params, [[WORLD_KEY]], f"closed-loop world ({name})", queue)


def _live_params(dataset: str, incident_id: str) -> dict[str, Any]:
    return {"dataset": dataset, "job": "live_call", "live_incident": incident_id}


def live_run_id(dataset: str, incident_id: str) -> str:
    """The run that evaluates a live call (:func:`submit_live_call`): where its recommendation is stored."""
    return _run_id(_live_params(dataset, incident_id))


def submit_live_call(conn: Redis, *, dataset: str, incident_id: str, queue: str = DEFAULT_QUEUE) -> Run:
    """Submit the recommendation for a live call already stored (:mod:`workers.live`) as one job; idempotent."""
    return _submit(
        conn, _live_params(dataset, incident_id), [[incident_id]], f"live call {incident_id}", queue
    )


def submit_negative_control(
    conn: Redis,
    *,
    dataset: str,
    incident_ids: list[str],
    engine: str = "blue-light",
    mechanism: str = "ssi",
    queue: str = DEFAULT_QUEUE,
    estimator: str = "corrected",
    neighbourhood: str = "london",
) -> Run:
    """Submit the negative control on an experiment's calls (SYNTHETIC data only) as one job; idempotent."""
    check_parameters(engine, mechanism, estimator=estimator, neighbourhood=neighbourhood)
    params = {
        "dataset": dataset,
        "job": "negative_control",
        "control_incidents": incident_ids,
        "engine": engine,
        "mechanism": mechanism,
        "estimator": estimator,
        "neighbourhood": neighbourhood,
    }
    return _submit(conn, params, [[CONTROL_KEY]], f"negative control ({len(incident_ids)} calls)", queue)


def _submit(conn: Redis, params: dict[str, Any], chunks: list[list[str]], label: str, queue: str) -> Run:
    """Record a run (meta and chunks, first writer wins) and enqueue its chunks; see :func:`reconcile`."""
    run_id = _run_id(params)
    meta: dict[str, Any] = {
        "label": label,
        "total": sum(len(c) for c in chunks),
        "created": time.time(),
        "queue": queue,
        "job_ids": [f"{run_id}-c{k:05d}" for k in range(len(chunks))],
        **{k: v for k, v in params.items() if k != "incidents"},
    }
    conn.hsetnx(key(run_id, "meta"), "json", json.dumps(meta))
    for k, chunk in enumerate(chunks):
        conn.hsetnx(key(run_id, "chunks"), str(k), json.dumps(chunk))
    return Run(run_id, list(meta["job_ids"]), reconcile(conn, run_id))


def _job(run_id: str, meta: dict[str, Any], k: int, chunk: list[str]) -> tuple[str, dict[str, Any]]:
    """The job function and its keyword arguments (plain JSON) for one chunk of a run."""
    if meta.get("job") == "benchmark_engines":
        return "workers.jobs.benchmark_engines", {
            "run_id": run_id,
            "dataset": meta["dataset"],
            "journeys": meta["journeys"],
            "seed": meta["seed"],
        }
    if meta.get("job") == "negative_control":
        return "workers.jobs.negative_control", {
            "run_id": run_id,
            "dataset": meta["dataset"],
            "incident_ids": meta["control_incidents"],
            "engine": meta["engine"],
            "mechanism": meta["mechanism"],
            "estimator": meta.get("estimator", "study"),
            "neighbourhood": meta.get("neighbourhood", "study"),
        }
    if meta.get("job") == "sweep":
        return "workers.jobs.sweep_item", {
            "run_id": run_id,
            "kind": meta["kind"],
            "index": chunk[0],
            "item": meta["items"][int(chunk[0])],
        }
    if meta.get("job") == "closed_loop_world":
        return "workers.jobs.closed_loop_world", {
            "run_id": run_id,
            "dataset": meta["dataset"],
            "config": meta["config"],
        }
    if meta.get("job") == "live_call":
        return "workers.jobs.live_call", {
            "run_id": run_id,
            "dataset": meta["dataset"],
            "incident_id": meta["live_incident"],
        }
    if meta.get("job") == "lfb_experiment":
        return "workers.jobs.lfb_experiment", {
            "run_id": run_id,
            "dataset": meta["dataset"],
            "engine": meta["engine"],
            "mechanism": meta["mechanism"],
        }
    return "workers.jobs.evaluate_calls", {
        "run_id": run_id,
        "dataset": meta["dataset"],
        "incident_ids": chunk,
        "engine": meta["engine"],
        "mechanism": meta["mechanism"],
        "weights": meta["weights"],
        "area_km2": meta["area_km2"],
        "detail": meta.get("detail", False),
        "estimator": meta.get(
            "estimator", "study"
        ),  # a run recorded before the corrected estimator: the study's
        "neighbourhood": meta.get("neighbourhood", "study"),
        **({"span": meta["spans"][k]} if "spans" in meta else {}),
    }


def _enqueue(conn: Redis, run_id: str, k: int, meta: dict[str, Any], chunk: list[str]) -> bool:
    job_id = f"{run_id}-c{k:05d}"
    try:
        function, kwargs = _job(run_id, meta, k, chunk)
        _queue(conn, meta["queue"]).enqueue_call(
            function,
            kwargs=kwargs,
            job_id=job_id,
            unique=True,
            retry=RETRY,
            timeout=int(meta.get("timeout_s", JOB_TIMEOUT_S)),
            result_ttl=RESULT_TTL_S,
            failure_ttl=RESULT_TTL_S,
            description=f"{meta['label']}: part {k + 1} of {len(meta['job_ids'])}",
        )
    except DuplicateJobError:
        return False
    return True


def reconcile(conn: Redis, run_id: str) -> int:
    """Enqueue every chunk of the run that has calls without results and no queued, running or retrying job.

    A failed job (retries used up) is enqueued again only by calling this, so a job that raises is not retried
    forever. A started job whose lease has lapsed lost its worker (rq itself would notice only after the job's
    timeout) and is run again; so is a scheduled retry long overdue (no scheduler runs it: its worker was killed),
    and a "queued" job that is in no queue list (:func:`_stranded`). Returns how many chunks were enqueued.
    """
    meta = read_meta(conn, run_id)
    if not meta:
        msg = f"no run {run_id} in this Redis"
        raise BluelightError(msg)
    done = {k.decode() if isinstance(k, bytes) else k for k in conn.hkeys(key(run_id, "results"))}
    queue = _queue(conn, meta["queue"])
    scheduled = ScheduledJobRegistry(queue=queue)  # type: ignore[no-untyped-call]
    waiting: set[str] | None = None  # the queue's list, read once and only if a job is queued
    enqueued = 0
    for raw_k, raw_chunk in sorted(conn.hgetall(key(run_id, "chunks")).items(), key=lambda kv: int(kv[0])):
        k, chunk = int(raw_k), json.loads(raw_chunk)
        if done.issuperset(chunk):
            continue
        job_id = f"{run_id}-c{k:05d}"
        try:
            job = Job.fetch(job_id, connection=conn, serializer=JSONSerializer)
            # the status of the same read as the rest: a fresh one could say "started" beside a start time not
            # read yet, and the job, starting right then, would pass for one abandoned long ago
            status = job.get_status(refresh=False)
        except NoSuchJobError:
            status = None
        if status == JobStatus.QUEUED:
            waiting = set(queue.get_job_ids()) if waiting is None else waiting
            if job_id in waiting or not _stranded(conn, job_id):
                continue
            # out of rq's intermediate list too, or rq's cleanup of that list would later fail the new copy
            conn.lrem(queue.intermediate_queue_key, 0, job_id)
            conn.delete(_stranded_key(job_id))
        if status == JobStatus.DEFERRED:
            continue
        if status == JobStatus.SCHEDULED and not _overdue(scheduled, job):
            continue  # a retry waiting for its time (a scheduler enqueues it)
        if status == JobStatus.STARTED and (conn.exists(lease_key(job_id)) or _just_started(job)):
            continue  # its worker is alive (or has not had the time to take a lease yet)
        if status == JobStatus.FINISHED and all(conn.hmget(key(run_id, "results"), chunk)):
            continue  # it finished after ``done`` was read: its results are stored before it says "finished"
        if status is not None:
            job.delete()  # failed, finished without results (data lost), or abandoned by a dead worker
        enqueued += _enqueue(conn, run_id, k, meta, chunk)
    if enqueued:
        logger.info("run %s: enqueued %d chunk(s)", run_id, enqueued)
    return enqueued


def _overdue(scheduled: ScheduledJobRegistry, job: Job) -> bool:
    """A scheduled retry still not enqueued :data:`LEASE_S` after its time: no scheduler is running."""
    try:
        due = scheduled.get_scheduled_time(job)
    except NoSuchJobError:
        return True  # "scheduled" but in no registry: nothing will ever enqueue it
    return time.time() - due.timestamp() > LEASE_S


def _stranded_key(job_id: str) -> str:
    return f"bluelight:stranded:{job_id}"


def _stranded(conn: Redis, job_id: str) -> bool:
    """A queued job not in its queue's list, seen so already :data:`STRANDED_S` ago: its worker died taking it.

    rq takes a job by moving its id from the queue's list to an "intermediate" list, then marks it started. A
    worker killed between the two leaves a job that says "queued" and is in no list any worker reads; rq's own
    cleanup of that list needs minutes and an active worker. The first sighting is recorded (a live worker may be
    in that gap for a moment) and only a later one, :data:`STRANDED_S` on, counts.
    """
    first = time.time()
    if conn.set(_stranded_key(job_id), first, nx=True, ex=int(20 * STRANDED_S)):
        return False
    seen = conn.get(_stranded_key(job_id))
    return seen is not None and first - float(seen) > STRANDED_S


def _just_started(job: Job) -> bool:
    started = job.started_at
    return started is not None and (time.time() - started.timestamp()) < LEASE_S


class RunLost(BluelightError, LookupError):
    """The run's records vanished from Redis (a restart without persistence): submit it again."""


def wait(
    conn: Redis,
    run_id: str,
    *,
    timeout_s: float,
    poll_s: float = 0.5,
    on_progress: Callable[[Progress], None] | None = None,
    resubmit: Callable[[], Run] | None = None,
) -> bool:
    """Poll until the run is complete (True) or ``timeout_s`` passes (False), reconciling now and then.

    Redis going away meanwhile is waited out. If the run's records are gone when it returns, ``resubmit`` (which
    submits the same run again: the same ids, so nothing is duplicated) is called; without one, :class:`RunLost`.
    """
    deadline = time.monotonic() + timeout_s
    last_reconcile = time.monotonic()
    while time.monotonic() < deadline:
        try:
            if not conn.exists(key(run_id, "meta")):
                if resubmit is None:
                    msg = f"run {run_id} is no longer in Redis (was it restarted without persistence?); submit it again"
                    raise RunLost(msg)
                logger.warning("run %s vanished from Redis; submitting it again", run_id)
                resubmit()
            progress = read_progress(conn, run_id)
            if on_progress is not None:
                on_progress(progress)
            if progress.complete:
                return True
            if time.monotonic() - last_reconcile > LEASE_S / 3:
                reconcile(conn, run_id)
                last_reconcile = time.monotonic()
        except (RedisConnectionError, RedisTimeoutError) as err:
            logger.warning("Redis unreachable while waiting for run %s (%s); retrying", run_id, err)
        time.sleep(poll_s)
    return False
