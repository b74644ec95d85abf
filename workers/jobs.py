"""RQ job functions: thin, importable, top-level. Each loads by id, calls ``core``, stores, returns a summary.

A worker process serves one data set and keeps it warm: the data, the routing engine, the idle fleet and an
evaluator per parameter set are built once (:func:`serve`, at worker start, or on the first job) and reused by every
job. Payloads are plain JSON data: the run id, the data set's fingerprint (never a path), incident ids and
parameters.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from rq import get_current_job

from core.closed_loop.comparison import Config
from core.closed_loop.replay_world import world_tables
from core.dispatch import read_weights
from core.errors import BluelightError, DataError
from core.io import open_engine, read_dataset
from core.io.dataset import bundled_demo_path
from core.io.lfb import bundled_lfb_paths, read_lfb_records
from core.live.shadow import recommend, recommendation
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.simulation.sweep import run_item
from core.simulation.synth.kept import RecordedWorld, worlds_folder
from core.study.call_detail import explain
from core.study.calls import CallEvaluation, calls_table
from core.study.evaluation import ROWS_AT_ONCE, CallEvaluator
from core.study.idle import DEFAULT_AREA_KM2, IdleFleet
from core.study.span import Known, is_local, known, read_span
from workers import live
from workers.results import (
    BENCHMARK_KEY,
    CONTROL_KEY,
    LEASE_S,
    LFB_KEY,
    WORLD_KEY,
    key,
    lease_key,
    record_failure,
    renew_lease,
    result_json,
    store_results,
)

__all__ = [
    "BATCH_CALLS",
    "LEASE_EVERY",
    "benchmark_engines",
    "closed_loop_world",
    "evaluate_calls",
    "lfb_experiment",
    "live_call",
    "negative_control",
    "prepare_default",
    "serve",
    "sweep_item",
]

LEASE_EVERY = 10
"""Calls with details between renewals of a running job's lease (:data:`workers.results.LEASE_S`), each batch
stored as it is done."""
BATCH_CALLS = ROWS_AT_ONCE
"""The same for calls without details: evaluated together (:meth:`core.study.evaluation.CallEvaluator.evaluate_many`,
which builds this many rows at a time anyway) and stored at once, so a year's span of 36,600 calls is two batches.
Batches of 5,000 cost 3% more CPU (one span of the year, four runs each in turn: 2.27 s against 2.20 s), and
batches of 500 another 3-11%."""

logger = logging.getLogger(__name__)


@dataclass
class _Warm:
    """What one worker process keeps between jobs."""

    folder: Path
    known: Known
    engine: RoutingEngine
    whole: Dataset | None = None
    """The data set, read whole when a job first needs it (or at start, when the folder had no stamp)."""
    evaluators: dict[str, CallEvaluator] = field(default_factory=dict)
    span: tuple[str, CallEvaluator] | None = None
    """The evaluator of the last span evaluated on its own (:func:`_span_evaluator`), by its parameters and span."""
    control: RecordedWorld | None = None
    """The negative control's world of this data set, generated on the first control job."""
    jobs_done: int = 0

    @property
    def fingerprint(self) -> str:
        return self.known.fingerprint

    @property
    def ds(self) -> Dataset:
        if self.whole is None:
            self.whole = read_dataset(self.folder)
        return self.whole


@dataclass(frozen=True)
class _Options:
    """What a job asks its evaluator for (:func:`evaluate_calls`' parameters)."""

    engine: str
    mechanism: str
    weights: dict[str, float] | None
    area_km2: float
    detail: bool
    estimator: str = "study"
    neighbourhood: str = "study"

    @property
    def key(self) -> str:
        """The options as text: evaluators are kept by it."""
        weights = sorted((self.weights or {}).items())
        fields = (
            self.engine,
            self.mechanism,
            weights,
            self.area_km2,
            self.detail,
            self.estimator,
            self.neighbourhood,
        )
        return "|".join(map(str, fields))

    def evaluator(
        self, run_id: str, ds: Dataset, routing: RoutingEngine, idle: IdleFleet | None
    ) -> CallEvaluator:
        """A new evaluator of ``ds``; options it refuses fail the job for good (they would fail every time)."""
        try:
            return CallEvaluator(
                ds,
                routing,
                profile=self.engine,
                mechanism=self.mechanism,
                weights=self.weights,
                area_km2=self.area_km2,
                idle=idle,
                coverage=True if self.detail else None,
                estimator=self.estimator,
                neighbourhood=self.neighbourhood,
            )
        except BluelightError as err:
            _fail(run_id, str(err))
            raise


