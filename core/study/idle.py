"""Idle-fleet estimation: which vehicles were free at a call, and where.

The data does not say where idle vehicles were. A vehicle is idle at ``t`` when ``t`` lies between one job's clear
and the next job's dispatch (never between a dispatch and its clear). Where it was is a model (``model``):

- ``interpolate``, the study's: along the route (civilian profile, departing at the clear) from where it cleared
  to where it was next dispatched, at the share of the interval elapsed (uniform speed along the route); before
  its first job of the data, where it was first dispatched;
- ``home-then-wait``: along the route from where it cleared to its home station at the route's own speed, then
  waiting at the station until its next dispatch; before its first job, at its station.

Either way, after its last job it is on its way home (as ``home-then-wait``), and a vehicle with no job at all is at
its station. Where the vehicles table gives shifts (``07-19``, local hours), only vehicles on shift count.

A vehicle on shift is not always staffed: about one vehicle-shift in seven never is, and the record cannot show it.
``staffed=True`` (the corrected estimator's candidates) keeps only the idle intervals with *evidence of staffing*:
those between two jobs of the same vehicle dispatched within one shift (the same day's ``07-19``, say). Before a
shift's first job, after its last and on a shift with no job the crew may not have been there, so those are dropped.
Where the data set keeps its roster (its ``shifts`` table, :data:`core.records.incidents.OPTIONAL_TABLES`, with the
shifts no crew logged on to, as a CAD keeps them), that is the evidence instead: a vehicle counts while a crew is
logged on to it, before its first job and after its last too. Where it logs the crews' meal breaks (its ``breaks``
table), a vehicle is not idle during its break either; without that table no one is left out for a break.
Which model is closer to the truth is measured on the synthetic world, where the truth is known
(:func:`core.study.negative_control.idle_position_errors`); the default is the closer one.

Queries are answered for many calls at once (:meth:`IdleFleet.at_many`, one pass per hour of calls): a call's own
Python work would cost more than its routing. A vehicle on its way home needs its route only while it is still
driving: once the route's travel time (one many-to-one sweep for all the intervals ending at the same station, in
the same speed band) has elapsed, it is at the station; one that is certainly too far from a call (by a bound of
its route's length from a second sweep) is not routed at all. Each route needed is computed on first use and kept
(the latest :data:`ROUTES_KEPT` of them: a day's calls reuse them; a year's would not fit in memory).
"""

from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass
from datetime import datetime
from enum import IntEnum
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.arrays import BoolArray, FloatArray, IntArray
from core.clock import LONDON_TZ, hours_of_week
from core.coords import METRES_PER_DEGREE, haversine_m
from core.errors import ConfigError, DataError
from core.records.incidents import Dataset, as_text, epoch_ns, first_row_of
from core.routing.engine import NetworkRouter, Router, RouteShape, RoutingEngine, points_at
from core.routing.network import Snapped

__all__ = [
    "DEFAULT_AREA_KM2",
    "DEFAULT_IDLE_MODEL",
    "IDLE_MODELS",
    "LONDON_CENTRE",
    "SWEPT_AHEAD_S",
    "IdleFleet",
    "IdleIntervals",
    "IdleMatches",
    "IdlePositions",
    "Kind",
    "shift_began",
    "shift_bounds",
    "shift_hours",
    "shift_instance",
]

DEFAULT_AREA_KM2 = 20.0
"""The study's neighbourhood of a call: idle vehicles within a circle of this area (radius 2.52 km)."""

IDLE_MODELS = ("home-then-wait", "interpolate")
"""Where an idle vehicle is taken to be (module docstring); ``interpolate`` is the study's."""

DEFAULT_IDLE_MODEL = "home-then-wait"
"""The model closer to the true positions of the synthetic world (``docs/results.md``)."""


LONDON_CENTRE = (51.5074, -0.1278)
"""Charing Cross, the centre of the whole-London idle query (lat, lon)."""
_ALL_LONDON_KM2 = np.pi * 45.0**2
"""A circle of 45 km radius round Charing Cross holds every point of Greater London."""

ROUTES_KEPT = 40_000
"""Idle-interval routes kept (about 2 KB each): a replay or an evaluation in time order needs only the recent ones,
and a route dropped is routed again, the same, if asked for."""

SWEPT_AHEAD_S = 24 * 3600.0
"""How far past a query's calls the routes' travel times join its sweeps (:meth:`IdleFleet._durations`), seconds."""

_BOUND_SLACK_M = 1.0
"""Metres added to a bound proving a vehicle out of reach: a point interpolated in degrees is not exactly on the
great circle the route's lengths are measured along."""
_FAR = 1e12
"""Seconds standing for "before all data" / "after all data" (not inf: interval ends are bucketed by hour)."""
_BREAK_KEY = 1e10
"""Seconds since the epoch stay below it (until 2286): a vehicle's row times it, plus a time, orders the breaks by
vehicle, then time, in one sorted array (exact in a float64 for 900,000 vehicles)."""


