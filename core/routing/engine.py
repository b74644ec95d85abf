"""Fast time-dependent routing: travel times and routes on a :class:`~core.routing.network.RoadNetwork`.

The engine is a customisable contraction hierarchy (RoutingKit, via ``routingkit-cch``):

- the hierarchy (:class:`RoutingEngine`) depends only on the graph and is built once per network, from the
  contraction order the bundled artefact ships with (or one computed from node coordinates);
- each profile *band* (hours of the week with equal speeds, see :mod:`core.routing.profiles`) gets its own metric, a
  customisation of the hierarchy with that band's arc times in integer milliseconds (about 20 ms and 3 MB each),
  built on first use and kept;
- a many-to-one query pins the candidate vehicles' nodes and answers all their times to one incident in one
  sweep: the hot path of every auction.

Times are seconds (float), including the off-road legs between each point and its snapped node. A departure time
picks the band for the whole journey (journeys are short against an hour). Unreachable or beyond ``limit_s``
is ``inf``. A router serialises its own queries with a lock, so threads may share it.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from typing import Protocol, cast

import numpy as np
import numpy.typing as npt
import routingkit_cch as rk

from core.arrays import FloatArray
from core.clock import hour_of_week
from core.coords import haversine_m, haversine_one_m
from core.errors import ConfigError, NoRouteError
from core.routing.network import RoadNetwork, Snapped
from core.routing.profiles import NetworkProfile, Profile, StraightLineProfile

__all__ = [
    "NetworkRouter",
    "Route",
    "RouteShape",
    "Router",
    "RoutingEngine",
    "StraightLineRouter",
    "contraction_order",
    "points_at",
]

logger = logging.getLogger(__name__)

Departure = datetime | int
"""A departure time (naive = London local time) or an hour-of-week bin."""


@dataclass(frozen=True)
class Route:
    """One journey: its time, its length and its polyline (from the start point to the end point)."""

    travel_time_s: float
    distance_m: float
    lat: FloatArray
    lon: FloatArray
    snap_m: tuple[float, float]
    """Off-road legs at the start and at the end, in metres (included in time and distance)."""
    step_m: FloatArray
    """Straight distance from each point of the polyline to the next (one fewer than the points), in metres."""


@dataclass(frozen=True)
class RouteShape:
    """A route's geometry read at a share of its length (:func:`points_at`), without its polyline built point by point.

    Its *pieces* run from ``start`` through the network's nodes to ``end``: a straight leg where ``arc`` is -1 (off
    the road at either end, or a whole crow-flies route), else along that arc's shape (``net``). Finding where a
    vehicle is along its route costs a search of its few dozen pieces and one arc's vertices; the pieces' corners
    are looked up only for the piece it is on, since many routes are drawn only to learn their length (the idle
    fleet's bound, :meth:`core.study.idle.IdleFleet._drop_out_of_reach`). Both agree with the whole polyline
    to rounding.
    """

    arc: npt.NDArray[np.int64]
    """The arc of each piece, -1 for a straight leg."""
    cum_m: FloatArray
    """Length along the route where each piece starts, then its end: from 0 to the route's length."""
    start: tuple[float, float]
    """The route's first point (lat, lon): the start point, or the start node where the point is on it."""
    end: tuple[float, float]
    """Its last point: the end point, or the end node where the point is on it."""
    first_node: int = -1
    """The node its network part starts at (-1: none)."""
    net: RoadNetwork | None = None

    def _corner(self, i: int) -> tuple[float, float]:
        """Where piece ``i`` starts (``i`` = the number of pieces: the end)."""
        if i == 0:
            return self.start
        if i == len(self.arc) or self.net is None:
            return self.end
        before = int(self.arc[i - 1])
        node = int(self.net.arc_head[before]) if before >= 0 else self.first_node
        return float(self.net.node_lat[node]), float(self.net.node_lon[node])


class Router(Protocol):
    """What every profile's router answers. Sources and targets are :class:`~core.routing.network.Snapped` points."""

    @property
    def profile(self) -> Profile:
        """The profile whose speeds this router drives at."""
        ...

    def many_to_one(
        self, sources: Snapped, target: Snapped, *, depart: Departure, limit_s: float | None = None
    ) -> FloatArray:
        """Travel times from every source to the one target, in seconds."""
        ...

    def one_to_many(
        self, source: Snapped, targets: Snapped, *, depart: Departure, limit_s: float | None = None
    ) -> FloatArray:
        """Travel times from the one source to every target, in seconds."""
        ...

    def one_to_one(self, source: Snapped, target: Snapped, *, depart: Departure) -> float:
        """Travel time from source to target, in seconds."""
        ...

    def many_to_one_each(
        self, sources: Snapped, ptr: npt.NDArray[np.int64], targets: Snapped, departs: npt.NDArray[np.int64]
    ) -> FloatArray:
        """Travel times (s) from each group of sources to its target: :meth:`many_to_one` for every group, to the bit.

        Group ``g`` is ``sources[ptr[g]:ptr[g + 1]]``, to ``targets[g]``, departing in hour of week ``departs[g]``.
        """
        ...

    def route(self, source: Snapped, target: Snapped, *, depart: Departure) -> Route:
        """The fastest route from source to target, with its geometry."""
        ...

    def shape(self, source: Snapped, target: Snapped, *, depart: Departure) -> RouteShape:
        """The fastest route's geometry, to be read at a share of its length."""
        ...

    def shapes(self, sources: Snapped, targets: Snapped, departs: list[Departure]) -> list[RouteShape]:
        """:meth:`shape` from each source to its target, departing at its own time."""
        ...


def contraction_order(net: RoadNetwork) -> npt.NDArray[np.int64]:
    """A nested-dissection contraction order from the node coordinates (about 1.5 s for Greater London)."""
    order = rk.compute_order_inertial(
        net.n_nodes,
        net.arc_tail.tolist(),
        net.arc_head.tolist(),
        net.node_lat.tolist(),
        net.node_lon.tolist(),
    )
    return np.asarray(order, dtype=np.int64)


def _seconds(ms: list[int | None], offroad_s: FloatArray) -> FloatArray:
    """RoutingKit's integer milliseconds (None = unreachable) as seconds plus the off-road legs."""
    times = np.array(ms, dtype=float)
    if None in ms:
        times[np.isnan(times)] = np.inf
    times *= 0.001
    times += offroad_s
    return times


def _cap(times: FloatArray, limit_s: float | None) -> FloatArray:
    if limit_s is not None:
        times[times > limit_s] = np.inf
    return times


class _Band:
    """One metric (shareable between threads) and its arc weights; its slack metric, made on first use."""

    def __init__(self, cch: rk.CCH, weights_ms: npt.NDArray[np.int64]) -> None:
        self.weights_ms = weights_ms
        self.metric = rk.CCHMetric(cch, weights_ms.tolist())
        self.speed_mm_per_ms = float("nan")
        """At least the most millimetres of road any arc has per millisecond of its time (with the slack metric)."""
        self.slack: rk.CCHMetric | None = None
        """Per arc, at most how many mm short of ``speed_mm_per_ms`` times its time its road is (floored)."""


class _Queries:
    """Query objects bound to one metric, for one thread.

    RoutingKit's query objects are "unsendable": usable only on the thread that made them, so each thread gets
    its own (they are small; the metric they read is shared).
    """

    def __init__(self, metric: rk.CCHMetric) -> None:
        self.many_to_one = rk.CCHManyToOne(metric, [0])
        self.one_to_many = rk.CCHOneToMany(metric, [0])
        self.query = rk.CCHQuery(metric)
        self.slack_many_to_one: rk.CCHManyToOne | None = None


class NetworkRouter:
    """Routes on the road network with a :class:`~core.routing.profiles.NetworkProfile` (built by the engine)."""

    def __init__(self, net: RoadNetwork, cch: rk.CCH, profile: NetworkProfile) -> None:
        self.net = net
        self.profile = profile
        self._cch = cch
        self.band_of_hour = profile.band_of_hour
        """Hour of week -> speed band: hours of one band share one metric."""
        self._bands: dict[int, _Band] = {}
        self._lock = threading.Lock()
        self._local = threading.local()

    def arc_weights_ms(self, depart: Departure) -> npt.NDArray[np.int64]:
        """The integer arc times (ms) the router uses at ``depart``: the reference for tests and benchmarks."""
        return self._band(depart).weights_ms

    def prepare(self) -> None:
        """Customise every band now rather than on first use (a worker's warm-up)."""
        for hour in range(len(self.band_of_hour)):
            self._band(hour)

    def _band(self, depart: Departure) -> _Band:
        hour = hour_of_week(depart)
        key = int(self.band_of_hour[hour])
        band = self._bands.get(key)
        if band is None:
            with self._lock:
                band = self._bands.get(key)
                if band is None:
                    started = time.perf_counter()
                    seconds = self.profile.arc_travel_time_s(self.net, hour)
                    ms = np.maximum(1, np.rint(seconds * 1000)).astype(np.int64)
                    band = self._bands[key] = _Band(self._cch, ms)
                    logger.debug(
                        "%s band %d customised in %.0f ms",
                        self.profile.name,
                        key,
                        (time.perf_counter() - started) * 1e3,
                    )
        return band

    def _queries(self, depart: Departure) -> _Queries:
        """The calling thread's queries for ``depart``.

        An int hour of week is looked up directly: the simulation's hot path, one dict lookup instead of a band
        search per query.
        """
        local = self._local.__dict__
        by_hour: dict[int, _Queries] | None = local.get("by_hour")
        if by_hour is None:
            by_hour = local["by_hour"] = {}
        elif type(depart) is int:
            q = by_hour.get(depart)
            if q is not None:
                return q
        band = self._band(depart)
        mine: dict[int, _Queries] = self._local.__dict__.setdefault("queries", {})
        q = mine.get(id(band))
        if q is None:
            q = mine[id(band)] = _Queries(band.metric)
        if type(depart) is int:
            by_hour[depart] = q
        return q

    def _offroad(self, snap_m: FloatArray) -> FloatArray:
        return self.profile.offroad_time_s(snap_m)

    def many_to_one(
        self, sources: Snapped, target: Snapped, *, depart: Departure, limit_s: float | None = None
    ) -> FloatArray:
        """Travel times from every source to ``target`` (its first point), in seconds, in one sweep."""
        q = self._queries(depart).many_to_one
        q.repin_sources(sources.node_idx.tolist())
        ms = q.distances_to(int(target.node_idx[0]))
        return _cap(_seconds(ms, self._offroad(sources.snap_m + target.snap_m[0])), limit_s)

    def one_to_many(
        self, source: Snapped, targets: Snapped, *, depart: Departure, limit_s: float | None = None
    ) -> FloatArray:
        """Travel times from ``source`` (its first point) to every target, in seconds, in one sweep."""
        q = self._queries(depart).one_to_many
        q.repin_targets(targets.node_idx.tolist())
        ms = q.distances_from(int(source.node_idx[0]))
        return _cap(_seconds(ms, self._offroad(targets.snap_m + source.snap_m[0])), limit_s)

    def one_to_one(self, source: Snapped, target: Snapped, *, depart: Departure) -> float:
        """Travel time from ``source`` to ``target`` (first points), in seconds.

        The same arithmetic as :meth:`many_to_one` on scalars: a simulation asks this for every trip, and the
        array wrapping cost more than the query.
        """
        q = self._queries(depart).many_to_one
        q.repin_sources([int(source.node_idx[0])])
        ms = q.distances_to(int(target.node_idx[0]))[0]
        if ms is None:
            return float("inf")
        return ms * 0.001 + self.profile.offroad_time_s(float(source.snap_m[0]) + float(target.snap_m[0]))

    def many_to_one_each(
        self, sources: Snapped, ptr: npt.NDArray[np.int64], targets: Snapped, departs: npt.NDArray[np.int64]
    ) -> FloatArray:
        """:meth:`Router.many_to_one_each`: one sweep a group, and the rest for all groups at once.

        A batch of calls each with its bidders (the study's auction) pays one query a call and no arrays of its own.
        """
        ms: list[int | None] = []
        nodes, target_nodes = sources.node_idx.tolist(), targets.node_idx.tolist()
        bounds = ptr.tolist()
        for g, hour in enumerate(departs.tolist()):
            a, b = bounds[g], bounds[g + 1]
            if a < b:
                q = self._queries(hour).many_to_one
                q.repin_sources(nodes[a:b])
                ms.extend(q.distances_to(target_nodes[g]))
        return _seconds(ms, self._offroad(sources.snap_m + np.repeat(targets.snap_m, np.diff(ptr))))

    def path_ms(
        self, source_nodes: npt.NDArray[np.int64], target_node: int, *, depart: Departure
    ) -> npt.NDArray[np.float64]:
        """The network part of the fastest paths from many nodes to one, in integer milliseconds (NaN: none).

        The sum of the path's arc times, as :meth:`route` adds them, without unpacking the path.
        """
        q = self._queries(depart).many_to_one
        q.repin_sources(source_nodes.tolist())
        return np.array(q.distances_to(target_node), dtype=float)

    def path_length_bound_m(
        self, source_nodes: npt.NDArray[np.int64], target_node: int, ms: FloatArray, *, depart: Departure
    ) -> FloatArray:
        """An upper bound of the road length (m) of every fastest path from many nodes to one, given their ``ms``.

        A path of time ``T`` on arcs of at most ``v`` mm/ms is at most ``v * T`` long, less what its arcs fall
        short of ``v``: at least the least any path there falls short (one sweep on the slack metric). Far tighter
        than ``v * T`` alone where every way out is slow, and it needs no path: whoever only wants to know that a
        route is too short to matter need not unpack it.
        """
        band = self._slack_band(depart)
        queries = self._queries(depart)
        if queries.slack_many_to_one is None:
            queries.slack_many_to_one = rk.CCHManyToOne(cast(rk.CCHMetric, band.slack), [0])
        q = queries.slack_many_to_one
        q.repin_sources(source_nodes.tolist())
        short_mm = np.array(q.distances_to(target_node), dtype=float)
        return np.asarray((band.speed_mm_per_ms * ms - short_mm) / 1000, dtype=float)

    def _slack_band(self, depart: Departure) -> _Band:
        """``depart``'s band with its slack metric (:meth:`path_length_bound_m`)."""
        band = self._band(depart)
        if band.slack is None:
            with self._lock:
                if band.slack is None:
                    road_mm = self.net.arc_polyline_m * 1000
                    speed = float(np.max(road_mm / band.weights_ms)) * (1 + 1e-9)
                    # floored (and a hair less): a path's slack may only be underestimated
                    short = np.floor(speed * band.weights_ms - road_mm - 1e-6)
                    band.speed_mm_per_ms = speed
                    band.slack = rk.CCHMetric(self._cch, np.maximum(short, 0).astype(np.int64).tolist())
        return band

    def path_arcs(self, source: Snapped, target: Snapped, *, depart: Departure) -> npt.NDArray[np.int64]:
        """The arcs of the fastest path between the snapped nodes, in order.

        Raises
        ------
        NoRouteError
            If the target cannot be reached from the source.
        """
        return np.asarray(
            self._arc_path(int(source.node_idx[0]), int(target.node_idx[0]), depart), dtype=np.int64
        )

    def _arc_path(self, s: int, t: int, depart: Departure) -> list[int]:
        """:meth:`path_arcs` from node ``s`` to node ``t``, as RoutingKit lists them."""
        result = self._queries(depart).query.run(s, t)
        found, arcs = result.distance is not None, result.arc_path
        del result  # RoutingKit: a result must be dropped before its query runs again
        if not found:
            msg = f"no route on {self.net.name} from node {self.net.node_id[s]} to node {self.net.node_id[t]}"
            raise NoRouteError(msg)
        return arcs

    def route(self, source: Snapped, target: Snapped, *, depart: Departure) -> Route:
        """The fastest route with its polyline along the road shapes (off-road legs included at both ends)."""
        arcs = self.path_arcs(source, target, depart=depart)
        weights_ms = self.arc_weights_ms(depart)
        snap = (float(source.snap_m[0]), float(target.snap_m[0]))
        lat, lon, step = self._polyline(arcs, source, target)
        return Route(
            travel_time_s=float(weights_ms[arcs].sum() / 1000 + self._offroad(np.array(snap)).sum()),
            distance_m=float(self.net.arc_length_m[arcs].sum() + sum(snap)),
            lat=lat,
            lon=lon,
            snap_m=snap,
            step_m=step,
        )

    def shape(self, source: Snapped, target: Snapped, *, depart: Departure) -> RouteShape:
        """The fastest route's pieces (:class:`RouteShape`), off-road legs included at both ends."""
        return self.shapes(source[0], target[0], [depart])[0]

    def shapes(self, sources: Snapped, targets: Snapped, departs: list[Departure]) -> list[RouteShape]:
        """:meth:`shape` of each pair: one path query a route, the rest for all of them at once.

        Each route's lengths are the cumsum of its pieces, one row of a table of the routes with as many pieces,
        which is that route's own cumsum to the bit (the idle fleet routes thousands a query).
        """
        net = self.net
        pairs = zip(sources.node_idx.tolist(), targets.node_idx.tolist(), departs, strict=True)
        paths = [self._arc_path(s, t, d) for s, t, d in pairs]
        n = np.array([len(p) for p in paths], dtype=np.int64)
        arcs = np.fromiter(itertools.chain.from_iterable(paths), dtype=np.int64, count=int(n.sum()))
        head, tail = (sources.snap_m > 0).astype(np.int64), (targets.snap_m > 0).astype(np.int64)
        size = head + n + tail
        at = np.r_[0, np.cumsum(size)]  # route r's pieces are at[r]:at[r + 1]
        place = np.repeat(at[:-1] + head - (np.cumsum(n) - n), n) + np.arange(len(arcs))
        arc = np.full(int(at[-1]), -1, dtype=np.int64)
        arc[place] = arcs
        piece = np.empty(int(at[-1]))
        piece[place] = net.arc_polyline_m[arcs]
        first = sources.node_idx
        last = np.where(n > 0, net.arc_head[np.r_[arcs, 0][np.cumsum(n) - 1]], first)
        at_first, at_last = (
            _points(net.node_lat[first], net.node_lon[first]),
            _points(net.node_lat[last], net.node_lon[last]),
        )
        # the start point, or the start node where the point is on it; the end point, or the last node
        points = _points(sources.lat, sources.lon)
        starts = [p if h else q for p, q, h in zip(points, at_first, head.tolist(), strict=True)]
        points = _points(targets.lat, targets.lon)
        ends = [p if h else q for p, q, h in zip(points, at_last, tail.tolist(), strict=True)]
        # the off-road legs: start point -> start node, end node -> end point
        for r in np.flatnonzero(head).tolist():
            piece[at[r]] = haversine_one_m(*starts[r], *at_first[r])
        for r in np.flatnonzero(tail).tolist():
            piece[at[r + 1] - 1] = haversine_one_m(*at_last[r], *ends[r])
        cum = np.zeros(int(at[-1]) + len(paths))
        c_at = at[:-1] + np.arange(len(paths))  # route r's lengths: 0, then one after each piece
        for m in np.unique(size).tolist():
            rows = np.flatnonzero(size == m)
            cum[(c_at[rows] + 1)[:, None] + np.arange(m)] = np.cumsum(
                piece[at[rows][:, None] + np.arange(m)], axis=1
            )
        return [
            RouteShape(
                arc[at[r] : at[r + 1]],
                cum[c_at[r] : c_at[r] + size[r] + 1],
                starts[r],
                ends[r],
                int(first[r]),
                net,
            )
            for r in range(len(paths))
        ]

    def _polyline(
        self, arcs: npt.NDArray[np.int64], source: Snapped, target: Snapped
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The polyline and its steps' straight lengths.

        The start point, the start node, then per arc its interior shape vertices and its head node, then the end
        point (the points off the road only where they are).
        """
        net = self.net
        ptr, points_lat, points_lon, points_step = net.arc_points
        first, n = ptr[arcs], ptr[arcs + 1] - ptr[arcs]
        idx = np.repeat(first - (np.cumsum(n) - n), n) + np.arange(int(n.sum()))
        s, t = int(source.node_idx[0]), int(target.node_idx[0])
        # the off-road legs, start point -> start node and end node (the last arc's head) -> end point, in one call
        legs_from = np.array([[source.lat[0], net.node_lat[t]], [source.lon[0], net.node_lon[t]]])
        legs_to = np.array([[net.node_lat[s], target.lat[0]], [net.node_lon[s], target.lon[0]]])
        legs = haversine_m(legs_from[0], legs_from[1], legs_to[0], legs_to[1])
        head, tail = int(source.snap_m[0] > 0), int(target.snap_m[0] > 0)
        lat = np.concatenate([source.lat[:head], net.node_lat[s : s + 1], points_lat[idx], target.lat[:tail]])
        lon = np.concatenate([source.lon[:head], net.node_lon[s : s + 1], points_lon[idx], target.lon[:tail]])
        return lat, lon, np.concatenate([legs[:head], points_step[idx], legs[2 - tail :]])


def _points(lat: FloatArray, lon: FloatArray) -> list[tuple[float, float]]:
    """Points as (lat, lon) tuples of plain floats, as :class:`RouteShape` keeps its ends."""
    return list(zip(lat.tolist(), lon.tolist(), strict=True))


class StraightLineRouter:
    """Crow-flies baseline: great-circle distance × detour factor at a fixed speed (no network, no hour)."""

    def __init__(self, profile: StraightLineProfile) -> None:
        self.profile = profile
        self._mps = profile.speed_kph / 3.6

    def _times(self, a: Snapped, b: Snapped) -> FloatArray:
        return np.asarray(haversine_m(a.lat, a.lon, b.lat, b.lon) * self.profile.detour_factor / self._mps)

    def many_to_one(
        self, sources: Snapped, target: Snapped, *, depart: Departure, limit_s: float | None = None
    ) -> FloatArray:
        """Travel times from every source to ``target``, in seconds."""
        hour_of_week(depart)  # validated like every profile's, though the answer does not depend on it
        return _cap(self._times(sources, target[0]), limit_s)

    def one_to_many(
        self, source: Snapped, targets: Snapped, *, depart: Departure, limit_s: float | None = None
    ) -> FloatArray:
        """Travel times from ``source`` to every target, in seconds."""
        hour_of_week(depart)
        return _cap(self._times(source[0], targets), limit_s)

    def one_to_one(self, source: Snapped, target: Snapped, *, depart: Departure) -> float:
        """Travel time from ``source`` to ``target``, in seconds."""
        return float(self.many_to_one(source[0], target, depart=depart)[0])

    def many_to_one_each(
        self, sources: Snapped, ptr: npt.NDArray[np.int64], targets: Snapped, departs: npt.NDArray[np.int64]
    ) -> FloatArray:
        """:meth:`Router.many_to_one_each` (no time of day)."""
        n = np.diff(ptr)
        return self._times(sources, targets[np.repeat(np.arange(len(n)), n)])

    def route(self, source: Snapped, target: Snapped, *, depart: Departure) -> Route:
        """The straight segment; its distance already includes the detour factor."""
        t = self.one_to_one(source, target, depart=depart)
        return Route(
            travel_time_s=t,
            distance_m=t * self._mps,
            lat=np.array([source.lat[0], target.lat[0]]),
            lon=np.array([source.lon[0], target.lon[0]]),
            snap_m=(0.0, 0.0),
            step_m=haversine_m(source.lat[:1], source.lon[:1], target.lat[:1], target.lon[:1]),
        )

    def shapes(self, sources: Snapped, targets: Snapped, departs: list[Departure]) -> list[RouteShape]:
        """:meth:`shape` of each pair."""
        return [self.shape(sources[k], targets[k], depart=d) for k, d in enumerate(departs)]

    def shape(self, source: Snapped, target: Snapped, *, depart: Departure) -> RouteShape:
        """The straight segment as one leg."""
        route = self.route(source, target, depart=depart)
        start, end = ((float(route.lat[k]), float(route.lon[k])) for k in (0, -1))
        return RouteShape(np.array([-1]), np.concatenate([[0.0], route.step_m]), start, end)


class RoutingEngine:
    """The contraction hierarchy of one network and a router per profile, all prepared once and kept warm.

    Routers are asked for by :data:`~core.routing.profiles.Profile`, or by name or path when the engine was
    given ``read_profile``
    (routing reads no files: :func:`core.io.engine.open_engine` builds an engine that reads bundled and JSON profiles).

    >>> from core.io import load_london, read_profile
    >>> engine = RoutingEngine(load_london(), read_profile=read_profile)
    >>> router = engine.router("blue-light")
    >>> pts = engine.snap([51.5007, 51.5155], [-0.1246, -0.0922])  # Westminster Bridge, Bank
    >>> 200 < router.one_to_one(pts[0], pts[1], depart=8) < 900
    True
    """

    def __init__(
        self,
        net: RoadNetwork,
        *,
        max_snap_m: float = 1500.0,
        read_profile: Callable[[str], Profile] | None = None,
    ) -> None:
        started = time.perf_counter()
        self.net = net
        self.max_snap_m = max_snap_m
        self._read_profile = read_profile
        order = net.cch_order if net.cch_order is not None else contraction_order(net)
        self.cch = rk.CCH(order.tolist(), net.arc_tail.tolist(), net.arc_head.tolist(), False)
        self._routers: dict[str, Router] = {}
        self._lock = threading.Lock()
        logger.info("contraction hierarchy of %s built in %.2f s", net.name, time.perf_counter() - started)

    def snap(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> Snapped:
        """Snap points to this network within the engine's ``max_snap_m``.

        See :meth:`core.routing.network.RoadNetwork.snap`.
        """
        return self.net.snap(lat, lon, max_snap_m=self.max_snap_m)

    def _profile(self, name_or_path: str) -> Profile:
        if self._read_profile is None:
            msg = (
                f"profile {name_or_path!r}: this engine reads no profile files; pass a Profile, or build the "
                "engine with core.io.engine.open_engine"
            )
            raise ConfigError(msg)
        return self._read_profile(name_or_path)

    def router(self, profile: str | Profile, *, keep: bool = True) -> Router:
        """The router for a profile: a bundled name, a JSON path, or a :data:`~core.routing.profiles.Profile` object.

        Routers are kept for the engine's life (each prepared band costs about 3 MB); ``keep=False`` builds one
        that is not, for short-lived profiles such as a calibration's trial speeds.
        """
        key = profile if isinstance(profile, str) else f"{profile.name}@{id(profile)}"
        with self._lock:
            if key in self._routers:
                return self._routers[key]
            prof = self._profile(profile) if isinstance(profile, str) else profile
            router: Router = (
                NetworkRouter(self.net, self.cch, prof)
                if isinstance(prof, NetworkProfile)
                else StraightLineRouter(prof)
            )
            if keep:
                self._routers[key] = router
            return router


def _last_at_most(
    values: FloatArray, start: npt.NDArray[np.int64], n: npt.NDArray[np.int64], x: FloatArray
) -> npt.NDArray[np.int64]:
    """For each ``k``, the last ``i`` with ``values[start[k] + i] <= x[k]`` among its ``n[k]`` values (-1: none).

    ``searchsorted(..., side="right") - 1`` of every segment at once, by bisection (exact comparisons).
    """
    lo, hi = np.zeros(len(x), dtype=np.int64), n.astype(np.int64)
    while True:
        active = lo < hi
        if not active.any():
            return lo - 1
        mid = (lo + hi) // 2
        at = np.where(active, start + mid, 0)
        go = values[at] <= x
        lo = np.where(active & go, mid + 1, lo)
        hi = np.where(active & ~go, mid, hi)


def points_at(shapes: list[RouteShape], frac: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The point at share ``frac[k]`` (0-1) of the length of route ``shapes[k]`` (its end if it has none), all at once.

    The piece by bisection of its route's lengths, then a straight leg's share, or the point along the arc's walk
    as ``np.interp`` of it would have it, to the bit (its ends, else the slope from the knot before): the idle fleet
    places tens of thousands of vehicles a query, and a point at a time cost more than its route.
    """
    m = len(shapes)
    lat, lon = np.empty(m), np.empty(m)
    if not m:
        return lat, lon
    index: dict[int, int] = {}  # each route's arrays joined once, however many points are on it
    which = np.array([index.setdefault(id(s), len(index)) for s in shapes], dtype=np.int64)
    routes = list({id(s): s for s in shapes}.values())
    n_cum = np.array([len(s.cum_m) for s in routes], dtype=np.int64)
    cum = np.concatenate([s.cum_m for s in routes])
    arc = np.concatenate([s.arc for s in routes])
    c0 = np.r_[0, np.cumsum(n_cum)[:-1]]
    a0 = (c0 - np.arange(len(routes)))[which]  # each route has one arc fewer than lengths
    c0, n_cum = c0[which], n_cum[which]
    total = cum[c0 + n_cum - 1]
    ends = np.array([s.end for s in routes]).reshape(-1, 2)[which]
    lat[:], lon[:] = ends[:, 0], ends[:, 1]  # a route of no length: its end
    some = np.flatnonzero(total > 0)
    d = frac[some] * total[some]
    n_arcs = n_cum[some] - 1
    j = np.minimum(_last_at_most(cum, c0[some], n_cum[some], d), n_arcs - 1)
    a = arc[a0[some] + j]
    into = d - cum[c0[some] + j]
    leg = np.flatnonzero(a < 0)
    if len(leg):  # a straight piece: between its two corners
        r, jl = some[leg], j[leg]
        piece = cum[c0[r] + jl + 1] - cum[c0[r] + jl]
        f = np.where(piece > 0, into[leg] / np.where(piece > 0, piece, 1.0), 1.0)
        (lat0, lon0), (lat1, lon1) = (_corners(shapes, r, jl + e) for e in (0, 1))
        lat[r], lon[r] = lat0 + f * (lat1 - lat0), lon0 + f * (lon1 - lon0)
    on = np.flatnonzero(a >= 0)
    if len(on):  # along an arc's walk, as np.interp reads it
        net = shapes[int(some[on[0]])].net
        assert net is not None  # (an arc piece belongs to a network route)
        ptr, w_lat, w_lon, w_cum = net.arc_walk
        r, x, lo = some[on], into[on], ptr[a[on]]
        n = ptr[a[on] + 1] - lo
        k = _last_at_most(w_cum, lo, n, x)
        last = lo + n - 1
        for out, fp in ((lat, w_lat), (lon, w_lon)):
            value = np.where(k < 0, fp[lo], fp[last])  # before the first knot, or at or after the last
            inside = np.flatnonzero((k >= 0) & (k < n - 1))
            at = lo[inside] + k[inside]  # (the last knot at most x: the next one is beyond it, never at it)
            slope = (fp[at + 1] - fp[at]) / (w_cum[at + 1] - w_cum[at])
            value[inside] = slope * (x[inside] - w_cum[at]) + fp[at]
            out[r] = value
    return lat, lon


def _corners(
    shapes: list[RouteShape], r: npt.NDArray[np.int64], i: npt.NDArray[np.int64]
) -> tuple[FloatArray, FloatArray]:
    """Where piece ``i[k]`` of route ``shapes[r[k]]`` starts, for all ``k`` (few: the straight legs)."""
    corners = [shapes[rk]._corner(ik) for rk, ik in zip(r.tolist(), i.tolist(), strict=True)]
    at = np.array(corners, dtype=float).reshape(-1, 2)
    return at[:, 0], at[:, 1]