_WARM: _Warm | None = None
_LIVE = _Options("blue-light", "ssi", read_weights("study"), DEFAULT_AREA_KM2, True)
"""The evaluator of live calls, which is also the replay's (details on): the study's engine, mechanism, weights."""
_DEFAULT = _Options(
    "blue-light", "ssi", read_weights("study"), DEFAULT_AREA_KM2, False, "corrected", "london"
)
"""The evaluator of a run :func:`workers.queue.submit_calls` submits with its defaults (an experiment, a year)."""


def serve(data_dir: Path | None = None) -> str:
    """Set this process up to serve a data set (once) and return its fingerprint.

    Where the folder's stamp is valid (:func:`core.study.span.known`), nothing more is read until a job needs it,
    and a job for a span of the record reads only that span; otherwise the data set is read (and stamped) now.
    """
    global _WARM
    started = time.perf_counter()
    folder = data_dir or bundled_demo_path()
    facts, ds = known(folder)
    _WARM = _Warm(folder=folder, known=facts, engine=open_engine(), whole=ds)
    logger.info(
        "serving %s (%s) after %.1f s%s",
        facts.label,
        facts.fingerprint,
        time.perf_counter() - started,
        "" if ds is not None else ", its stamp read",
    )
    return _WARM.fingerprint


def prepare_default() -> None:
    """Set up now the evaluator that a default run's jobs ask for (:data:`_DEFAULT`), not on the first such job.

    A pool of workers calls it before it forks them, so that they share the set-up instead of each making it.
    """
    _evaluator(_warm(), "", _DEFAULT)


def _warm() -> _Warm:
    if _WARM is None:
        serve()
    assert _WARM is not None
    return _WARM


def _warm_for(run_id: str, dataset: str) -> _Warm:
    """The process's warm state, if it serves ``dataset``; otherwise the job fails (for good) saying so."""
    warm = _warm()
    if dataset != warm.fingerprint:
        msg = (
            f"this worker serves data set {warm.fingerprint} ({warm.known.label}), the job asks for {dataset}"
        )
        _fail(run_id, msg)
        raise DataError(msg)
    return warm


def benchmark_engines(run_id: str, dataset: str, journeys: int = 2000, seed: int = 0) -> dict[str, Any]:
    """The engine benchmark on this worker's data set, stored as the run's one result."""
    # here, not at the top: it imports scipy.stats, which would add 0.4 s to every worker's start
    from core.study import experiments

    warm = _warm_for(run_id, dataset)
    started = time.perf_counter()
    result = experiments.benchmark_engines(warm.ds, warm.engine, n=journeys, seed=seed)
    _store_table(run_id, BENCHMARK_KEY, result.journeys.astype({"incident_id": str}))
    return {"journeys": len(result.journeys), "seconds": round(time.perf_counter() - started, 3)}


def sweep_item(run_id: str, kind: str, index: str, item: dict[str, Any]) -> dict[str, Any]:
    """One item of a sweep (:mod:`core.simulation.sweep`), stored under its index; its lease renewed meanwhile.

    Needs no data set: a sweep's items generate their own SYNTHETIC days with this worker's engine. An item whose
    inputs are wrong fails for good, saying why (it would fail the same way again).
    """
    warm = _warm()
    started = time.perf_counter()
    try:
        with _lease_kept():
            result = run_item(warm.engine, kind, item)
    except BluelightError as err:
        _fail(run_id, str(err))
        raise
    job = get_current_job()
    if job is not None:
        job.connection.hset(key(run_id, "results"), index, json.dumps(result))
    return {"item": index, "seconds": round(time.perf_counter() - started, 3)}


def closed_loop_world(run_id: str, dataset: str, config: str) -> dict[str, Any]:
    """The data set dispatched by ``config``, one result (:func:`core.closed_loop.replay_world.world_tables`).

    SYNTHETIC: it fails for good, saying why, on data Bluelight did not generate. A week takes a minute or two, so
    its lease is renewed from a thread.
    """
    warm = _warm_for(run_id, dataset)
    started = time.perf_counter()
    try:
        with _lease_kept():
            responses, moves = world_tables(warm.engine, warm.ds, Config.parse(config))
    except BluelightError as err:
        _fail(run_id, str(err))
        raise
    times = {
        c: responses[c].map(lambda t: None if pd.isna(t) else t.isoformat())
        for c in ("dispatch_time", "arrival_time", "clear_time")
    }
    _store_table(run_id, WORLD_KEY, responses.assign(**times), moves=moves)
    return {
        "responses": len(responses),
        "moves": len(moves),
        "seconds": round(time.perf_counter() - started, 3),
    }


