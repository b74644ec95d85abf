"""What the callbacks work with: the Redis connection, the data set, and a few cached views of both.

The app factory builds one :class:`Services` and keeps it in the Flask app (``app.server.extensions``), so
callbacks need no globals and tests give the app their own Redis and data. Work goes to the workers through
:mod:`workers.queue` only; the web process itself routes nothing but the fleet positions of the map.
"""

from __future__ import annotations

import gzip
import json
import re
import secrets
import threading
from dataclasses import dataclass, field
from datetime import date
from functools import cached_property
from typing import Any

import pandas as pd
from flask import Response, current_app, request
from redis import Redis
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import RedisError
from redis.exceptions import TimeoutError as RedisTimeoutError
from rq import Worker

from core.closed_loop.comparison import comparison_items, comparison_table
from core.closed_loop.fleet_status import FleetStatus
from core.closed_loop.replay_world import ClosedLoopWorld
from core.errors import BluelightError
from core.io import open_engine
from core.io.geography import thames_outline
from core.live.shadow import TimeWindow
from core.records.geography import area_ccgs
from core.records.incidents import Dataset, first_sent
from core.routing.basemap import basemap_geojson
from core.study.call_detail import CallDetail, parse_detail
from core.study.idle import IdleFleet
from core.study.rank_check import GapRelation, bundled_relation
from dashboard.settings import DashboardSettings
from workers import tokens
from workers.live import LiveRecord, read_live
from workers.queue import (
    Run,
    live_run_id,
    submit_benchmark,
    submit_calls,
    submit_closed_loop_world,
    submit_lfb_experiment,
    submit_negative_control,
)
from workers.results import (
    BENCHMARK_KEY,
    CONTROL_KEY,
    LFB_KEY,
    WORLD_KEY,
    Progress,
    key,
    read_detail,
    read_meta,
    read_progress,
    read_results,
    read_table_result,
)
from workers.sweeps import submit_sweep, sweep_results

__all__ = ["EXTENSION", "Services", "services", "user_message"]

EXTENSION = "bluelight"
"""Key of the :class:`Services` in ``flask.Flask.extensions``."""
TOKEN_KEY = "bluelight:live:token"
"""Where the digest of a generated live API token is kept."""
_DIGEST = re.compile(r"^[0-9a-f]{64}$")


def user_message(err: Exception, redis_url: str) -> str:
    """What to tell the user about a failure, in one sentence and without a traceback."""
    if isinstance(err, RedisConnectionError | RedisTimeoutError):
        return (
            f"Redis at {redis_url} cannot be reached ({err}). Start it (redis-server --bind 127.0.0.1) or run "
            "`bluelight serve` without REDIS_URL to use the embedded one."
        )
    if isinstance(err, RedisError):
        return f"Redis at {redis_url} answered with an error: {err}"
    if isinstance(err, BluelightError):
        return str(err)
    raise err