class Kind(IntEnum):
    """What an idle interval's vehicle does over it (the ``kind`` of :class:`IdleIntervals`)."""

    FIXED = 0
    """It stays at one point."""
    SPREAD = 1
    """It is spread uniformly along a route over the interval (the study's interpolation)."""
    GO_HOME = 2
    """It drives the route home at the route's own pace, then waits at its station."""


@dataclass(eq=False)
class IdleIntervals:
    """Every vehicle's idle intervals, one row each, as columns; times are seconds since the Unix epoch.

    The first eight columns come from the record; the snapped ends from one nearest-node query; ``duration``,
    ``swept``, ``length_m`` and ``reach_m`` are filled in as queries route the intervals (:meth:`IdleFleet._durations`).
    """

    vehicle: IntArray
    start: FloatArray
    end: FloatArray
    kind: IntArray
    """:class:`Kind`."""
    from_lat: FloatArray
    from_lon: FloatArray
    to_lat: FloatArray
    to_lon: FloatArray
    from_node: IntArray
    """The road node nearest each end of a routed interval (-1: not routed)."""
    to_node: IntArray
    from_snap_m: FloatArray
    to_snap_m: FloatArray
    depart_hour: IntArray
    """The hour of week a route departs (its start): the router's band."""
    duration: FloatArray
    """The route's travel time, seconds (NaN: not yet known, or no route)."""
    swept: BoolArray
    """Whether the interval's duration was looked for in a sweep (found or not: NaN stays NaN)."""
    length_m: FloatArray
    reach_m: FloatArray
    """An upper bound of each route's length, known with its duration."""


@dataclass(frozen=True)
class IdlePositions:
    """Idle vehicles near a call and where they were estimated to be, nearest first."""

    vehicle_id: list[str]
    vehicle_type: list[str]
    lat: npt.NDArray[np.float64]
    lon: npt.NDArray[np.float64]
    distance_m: npt.NDArray[np.float64]
    """Straight distance to the call."""

    def __len__(self) -> int:
        return len(self.vehicle_id)

    def within(self, radius_m: float) -> IdlePositions:
        """Those no farther than ``radius_m`` from the call."""
        keep = np.flatnonzero(self.distance_m <= radius_m)
        return IdlePositions(
            vehicle_id=[self.vehicle_id[k] for k in keep],
            vehicle_type=[self.vehicle_type[k] for k in keep],
            lat=self.lat[keep],
            lon=self.lon[keep],
            distance_m=self.distance_m[keep],
        )


@dataclass(frozen=True)
class IdleMatches:
    """Many calls' idle vehicles at once, columnar: call ``k``'s are rows ``ptr[k]:ptr[k + 1]``, nearest first."""

    ptr: npt.NDArray[np.int64]
    vehicle: npt.NDArray[np.int64]
    """Index into the fleet's ``vehicle_id``."""
    lat: npt.NDArray[np.float64]
    lon: npt.NDArray[np.float64]
    distance_m: npt.NDArray[np.float64]
    fleet_ids: list[str]
    fleet_types: list[str]

    def __len__(self) -> int:
        return len(self.ptr) - 1

    def joined(
        self, call: IntArray, vehicle: IntArray, lat: FloatArray, lon: FloatArray, distance_m: FloatArray
    ) -> IdleMatches:
        """These matches with the rows given added (call ``call[j]``'s vehicle ``vehicle[j]``), nearest first.

        A vehicle given for a call replaces its estimated row there: the corrected estimator adds the first
        allocation's vehicles where the record says they were sent from.
        """
        n = len(self)
        own = np.repeat(np.arange(n), np.diff(self.ptr))
        given = pd.MultiIndex.from_arrays([call, vehicle])
        keep = ~pd.MultiIndex.from_arrays([own, self.vehicle]).isin(given)
        c = np.concatenate([own[keep], call])
        d = np.concatenate([self.distance_m[keep], distance_m])
        order = np.lexsort((d, c))
        return IdleMatches(
            ptr=np.searchsorted(c[order], np.arange(n + 1)),
            vehicle=np.concatenate([self.vehicle[keep], vehicle])[order],
            lat=np.concatenate([self.lat[keep], lat])[order],
            lon=np.concatenate([self.lon[keep], lon])[order],
            distance_m=d[order],
            fleet_ids=self.fleet_ids,
            fleet_types=self.fleet_types,
        )

    def within(self, radius_m: FloatArray) -> IdleMatches:
        """Only the rows no farther from their call ``k`` than ``radius_m[k]``."""
        own = np.repeat(np.arange(len(self)), np.diff(self.ptr))
        keep = self.distance_m <= radius_m[own]
        return IdleMatches(
            ptr=np.searchsorted(own[keep], np.arange(len(self) + 1)),
            vehicle=self.vehicle[keep],
            lat=self.lat[keep],
            lon=self.lon[keep],
            distance_m=self.distance_m[keep],
            fleet_ids=self.fleet_ids,
            fleet_types=self.fleet_types,
        )

    def of(self, k: int) -> IdlePositions:
        """Call ``k``'s idle vehicles."""
        a, b = int(self.ptr[k]), int(self.ptr[k + 1])
        veh = self.vehicle[a:b]
        return IdlePositions(
            vehicle_id=[self.fleet_ids[v] for v in veh],
            vehicle_type=[self.fleet_types[v] for v in veh],
            lat=self.lat[a:b],
            lon=self.lon[a:b],
            distance_m=self.distance_m[a:b],
        )