@contextmanager
def _lease_kept() -> Iterator[None]:
    """Renew the current job's lease every third of :data:`LEASE_S` until the block ends (the work is one call)."""
    job = get_current_job()
    if job is None:
        yield
        return
    stop = threading.Event()

    def renew() -> None:
        while not stop.wait(LEASE_S / 3):
            renew_lease(job.connection, job.id)

    renew_lease(job.connection, job.id)
    thread = threading.Thread(target=renew, name=f"lease {job.id}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        job.connection.delete(lease_key(job.id))


def negative_control(
    run_id: str,
    dataset: str,
    incident_ids: list[str],
    engine: str = "blue-light",
    mechanism: str = "ssi",
    estimator: str = "study",
    neighbourhood: str = "study",
) -> dict[str, Any]:
    """The negative control on an experiment's calls (:func:`core.study.negative_control.bias_for`), as one table.

    Fails for good, saying why, on data that is not Bluelight's synthetic data.
    """
    from core.study.negative_control import control_of, evaluate_control  # as in benchmark_engines

    warm = _warm_for(run_id, dataset)
    started = time.perf_counter()
    try:
        warm.control = warm.control or control_of(warm.ds, warm.engine, keep=worlds_folder())
        control = evaluate_control(
            warm.control,
            warm.engine,
            incident_ids,
            seed=0,
            score_positions=False,
            oracle=False,
            profile=engine,
            mechanism=mechanism,
            estimator=estimator,
            neighbourhood=neighbourhood,
        )
    except DataError as err:
        _fail(run_id, str(err))
        raise
    calls = control.result.calls
    _store_table(run_id, CONTROL_KEY, calls.assign(call_time=calls["call_time"].astype(str)))
    return {"calls": len(calls), "seconds": round(time.perf_counter() - started, 3)}


def lfb_experiment(
    run_id: str, dataset: str, engine: str = "blue-light", mechanism: str = "ssi"
) -> dict[str, Any]:
    """The study's question on the bundled LFB records (REAL DATA), stored as the run's one result.

    Only the bundled records are read: a job names no file (payloads carry ids and plain data).
    """
    from core.study import experiments  # as in benchmark_engines

    warm = _warm_for(run_id, dataset)
    started = time.perf_counter()
    records = read_lfb_records(*bundled_lfb_paths())
    calls = experiments.fastest_station_calls(
        warm.engine, records.fires, records.stations, profile=engine, mechanism=mechanism
    )
    _store_table(run_id, LFB_KEY, calls.assign(call_time=calls["call_time"].astype(str)))
    return {"fires": len(calls), "seconds": round(time.perf_counter() - started, 3)}


def _store_table(run_id: str, result_key: str, table: pd.DataFrame, **parts: pd.DataFrame) -> None:
    """Store a whole table (and any other ``parts``) as the one result of a one-job run.

    :func:`workers.results.read_table_result` reads each back by its name (the first one's is ``table``).
    """
    job = get_current_job()
    if job is not None:
        tables = {"table": table, **parts}
        row = {
            "incident_id": result_key,
            "call_time": "",
            **{k: t.to_dict(orient="list") for k, t in tables.items()},
        }
        store_results(job.connection, run_id, [row])


def evaluate_calls(
    run_id: str,
    dataset: str,
    incident_ids: list[str],
    engine: str = "blue-light",
    mechanism: str = "ssi",
    weights: dict[str, float] | None = None,
    area_km2: float = 20.0,
    detail: bool = False,
    estimator: str = "study",
    neighbourhood: str = "study",
    span: list[str] | None = None,
) -> dict[str, Any]:
    """Evaluate calls and store one result per call under the run; return a small summary.

    ``span``: the first and last call times of ``incident_ids`` (ISO 8601): where the evaluation allows it
    (:func:`core.study.span.is_local`) and this worker has not read the whole data set, it reads only the record
    around that span.

    ``estimator`` and ``neighbourhood`` (:mod:`core.study.evaluation`) default to the study's, as a job queued before
    they existed was evaluated; :func:`workers.queue.submit_calls` asks for the corrected estimator.

    ``detail`` also stores each call's explanation (:func:`core.study.call_detail.explain`: routes, bidders, bid
    breakdown) for the dashboard, with the live coverage factor computed whatever its weight, so that the
    breakdown a reviewer reads is real; experiments over a year leave both out.
    """
    warm = _warm_for(run_id, dataset)
    options = _Options(engine, mechanism, weights, area_km2, detail, estimator, neighbourhood)
    local = span is not None and warm.whole is None and is_local(weights or {}, coverage=detail)
    evaluator = (
        _span_evaluator(warm, run_id, span, incident_ids, options)
        if local and span is not None
        else _evaluator(warm, run_id, options)
    )
    started = time.perf_counter()
    job = get_current_job()
    written = 0
    every = LEASE_EVERY if detail else BATCH_CALLS
    for k in range(0, len(incident_ids), every):
        if job is not None:
            renew_lease(job.connection, job.id)
        batch = incident_ids[k : k + every]
        evaluations: list[CallEvaluation] = []
        try:  # with details, each call's evaluation explains it; without, the table is made as columns
            if detail:
                evaluations = evaluator.evaluate_batch(batch, breakdown=True)
                table = calls_table(evaluations)
            else:
                table = evaluator.evaluate_many(batch)
        except KeyError as err:
            msg = f"incident {err.args[0]!r} is not in data set {evaluator.ds.meta.label}" + (
                f" from {span[0]} to {span[1]}" if local and span else ""
            )
            _fail(run_id, msg)
            raise DataError(msg) from err
        rows = result_json(table)
        details = [explain(evaluator, e) for e in evaluations] if detail else None
        if job is not None:
            written += store_results(job.connection, run_id, rows, details)
    if job is not None:
        job.connection.delete(lease_key(job.id))
    warm.jobs_done += 1
    return {
        "calls": written,
        "seconds": round(time.perf_counter() - started, 3),
        "worker_jobs": warm.jobs_done,
        "read": "span" if local else "whole",
    }


def _evaluator(warm: _Warm, run_id: str, options: _Options) -> CallEvaluator:
    """The process's evaluator of the whole data set for these options, built on first use.

    Those of one neighbourhood share the idle fleet (London-wide, only staffed vehicles are in it).
    """
    evaluator = warm.evaluators.get(options.key)
    if evaluator is None:
        shared_idle = next(
            (e.idle for e in warm.evaluators.values() if e.neighbourhood == options.neighbourhood), None
        )
        evaluator = warm.evaluators[options.key] = options.evaluator(
            run_id, warm.ds, warm.engine, shared_idle
        )
    return evaluator


def _span_evaluator(
    warm: _Warm, run_id: str, span: list[str], incident_ids: list[str], options: _Options
) -> CallEvaluator:
    """An evaluator of ``incident_ids`` from the record around ``span`` alone (:func:`core.study.span.read_span`).

    Kept for the next job of the same calls and options (a retry); one at a time, so memory holds one span.
    """
    calls = hashlib.sha1("\n".join(incident_ids).encode()).hexdigest()
    key = f"{options.key}|{span[0]}|{span[1]}|{calls}"
    if warm.span is None or warm.span[0] != key:
        warm.span = None  # the last span's memory is freed before the next is read
        lo, hi = (pd.Timestamp(t) for t in span)
        view = read_span(warm.folder, lo, hi, warm.known, incident_ids)
        warm.span = key, options.evaluator(run_id, view, warm.engine, None)
    return warm.span[1]


def live_call(run_id: str, dataset: str, incident_id: str) -> dict[str, Any]:
    """Recommend a vehicle for a live call (:func:`core.live.shadow.recommend`) with the fleet as reported at its time.

    The study's parameters (blue-light engine, SSI, the study's weights), with the breakdown's live coverage, as
    the replay's details, and the same evaluator (a worker's first such job builds it: 0.4 s for the demo week);
    the first evaluation stored is kept (:func:`workers.live.store_recommendation`), and a call already evaluated
    is not evaluated again.
    """
    warm = _warm_for(run_id, dataset)
    job = get_current_job()
    if job is None:
        msg = "live_call runs as an rq job: it reads the call from the job's Redis"
        raise BluelightError(msg)
    conn = job.connection
    if conn.hexists(key(run_id, "results"), incident_id):
        # a worker killed after storing it, before rq heard it finish: rq retries the "abandoned" job
        return {"kept": False, "bidders": None, "seconds": 0.0}
    call = live.read_call(conn, incident_id)
    if call is None:
        msg = f"live call {incident_id} is not in the store"
        _fail(run_id, msg)
        raise DataError(msg)
    started = time.perf_counter()
    evaluator = _evaluator(warm, run_id, _LIVE)
    detail = recommend(evaluator, call, live.reported_at(conn, call.call_time))
    rec = recommendation(detail, pd.Timestamp.now(tz="UTC"))
    kept = live.store_recommendation(conn, run_id, call, detail, rec)
    return {
        "kept": kept,
        "bidders": len(detail["bidders"]),
        "seconds": round(time.perf_counter() - started, 4),
    }


def _fail(run_id: str, reason: str) -> None:
    """Record why, and use up the job's retries.

    Bad input fails the same way every time; only transient failures (a lost connection, a dead worker) are worth
    retrying.
    """
    job = get_current_job()
    if job is not None:
        record_failure(job.connection, run_id, job.id, reason)
        job.retries_left = 0
        job.save()