@dataclass
class Services:
    """The Redis connection, the data set and its fingerprint (what jobs name it by), and the settings."""

    conn: Redis
    redis_url: str
    ds: Dataset
    fingerprint: str
    settings: DashboardSettings
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _fleet: FleetStatus | None = field(default=None, repr=False)
    _idle: IdleFleet | None = field(default=None, repr=False)
    _worlds: dict[str, ClosedLoopWorld] = field(default_factory=dict, repr=False)
    _results: dict[str, tuple[int, pd.DataFrame]] = field(default_factory=dict, repr=False)
    _calls: dict[tuple[date, str, tuple[str, ...]], pd.DataFrame] = field(default_factory=dict, repr=False)
    _first_sent: pd.Series | None = field(default=None, repr=False)
    _digest: str | None = field(default=None, repr=False)
    _basemap: tuple[bytes, bytes] | None = field(default=None, repr=False)
    _relations: dict[str, GapRelation] = field(default_factory=dict, repr=False)

    def bootstrap_digest(self) -> str | None:
        """The digest of the bootstrap admin token: the configured one's, else the generated one's kept in Redis.

        Redis keeps only the digest, so every web process of one Redis (gunicorn's, a restarted one) accepts the
        same token and nobody reads it there. None: no token was generated yet (Redis was away at start-up).
        """
        if self._digest is None:
            if self.settings.api_token:
                self._digest = tokens.digest(self.settings.api_token)
            else:
                raw = self.conn.get(TOKEN_KEY)
                kept = raw.decode() if isinstance(raw, bytes) else raw
                if kept is not None and not _DIGEST.match(kept):  # kept in plain text by 0.x: keep its digest
                    self.conn.set(TOKEN_KEY, tokens.digest(kept))
                    kept = tokens.digest(kept)
                self._digest = kept
        return self._digest

    def new_bootstrap_token(self) -> str | None:
        """A bootstrap token made now if this Redis has none: returned to be shown once (Redis keeps its digest)."""
        token = secrets.token_urlsafe(24)
        return token if self.conn.set(TOKEN_KEY, tokens.digest(token), nx=True) else None

    @cached_property
    def live_window(self) -> TimeWindow:
        """The times a live message may carry: now-ish or inside the data set (:class:`core.live.shadow.TimeWindow`)."""
        times = self.ds.incidents["call_time"]
        return TimeWindow(times.min().tz_convert("UTC"), times.max().tz_convert("UTC"))

    @cached_property
    def fleet_ids(self) -> frozenset[str]:
        """The data set's vehicle ids: the fleet a live status may speak of."""
        return frozenset(self.ds.vehicles["vehicle_id"].astype(str))

    def basemap_response(self) -> Response:
        """The offline basemap (:func:`core.routing.basemap.basemap_geojson`), built and compressed on first use."""
        with self._lock:
            if self._basemap is None:
                doc = basemap_geojson(self._idle_fleet().engine.net, river=thames_outline())
                text = json.dumps(doc, separators=(",", ":"))
                self._basemap = (text.encode(), gzip.compress(text.encode(), compresslevel=6))
            plain, packed = self._basemap
        headers = {"Cache-Control": "max-age=86400", "Vary": "Accept-Encoding"}
        if "gzip" in request.headers.get("Accept-Encoding", ""):
            return Response(
                packed, mimetype="application/geo+json", headers={**headers, "Content-Encoding": "gzip"}
            )
        return Response(plain, mimetype="application/geo+json", headers=headers)

    def calls(self, day: date, area: str | None, categories: list[str] | None) -> pd.DataFrame:
        """A day's calls in an area and categories, kept: every poll of a replay asks again.

        Filtering a year of incidents takes a noticeable fraction of a second.
        """
        wanted = (day, area or "", tuple(sorted(categories or [])))
        found = self._calls.get(wanted)
        if found is None:
            found = self.ds.calls_on(day, ccgs=area_ccgs(area), categories=categories)
            with self._lock:
                if len(self._calls) > 16:
                    self._calls.clear()
                self._calls[wanted] = found
        return found

    def submit(self, incident_ids: list[str], label: str, *, detail: bool, **params: Any) -> Run:
        """Enqueue the evaluation of these calls (idempotent: the same calls and parameters are one run)."""
        return submit_calls(
            self.conn,
            dataset=self.fingerprint,
            incident_ids=incident_ids,
            label=label,
            detail=detail,
            queue=self.settings.queue,
            **params,
        )

    def submit_day(
        self, day: date, area: str | None, categories: list[str] | None
    ) -> tuple[Run, Run, pd.DataFrame]:
        """Enqueue a day's replay and the study's method on the same calls; return both runs and the day's calls.

        The replay is the corrected estimator's, with details for the map; the study's run has none (its figure is
        shown beside, labelled).
        """
        calls = self.calls(day, area, categories)
        if calls.empty:
            msg = f"no calls on {day}" + (f" in {area}" if area else "") + f" in {self.ds.meta.label}"
            raise BluelightError(msg)
        ids_ = calls["incident_id"].tolist()
        run = self.submit(ids_, f"replay {day}", detail=True)
        study = self.submit(
            ids_, f"replay {day}, the study's method", detail=False, estimator="study", neighbourhood="study"
        )
        return run, study, calls

    def submit_benchmark(self, journeys: int = 2000) -> Run:
        """Enqueue the engine benchmark (one job)."""
        return submit_benchmark(
            self.conn, dataset=self.fingerprint, journeys=journeys, queue=self.settings.queue
        )

    def benchmark(self, run_id: str) -> pd.DataFrame | None:
        """The engine benchmark's journeys, or None until done."""
        return read_table_result(self.conn, run_id, BENCHMARK_KEY)

    def submit_comparison(self, cases: list[str], configs: list[str], seeds: int) -> Run:
        """Enqueue a closed-loop comparison, a job per case and seed (SYNTHETIC days the workers generate)."""
        items = comparison_items(cases, configs, seeds)
        return submit_sweep(self.conn, "closed-loop", items, queue=self.settings.queue)

    def comparison(self, run_id: str) -> pd.DataFrame | None:
        """A closed-loop comparison's table, or None until every case and seed is done."""
        results = sweep_results(self.conn, run_id)
        return None if results is None else comparison_table(read_meta(self.conn, run_id)["items"], results)

    def submit_world(self, config: str) -> Run:
        """Enqueue the closed-loop world of this data set dispatched by ``config`` (SYNTHETIC; one job)."""
        return submit_closed_loop_world(
            self.conn, dataset=self.fingerprint, config=config, queue=self.settings.queue
        )

    def world(self, run_id: str) -> ClosedLoopWorld | None:
        """A closed-loop world run's world, or None until it is done; read once (a week is 36,000 responses)."""
        found = self._worlds.get(run_id)
        if found is None:
            responses = read_table_result(self.conn, run_id, WORLD_KEY)
            moves = read_table_result(self.conn, run_id, WORLD_KEY, part="moves")
            if responses is None or moves is None:
                return None
            found = ClosedLoopWorld.read(
                self.ds, str(read_meta(self.conn, run_id)["config"]), responses, moves
            )
            with self._lock:
                if len(self._worlds) > 4:
                    self._worlds.clear()
                self._worlds[run_id] = found
        return found

    def submit_lfb(self, engine: str, mechanism: str) -> Run:
        """Enqueue the study's question on the bundled LFB 2009 records (REAL DATA; one job)."""
        return submit_lfb_experiment(
            self.conn, dataset=self.fingerprint, engine=engine, mechanism=mechanism, queue=self.settings.queue
        )

    def lfb_calls(self, run_id: str) -> pd.DataFrame | None:
        """The LFB run's fires (historical vs fastest station), or None until done."""
        return read_table_result(self.conn, run_id, LFB_KEY)

    def submit_control(self, incident_ids: list[str], engine: str, mechanism: str) -> Run:
        """Enqueue the negative control on an experiment's calls (SYNTHETIC data; one job)."""
        return submit_negative_control(
            self.conn,
            dataset=self.fingerprint,
            incident_ids=incident_ids,
            engine=engine,
            mechanism=mechanism,
            queue=self.settings.queue,
        )

    def control_calls(self, run_id: str) -> pd.DataFrame | None:
        """The negative control's evaluated calls, or None until done."""
        return read_table_result(self.conn, run_id, CONTROL_KEY)

    def live(self, incident_ids: list[str], *, detail: bool = True) -> dict[str, LiveRecord | None]:
        """Live calls' records (:func:`workers.live.read_live`), one round trip."""
        return read_live(
            self.conn, {i: live_run_id(self.fingerprint, i) for i in incident_ids}, detail=detail
        )

    def workers_running(self) -> int:
        """How many rq workers are registered with this Redis."""
        return int(Worker.count(connection=self.conn))

    def progress(self, run_id: str) -> Progress:
        """Calls done and total, and failures with their reasons."""
        return read_progress(self.conn, run_id)

    def results(self, run_id: str) -> pd.DataFrame:
        """The run's results so far, parsed once per change (a day is a few thousand rows)."""
        done = int(self.conn.hlen(key(run_id, "results")))
        cached = self._results.get(run_id)
        if cached is None or cached[0] != done:
            frame = read_results(self.conn, run_id)
            if len(frame):
                frame["call_time"] = pd.to_datetime(frame["call_time"], utc=True)
            with self._lock:
                if len(self._results) > 16:
                    self._results.clear()
                self._results[run_id] = (done, frame)
            return frame
        return cached[1]

    def detail(self, run_id: str, incident_id: str) -> CallDetail | None:
        """One call's routes and bids, or None while pending."""
        return read_detail(self.conn, run_id, incident_id)

    def details(self, run_id: str, incident_ids: list[str]) -> dict[str, CallDetail | None]:
        """Several calls' details at once (None for each one still pending)."""
        raw = self.conn.hmget(key(run_id, "details"), incident_ids) if incident_ids else []
        return {i: (parse_detail(r) if r else None) for i, r in zip(incident_ids, raw, strict=True)}

    def prepare_day(self, start_s: float, end_s: float) -> None:
        """Route the day's idle intervals in a background thread, so that playing the day never waits for them."""
        start, end = (pd.Timestamp(t, unit="s", tz="UTC") for t in (start_s, end_s))
        threading.Thread(
            target=lambda: self.idle().prepare(start, end), name="prepare-day", daemon=True
        ).start()

    def first_dispatch(self, incident_ids: pd.Series) -> pd.Series:
        """When the record first sent a vehicle to each call (NaT: never), aligned with ``incident_ids``.

        The whole data set's first dispatches are found once (a second for a year) and kept.
        """
        with self._lock:
            if self._first_sent is None:
                self._first_sent = first_sent(self.ds.responses).set_index("incident_id")["dispatch_time"]
            first = self._first_sent
        return pd.Series(incident_ids.map(first).to_numpy(), index=incident_ids.index)

    def fleet(self) -> FleetStatus:
        """The fleet for the map (busy jobs and the idle-fleet estimate), built on first use.

        Building it loads the road network.
        """
        with self._lock:
            if self._fleet is None:
                idle = self._idle_fleet()
                self._fleet = FleetStatus(self.ds, idle, idle.engine)
            return self._fleet

    def idle(self) -> IdleFleet:
        """The record's idle-fleet estimate (the map's, and the one the auction's bidders get), built on first use."""
        with self._lock:
            return self._idle_fleet()

    def engine_error(self, profile: str) -> GapRelation:
        """The engine's error on real journeys, once a profile (:mod:`core.study.rank_check`, bundled LFB records)."""
        with self._lock:
            found = self._relations.get(profile)
        if found is None:
            found = bundled_relation(self._idle_fleet().engine, profile=profile)
            with self._lock:
                self._relations[profile] = found
        return found

    def _idle_fleet(self) -> IdleFleet:
        if self._idle is None:
            self._idle = IdleFleet(self.ds, open_engine())
        return self._idle


def services() -> Services:
    """The running app's services (inside a request or an app context)."""
    found: Services = current_app.extensions[EXTENSION]
    return found