class IdleFleet:
    """Idle intervals of every vehicle of a data set, queried by time and place (module docstring)."""

    def __init__(
        self,
        ds: Dataset,
        engine: RoutingEngine,
        *,
        profile: str = "civilian",
        model: str = DEFAULT_IDLE_MODEL,
        staffed: bool = False,
    ) -> None:
        """``staffed``: only the idle intervals with evidence of staffing (module docstring).

        Raises
        ------
        ConfigError
            For an unknown ``model``.
        DataError
            For ``staffed`` without the vehicles' shifts, which the evidence needs.
        """
        if model not in IDLE_MODELS:
            msg = f"idle model {model!r} is not one of {', '.join(IDLE_MODELS)}"
            raise ConfigError(msg)
        self.engine, self.model, self.staffed = engine, model, staffed
        self.router: Router = engine.router(profile)
        veh = ds.vehicles.reset_index(drop=True)
        self.vehicle_id = veh["vehicle_id"].astype(str).tolist()
        self.vehicle_type = veh["vehicle_type"].astype(str).tolist()
        stations = ds.stations.set_index("station_id")
        self.home_lat = veh["home_station_id"].map(stations["lat"]).to_numpy(float)
        self.home_lon = veh["home_station_id"].map(stations["lon"]).to_numpy(float)
        self._shift = shift_hours(veh)
        if staffed and self._shift is None:
            msg = (
                "vehicles: field 'shift' is empty, and evidence of staffing needs each vehicle's shift (07-19, say); "
                "--neighbourhood study works without it"
            )
            raise DataError(msg)
        self._shift_bounds = [shift_bounds(text) for text in veh["shift"]] if staffed else []
        self._breaks = self._interval_keys(ds.breaks) if staffed and ds.breaks is not None else None
        """Staffed, with the data set's breaks: (vehicle * :data:`_BREAK_KEY` + start, vehicle, end), by key."""
        roster = ds.shifts
        self._logged_on = (
            self._interval_keys(roster[roster["logged_on"].astype(bool)])
            if staffed and roster is not None
            else None
        )
        """Staffed, with the data set's roster: the shifts a crew logged on to, keyed as the breaks are."""
        self._build(ds.responses)
        self._routes: dict[int, RouteShape] = {}
        self._routes_lock = threading.Lock()

    def _interval_keys(self, frame: pd.DataFrame) -> tuple[FloatArray, IntArray, FloatArray]:
        """A table of vehicles' intervals (breaks, shifts: none overlapping another of its vehicle), by key."""
        v = first_row_of(as_text(frame["vehicle_id"]), self.vehicle_id).astype(np.int64)
        start, end = epoch_ns(frame["start_time"]) / 1e9, epoch_ns(frame["end_time"]) / 1e9
        key = v * _BREAK_KEY + start
        order = np.argsort(key, kind="stable")
        return key[order], v[order], end[order]

    @staticmethod
    def _inside(keys: tuple[FloatArray, IntArray, FloatArray], vehicle: IntArray, t: FloatArray) -> BoolArray:
        """Whether ``t[k]`` (s since the epoch) lies in one of vehicle ``vehicle[k]``'s intervals of ``keys``."""
        key, v, end = keys
        if not len(key):
            return np.zeros(len(vehicle), dtype=bool)
        j = np.searchsorted(key, vehicle * _BREAK_KEY + t, side="right") - 1  # the latest interval begun by t
        k = np.maximum(j, 0)
        on: BoolArray = (j >= 0) & (v[k] == vehicle) & (t < end[k])
        return on

    def _build(self, responses: pd.DataFrame) -> None:
        v = first_row_of(as_text(responses["vehicle_id"]), self.vehicle_id)
        disp_ns, clear_ns = epoch_ns(responses["dispatch_time"]), epoch_ns(responses["clear_time"])
        order = np.lexsort((clear_ns, disp_ns, v))  # stable: a job stood down as it was sent comes first
        v = v[order].astype(np.int64)
        disp, clear = disp_ns[order] / 1e9, clear_ns[order] / 1e9
        r = responses[["dispatch_lat", "dispatch_lon", "clear_lat", "clear_lon"]].iloc[order]
        change = v[1:] != v[:-1]
        first = np.r_[True, change] if len(v) else np.zeros(0, dtype=bool)
        last = np.r_[change, True] if len(v) else np.zeros(0, dtype=bool)
        nxt = np.flatnonzero(~last)  # a job followed by another of the same vehicle
        d_lat, d_lon = r["dispatch_lat"].to_numpy(float), r["dispatch_lon"].to_numpy(float)
        c_lat, c_lon = r["clear_lat"].to_numpy(float), r["clear_lon"].to_numpy(float)
        if self.model == "interpolate":  # before: where first dispatched; between: towards the next dispatch
            before_lat, before_lon, kind_between = d_lat[first], d_lon[first], Kind.SPREAD
            to_lat, to_lon = d_lat[nxt + 1], d_lon[nxt + 1]
        else:  # before: at the station; between: home at the route's pace, then waiting
            before_lat, before_lon, kind_between = (
                self.home_lat[v[first]],
                self.home_lon[v[first]],
                Kind.GO_HOME,
            )
            to_lat, to_lon = self.home_lat[v[nxt]], self.home_lon[v[nxt]]
        parts = {
            "vehicle": [v[first], v[nxt], v[last]],
            "start": [np.full(first.sum(), -_FAR), clear[nxt], clear[last]],
            "end": [disp[first], disp[nxt + 1], np.full(last.sum(), _FAR)],
            "kind": [
                np.full(first.sum(), Kind.FIXED),
                np.full(len(nxt), kind_between),
                np.full(last.sum(), Kind.GO_HOME),
            ],
            "from_lat": [before_lat, c_lat[nxt], c_lat[last]],
            "from_lon": [before_lon, c_lon[nxt], c_lon[last]],
            "to_lat": [before_lat, to_lat, self.home_lat[v[last]]],
            "to_lon": [before_lon, to_lon, self.home_lon[v[last]]],
        }
        idle = {k: np.concatenate(p) for k, p in parts.items()}
        never = np.setdiff1d(np.arange(len(self.vehicle_id)), v)
        idle["vehicle"] = np.concatenate([idle["vehicle"], never])
        idle["start"] = np.concatenate([idle["start"], np.full(len(never), -_FAR)])
        idle["end"] = np.concatenate([idle["end"], np.full(len(never), _FAR)])
        idle["kind"] = np.concatenate([idle["kind"], np.full(len(never), Kind.FIXED)])
        for a, b in (
            ("from_lat", self.home_lat),
            ("from_lon", self.home_lon),
            ("to_lat", self.home_lat),
            ("to_lon", self.home_lon),
        ):
            idle[a] = np.concatenate([idle[a], b[never]])
        keep = idle["end"] > idle["start"]
        if self.staffed and self._logged_on is None:  # no roster: only between two jobs of one shift (the
            # first, last and never-used intervals go); with one, the shifts logged on to decide, at each query
            keep &= np.concatenate(
                [
                    np.zeros(first.sum(), dtype=bool),
                    self._same_shift(v[nxt], disp[nxt], disp[nxt + 1]),
                    np.zeros(last.sum() + len(never), dtype=bool),
                ]
            )
        # by vehicle, then time: a query lists its vehicles in this order, so vehicles tied for a call (two at one
        # station) are ordered by the vehicles table, however much of the record was read (a span of it gives the
        # whole record's picks, :mod:`core.study.span`)
        kept = np.flatnonzero(keep)
        kept = kept[np.lexsort((idle["start"][kept], idle["vehicle"][kept]))]
        base = {k: a[kept] for k, a in idle.items()}
        # the ends of every interval with a route, snapped in one KD-tree query (not two points a route)
        n = len(base["kind"])
        routed_at = np.flatnonzero(base["kind"] != Kind.FIXED)
        ends_lat = np.concatenate([base["from_lat"][routed_at], base["to_lat"][routed_at]])
        ends_lon = np.concatenate([base["from_lon"][routed_at], base["to_lon"][routed_at]])
        dist, node = self.engine.net.nearest_nodes(ends_lat, ends_lon)
        n_routed = len(routed_at)
        ends: dict[str, npt.NDArray[Any]] = {}
        for key, values, fill in (
            ("from_node", node[:n_routed], -1),
            ("to_node", node[n_routed:], -1),
            ("from_snap_m", dist[:n_routed], np.inf),
            ("to_snap_m", dist[n_routed:], np.inf),
        ):
            ends[key] = np.full(n, fill, dtype=values.dtype)
            ends[key][routed_at] = values
        # a route departs at the interval's start (its hour of week picks the speeds); its travel time is computed
        # when first needed (:meth:`_durations`)
        departs = pd.to_datetime(np.maximum(base["start"], 0.0), unit="s", utc=True)
        self.iv = IdleIntervals(
            **base,
            **ends,
            depart_hour=hours_of_week(departs),
            duration=np.full(n, np.nan),
            swept=np.zeros(n, dtype=bool),
            length_m=np.full(n, np.nan),
            reach_m=np.full(n, np.nan),
        )
        # bucket intervals by hour for fast lookup; open-ended ones are checked on every query
        t_lo = float(np.min(disp)) if len(disp) else 0.0
        t_hi = float(np.max(clear)) if len(clear) else 0.0
        self._t0 = t_lo
        n_hours = int((t_hi - t_lo) // 3600) + 2
        s_h = np.clip(((self.iv.start - t_lo) // 3600).astype(np.int64), 0, n_hours - 1)
        e_h = np.clip(((self.iv.end - t_lo) // 3600).astype(np.int64), 0, n_hours - 1)
        spans = e_h - s_h + 1
        ids = np.repeat(np.arange(len(s_h)), spans)
        hours = np.repeat(s_h, spans) + (np.arange(spans.sum()) - np.repeat(np.cumsum(spans) - spans, spans))
        order = np.argsort(hours, kind="stable")
        self._bucket_ids = ids[order]
        self._bucket_ptr = np.searchsorted(hours[order], np.arange(n_hours + 1))

    def _same_shift(self, vehicle: IntArray, t0: FloatArray, t1: FloatArray) -> BoolArray:
        """Whether vehicle ``vehicle[k]`` was on one and the same shift at ``t0[k]`` and ``t1[k]`` (s since epoch)."""
        bounds = np.array([b or (0, 0) for b in self._shift_bounds], dtype=np.int64).reshape(-1, 2)
        start_h = bounds[vehicle, 0]
        length_h = (bounds[vehicle, 1] - start_h) % 24
        length_h[length_h == 0] = 24
        known = np.array([b is not None for b in self._shift_bounds], dtype=bool)[vehicle]
        a, b = (shift_instance(t, start_h, length_h) for t in (t0, t1))
        same: BoolArray = known & (a >= 0) & (a == b)
        return same

    def prepare(self, start: datetime | pd.Timestamp, end: datetime | pd.Timestamp) -> int:
        """Route now every interval that overlaps ``[start, end)`` and needs a route; return how many were routed.

        Queries route lazily, so the first query of each hour pays for its routes; a view that is about to play a
        day (the dashboard) prepares it in the background instead.
        """
        t0, t1 = pd.Timestamp(start).timestamp(), pd.Timestamp(end).timestamp()
        iv = self.iv
        need = (iv.start < t1) & (iv.end > t0) & (iv.kind != Kind.FIXED)
        todo = np.array([i for i in np.flatnonzero(need).tolist() if i not in self._routes], dtype=np.int64)
        self._routes_of(todo)
        return len(todo)

    def _durations(
        self, ids: npt.NDArray[np.int64], t: npt.NDArray[np.float64] | None = None
    ) -> npt.NDArray[np.float64]:
        """The travel times of the routes of intervals ``ids``, NaN where only :meth:`_route` can tell (it raises).

        Computed once per interval, in one many-to-one sweep per (speed band, destination) for those not known
        yet: the time is the route's own (:meth:`core.routing.engine.NetworkRouter.route`), to the bit,
        without its path; a second sweep bounds the route's length (``reach_m``,
        :meth:`core.routing.engine.NetworkRouter.path_length_bound_m`). With the times ``t`` they are asked
        at, the intervals on the road in the :data:`SWEPT_AHEAD_S` after them join the sweeps too: a worker's
        batch (a day's job is 200 calls) would otherwise sweep again the next one's.
        """
        iv, swept = self.iv, self.iv.swept
        todo = ids[~swept[ids]]
        if len(todo) and t is not None and len(t):
            todo = np.concatenate(
                [todo, self._on_road_between(float(np.min(t)), float(np.max(t)) + SWEPT_AHEAD_S)]
            )
            todo = todo[~swept[todo]]
        todo = np.unique(todo)
        swept[todo] = True
        todo = todo[
            (iv.from_snap_m[todo] <= self.engine.max_snap_m) & (iv.to_snap_m[todo] <= self.engine.max_snap_m)
        ]
        router = self.router
        if len(todo) and isinstance(router, NetworkRouter):
            band = router.band_of_hour[iv.depart_hour[todo]]
            to_node = iv.to_node[todo]
            order = np.lexsort((to_node, band))
            todo, band, to_node = todo[order], band[order], to_node[order]
            cut = np.flatnonzero((np.diff(band) != 0) | (np.diff(to_node) != 0)) + 1
            ms, road_m = np.empty(len(todo)), np.empty(len(todo))
            # two sweeps a group (times, then a bound of the lengths); the rest for all of them at once, after
            for group in np.split(np.arange(len(todo)), cut):
                hour, sources, to = (
                    int(iv.depart_hour[todo[group[0]]]),
                    iv.from_node[todo[group]],
                    int(to_node[group[0]]),
                )
                ms[group] = router.path_ms(sources, to, depart=hour)
                road_m[group] = router.path_length_bound_m(sources, to, ms[group], depart=hour)
            offroad, net = router.profile.offroad_time_s, self.engine.net
            iv.duration[todo] = ms / 1000 + (offroad(iv.from_snap_m[todo]) + offroad(iv.to_snap_m[todo]))
            f_node, t_node = iv.from_node[todo], iv.to_node[todo]
            legs = haversine_m(
                iv.from_lat[todo], iv.from_lon[todo], net.node_lat[f_node], net.node_lon[f_node]
            )
            legs += haversine_m(net.node_lat[t_node], net.node_lon[t_node], iv.to_lat[todo], iv.to_lon[todo])
            iv.reach_m[todo] = road_m + legs
        return iv.duration[ids]

    def _on_road_between(self, t0: float, t1: float) -> npt.NDArray[np.int64]:
        """The intervals with a route that overlap the hours of ``[t0, t1]`` (repeats included)."""
        last = len(self._bucket_ptr) - 2
        h0, h1 = (int(np.clip((v - self._t0) // 3600, 0, last)) for v in (t0, t1))
        ids = self._bucket_ids[self._bucket_ptr[h0] : self._bucket_ptr[h1 + 1]]
        routed: npt.NDArray[np.int64] = ids[self.iv.kind[ids] != Kind.FIXED]
        return routed

    def _route(self, i: int) -> RouteShape:
        """Interval ``i``'s route (its time is the interval's duration from then on)."""
        return self._routes_of(np.array([i]))[0]

    def _routes_of(self, ids: npt.NDArray[np.int64]) -> list[RouteShape]:
        """The routes of intervals ``ids`` (:meth:`_route`): those not kept yet routed together, and kept.

        Raises
        ------
        OutsideNetworkError
            For an interval whose end is farther from the roads than the engine's limit, naming the distance.
        """
        kept = self._routes
        found = {i: kept.get(i) for i in ids.tolist()}
        todo = np.array([i for i, route in found.items() if route is None], dtype=np.int64)
        if len(todo):
            iv = self.iv
            far = todo[np.maximum(iv.from_snap_m[todo], iv.to_snap_m[todo]) > self.engine.max_snap_m]
            if len(far):  # (snapped when built; snapping again says why it is too far)
                i = int(far[0])
                self.engine.snap([iv.from_lat[i], iv.to_lat[i]], [iv.from_lon[i], iv.to_lon[i]])
            ends = [
                Snapped(iv.from_lat[todo], iv.from_lon[todo], iv.from_node[todo], iv.from_snap_m[todo]),
                Snapped(iv.to_lat[todo], iv.to_lon[todo], iv.to_node[todo], iv.to_snap_m[todo]),
            ]
            departs = iv.depart_hour[todo].tolist()
            routed = self.router.shapes(ends[0], ends[1], departs)
            iv.length_m[todo] = [r.cum_m[-1] for r in routed]
            # not network routes, which no sweep timed: their routes' times
            for k in np.flatnonzero(np.isnan(iv.duration[todo])).tolist():
                one = slice(k, k + 1)
                iv.duration[todo[k]] = self.router.route(
                    ends[0][one], ends[1][one], depart=departs[k]
                ).travel_time_s
            # a view's threads share the fleet (the replay prepares a day in one); when the cache is full its
            # oldest half goes: a year's routes would not fit in memory
            fresh = dict(zip(todo.tolist(), routed, strict=True))
            with self._routes_lock:
                for i, route in fresh.items():
                    if len(kept) >= ROUTES_KEPT:
                        for old in list(itertools.islice(kept, ROUTES_KEPT // 2)):
                            del kept[old]
                    kept[i] = route
            found.update(fresh)
        return [cast(RouteShape, found[i]) for i in ids.tolist()]

    def _positions(
        self,
        ids: npt.NDArray[np.int64],
        t: npt.NDArray[np.float64],
        near: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float | FloatArray] | None = None,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Where the vehicle of interval ``ids[k]`` is at ``t[k]`` (module docstring).

        ``near`` (lat, lon, radius_m; one radius, or one a row): NaN for a vehicle on the road that is certainly
        farther than ``radius_m`` from its point (:meth:`_drop_out_of_reach`), first by the longest its route can be,
        then by its length: most vehicles on the road near a call are never placed, and many never routed.
        """
        iv = self.iv
        lat, lon = iv.to_lat[ids].copy(), iv.to_lon[ids].copy()  # where a fixed interval waits
        moving = np.flatnonzero(iv.kind[ids] != Kind.FIXED)
        m_ids = ids[moving]
        duration = self._durations(m_ids, t[moving])  # NaN: a time only the route can tell
        span = iv.end[m_ids] - iv.start[m_ids]
        home = iv.kind[m_ids] == Kind.GO_HOME
        span[home] = np.maximum(duration[home], 1e-9)
        frac = np.minimum(np.maximum((t[moving] - iv.start[m_ids]) / span, 0.0), 1.0)
        # arrived home: the route's last point (the station, or its node when the station is on the road)
        arrived = moving[frac == 1.0]
        to_node, on_road = iv.to_node[ids[arrived]], iv.to_snap_m[ids[arrived]] <= 0
        lat[arrived[on_road]] = self.engine.net.node_lat[to_node[on_road]]
        lon[arrived[on_road]] = self.engine.net.node_lon[to_node[on_road]]
        driving, frac = moving[frac != 1.0], frac[frac != 1.0]
        if near is not None:  # out of reach even on the longest route its time allows: not routed at all
            driving, frac = self._drop_out_of_reach(ids, driving, frac, near, iv.reach_m, lat, lon)
        # their lengths, and their times where only the route could tell (or why not)
        routed = np.unique(ids[driving])
        routes = dict(zip(routed.tolist(), self._routes_of(routed), strict=True))
        unknown = np.flatnonzero(np.isnan(frac))
        elapsed = t[driving[unknown]] - iv.start[ids[driving[unknown]]]
        frac[unknown] = np.minimum(
            np.maximum(elapsed / np.maximum(iv.duration[ids[driving[unknown]]], 1e-9), 0.0), 1.0
        )
        if near is not None:  # out of reach on its route as it is: not placed
            driving, frac = self._drop_out_of_reach(ids, driving, frac, near, iv.length_m, lat, lon)
        lat[driving], lon[driving] = points_at([routes[i] for i in ids[driving].tolist()], frac)
        return lat, lon

    def _drop_out_of_reach(
        self,
        ids: npt.NDArray[np.int64],
        driving: npt.NDArray[np.int64],
        frac: npt.NDArray[np.float64],
        near: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float | FloatArray],
        length_m: npt.NDArray[np.float64],
        lat: npt.NDArray[np.float64],
        lon: npt.NDArray[np.float64],
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Mark NaN in ``lat``/``lon`` the vehicles of ``driving`` certainly out of reach; return the others.

        The vehicle of row ``k = driving[j]`` is at share ``frac[j]`` of route ``ids[k]``, at most
        ``length_m[ids[k]]`` long (unknown: kept), and its call's point is ``near`` at ``k``. A point ``d`` along
        a route is within ``d`` of its start and within the rest of the route of its end.
        """
        iv, (n_lat, n_lon, radius), i = self.iv, near, ids[driving]
        radius_m = np.broadcast_to(radius, n_lat.shape)[driving]
        along = frac * length_m[i]
        from_start = haversine_m(n_lat[driving], n_lon[driving], iv.from_lat[i], iv.from_lon[i]) - along
        from_end = haversine_m(n_lat[driving], n_lon[driving], iv.to_lat[i], iv.to_lon[i])
        from_end -= length_m[i] - along
        far = np.maximum(from_start, from_end) > radius_m + _BOUND_SLACK_M
        lat[driving[far]], lon[driving[far]] = np.nan, np.nan
        return driving[~far], frac[~far]

    def at_many(
        self,
        when: list[pd.Timestamp] | list[datetime] | pd.DatetimeIndex | pd.api.extensions.ExtensionArray,
        lat: npt.ArrayLike,
        lon: npt.ArrayLike,
        *,
        area_km2: float = DEFAULT_AREA_KM2,
        box_km: float | None = None,
        radius_m: npt.ArrayLike | None = None,
    ) -> IdleMatches:
        """The idle vehicles of many calls, each as :meth:`at` gives them, in one pass per hour of calls.

        ``radius_m``: a circle of its own for each call instead (the corrected estimator's bound, metres).
        """
        times = pd.DatetimeIndex(when).as_unit("ns")
        ns = times.asi8
        t = ns / 1e9  # as Timestamp.timestamp() has it, which rounds to the microsecond
        finer = np.flatnonzero(ns % 1000 != 0)
        t[finer] = [round(int(v) / 1e9, 6) for v in ns[finer]]
        c_lat, c_lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
        radius = np.broadcast_to(
            np.asarray(radius_m, dtype=float)
            if radius_m is not None
            else np.sqrt(area_km2 / np.pi) * 1000
            if box_km is None
            else box_km * 1000 / np.sqrt(2),
            c_lat.shape,
        )
        iv = self.iv
        hour = np.clip((t - self._t0) // 3600, 0, len(self._bucket_ptr) - 2).astype(np.int64)
        local_h = None
        if self._shift is not None:
            local_h = np.asarray(
                (times.tz_convert(LONDON_TZ) if times.tz is not None else times).hour, dtype=np.int64
            )
        by_hour = np.argsort(hour, kind="stable")
        pair_call, pair_iv = [], []
        for calls in np.split(by_hour, np.flatnonzero(np.diff(hour[by_hour])) + 1):
            if not len(calls):
                continue
            h = int(hour[calls[0]])
            ids = self._bucket_ids[self._bucket_ptr[h] : self._bucket_ptr[h + 1]]
            tc = t[calls][:, None]
            valid = (iv.start[ids][None, :] <= tc) & (tc < iv.end[ids][None, :])
            if self._shift is not None and local_h is not None:  # (both or neither)
                valid &= self._shift[iv.vehicle[ids]][:, local_h[calls]].T
            row, col = np.nonzero(valid)
            pair_call.append(calls[row])
            pair_iv.append(ids[col])
        pc = np.concatenate(pair_call) if pair_call else np.zeros(0, dtype=np.int64)
        pi = np.concatenate(pair_iv) if pair_iv else np.zeros(0, dtype=np.int64)
        order = np.argsort(pc, kind="stable")  # call by call, each in its hour's order
        pc, pi = pc[order], pi[order]
        if self._breaks is not None:  # staffed, and the data set says who was on a break
            free = ~self._inside(self._breaks, iv.vehicle[pi], t[pc])
            pc, pi = pc[free], pi[free]
        if self._logged_on is not None:  # staffed, and the roster says whose crew had logged on
            crewed = self._inside(self._logged_on, iv.vehicle[pi], t[pc])
            pc, pi = pc[crewed], pi[crewed]
        p_lat, p_lon = self._positions(pi, t[pc], near=(c_lat[pc], c_lon[pc], radius[pc]))
        dist = haversine_m(c_lat[pc], c_lon[pc], p_lat, p_lon)
        if box_km is None or radius_m is not None:
            inside = dist <= radius[pc]
        else:
            half = box_km * 500
            dy = (p_lat - c_lat[pc]) * METRES_PER_DEGREE
            dx = (p_lon - c_lon[pc]) * METRES_PER_DEGREE * np.cos(np.radians(c_lat[pc]))
            inside = (np.abs(dx) <= half) & (np.abs(dy) <= half)
        keep = np.flatnonzero(inside)
        keep = keep[np.argsort(dist[keep], kind="stable")]
        keep = keep[np.argsort(pc[keep], kind="stable")]  # by call, nearest first (ties: the hour's order)
        return IdleMatches(
            ptr=np.searchsorted(pc[keep], np.arange(len(t) + 1)),
            vehicle=iv.vehicle[pi[keep]],
            lat=p_lat[keep],
            lon=p_lon[keep],
            distance_m=dist[keep],
            fleet_ids=self.vehicle_id,
            fleet_types=self.vehicle_type,
        )

    def at(
        self,
        when: datetime | pd.Timestamp,
        lat: float,
        lon: float,
        *,
        area_km2: float = DEFAULT_AREA_KM2,
        box_km: float | None = None,
        radius_m: float | None = None,
    ) -> IdlePositions:
        """The idle vehicles within ``area_km2`` (a circle) of (``lat``, ``lon``) at ``when``, nearest first.

        ``box_km`` reads the study's "within 20 km²" the other way: a square of ``box_km`` × ``box_km`` centred on
        the call (``area_km2`` is then unused); ``radius_m``, a circle of that radius instead.
        """
        return self.at_many([when], [lat], [lon], area_km2=area_km2, box_km=box_km, radius_m=radius_m).of(0)

    def everywhere(self, when: datetime | pd.Timestamp) -> IdlePositions:
        """Every idle vehicle at ``when``, wherever it is (nearest Charing Cross first)."""
        return self.at(when, *LONDON_CENTRE, area_km2=_ALL_LONDON_KM2)


def shift_hours(vehicles: pd.DataFrame) -> npt.NDArray[np.bool_] | None:
    """(vehicle, local hour) -> on shift, from ``shift`` values like ``07-19``; None if the table has none."""
    if "shift" not in vehicles or vehicles["shift"].isna().all():
        return None
    table = np.ones((len(vehicles), 24), dtype=bool)
    for k, text in enumerate(vehicles["shift"]):
        bounds = shift_bounds(text)
        if bounds is None:
            continue
        a, b = bounds
        hours = (np.arange(24) - a) % 24
        table[k] = hours < ((b - a) % 24 or 24)
    return table


def shift_instance(t_s: FloatArray, start_h: IntArray, length_h: IntArray) -> IntArray:
    """Which shift each time falls in: the London day its shift began, numbered from the epoch (-1: off shift).

    Shifts start at ``start_h`` local time every day and last ``length_h`` hours; a ``19-07`` shift that began on a
    Monday evening is Monday's at 06:00 on Tuesday. Local wall-clock time, so a shift keeps its hours across a clock
    change.
    """
    wall = pd.to_datetime(np.asarray(t_s) * 1e9, utc=True).tz_convert(LONDON_TZ).tz_localize(None)
    hours = np.asarray(wall.asi8, dtype=np.int64) / 3.6e12 - start_h
    on = np.mod(hours, 24.0) < length_h
    return np.where(on, np.floor(hours / 24.0), -1).astype(np.int64)


def shift_bounds(text: object) -> tuple[int, int] | None:
    """A ``shift`` value such as ``07-19`` as its local start and end hours; None where there is none."""
    if not isinstance(text, str) or "-" not in text:
        return None
    a, b = (int(x) for x in text.split("-"))
    return a, b


def shift_began(start_hour: int, when: pd.Timestamp) -> pd.Timestamp:
    """When the shift starting daily at local ``start_hour`` that is under way at ``when`` began.

    Python's datetimes cost a sixth of pandas' here (a call's every bidder asks); the day before is 24 hours before,
    as pandas' arithmetic has it. 01:00, the one local hour that is missing or doubled on the clock-change days,
    keeps pandas' rules. Both ways gave the same instant for every start hour at every 37 minutes of 2016 and every
    61 seconds for 33 hours round both clock changes (525,456 cases, checked when this was written).
    """
    if start_hour != 1:
        # a start on the hour is later than ``when`` exactly when it is later than its whole second
        sec = when.value // 10**9
        local_s = datetime.fromtimestamp(sec, tz=LONDON_TZ)
        began_s = local_s.replace(hour=start_hour, minute=0, second=0, microsecond=0)
        if began_s > local_s:
            began_s = datetime.fromtimestamp(sec - 86400, tz=LONDON_TZ).replace(
                hour=start_hour, minute=0, second=0, microsecond=0
            )
        return pd.Timestamp(began_s)
    local = when.tz_convert(LONDON_TZ)
    began = local.replace(hour=start_hour, minute=0, second=0, microsecond=0, nanosecond=0)
    if began > local:
        began = (local - pd.Timedelta(days=1)).replace(
            hour=start_hour, minute=0, second=0, microsecond=0, nanosecond=0
        )
    return began
