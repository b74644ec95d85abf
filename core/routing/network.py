"""The road network in canonical form, how raw loader output becomes it, and snapping points onto it.

Representation
--------------
A :class:`RoadNetwork` is a directed graph held in flat numpy arrays (no Python object per node or arc):

- nodes ``0 … n-1`` with WGS84 ``node_lat``/``node_lon`` and British National Grid ``node_x_m``/``node_y_m``;
  ``node_id`` keeps each node's identifier in the source data;
- arcs ``0 … m-1`` from ``arc_tail`` to ``arc_head`` with ``arc_length_m``, a road class code ``arc_class``
  (an index into :data:`ROAD_CLASSES`) and the speed limit ``arc_maxspeed_kph``;
- each arc's interior shape vertices in travel order: ``shape_lat[shape_ptr[a]:shape_ptr[a + 1]]`` (likewise
  ``shape_lon``), so a route's polyline is its nodes interleaved with these slices.

:func:`build_network` turns a loader's :class:`RawNetwork` into this form once, at the boundary:

1. self-loops (``u == v``) and segments of zero length are dropped;
2. every edge that is not one-way becomes two arcs (the reverse with its shape reversed);
3. parallel arcs (same tail and head) keep only the fastest at the speed limit. This matters: a scipy sparse
   matrix built from duplicate ``(u, v)`` pairs *sums* their weights, and a router would then disagree with any
   reference implementation;
4. only the largest strongly connected component is kept, so every node can reach every other.

What each step dropped is recorded in the network's :class:`BuildReport`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_array
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from core.arrays import FloatArray, IntArray
from core.coords import EARTH_RADIUS_M, haversine_m, on_distinct_points
from core.errors import DataError, OutsideNetworkError

__all__ = ["ROAD_CLASSES", "BuildReport", "RawNetwork", "RoadNetwork", "Snapped", "build_network"]

logger = logging.getLogger(__name__)

ROAD_CLASSES: tuple[str, ...] = ("motorway", "a_road", "b_road", "minor")
"""Road classes, in code order: ``arc_class == 1`` means ``"a_road"``. Profiles give one speed per class."""


@dataclass(frozen=True, eq=False)
class RawNetwork:
    """A network as a loader read it: nodes and undirected-or-one-way edges, not yet cleaned.

    ``edge_u``/``edge_v`` are positions in the node arrays (not source ids). Interior shape vertices of edge
    ``e`` in ``u -> v`` order are ``shape_lat[shape_ptr[e]:shape_ptr[e + 1]]``.
    """

    source: str
    node_id: IntArray
    node_lat: FloatArray
    node_lon: FloatArray
    edge_u: IntArray
    edge_v: IntArray
    edge_length_m: FloatArray
    edge_class: npt.NDArray[np.uint8]
    edge_maxspeed_kph: FloatArray
    edge_oneway: npt.NDArray[np.bool_]
    shape_ptr: IntArray
    shape_lat: FloatArray
    shape_lon: FloatArray


@dataclass(frozen=True)
class BuildReport:
    """What :func:`build_network` kept and dropped, for the user to check an import."""

    source: str
    nodes_in: int
    edges_in: int
    self_loops: int
    zero_length: int
    parallel_arcs: int
    nodes_outside_scc: int
    arcs_outside_scc: int
    nodes: int
    arcs: int

    def summary(self) -> str:
        """One paragraph for logs and the CLI."""
        return (
            f"{self.source}: {self.nodes_in:,} nodes and {self.edges_in:,} edges read; dropped "
            f"{self.self_loops:,} self-loops, {self.zero_length:,} zero-length edges, {self.parallel_arcs:,} "
            f"slower parallel arcs, and {self.nodes_outside_scc:,} nodes / {self.arcs_outside_scc:,} arcs outside "
            f"the largest strongly connected component; kept {self.nodes:,} nodes and {self.arcs:,} arcs."
        )


_PARALLEL_QUERY = 100_000
"""Points from which a nearest-node query uses every core (the same answers; below it threads cost more)."""


@dataclass(frozen=True)
class Snapped:
    """Points snapped to their nearest network node.

    ``lat``/``lon`` are the points as given; ``node_idx`` the nearest node; ``snap_m`` the straight distance
    from the point to that node (the off-road leg a router costs separately).
    """

    lat: FloatArray
    lon: FloatArray
    node_idx: IntArray
    snap_m: FloatArray

    def __len__(self) -> int:
        return len(self.node_idx)

    def __getitem__(self, key: int | slice | npt.NDArray[np.int64] | npt.NDArray[np.bool_]) -> Snapped:
        """A subset, still a :class:`Snapped` (an int gives a one-point one)."""
        if isinstance(key, int | np.integer):  # a one-point slice: views, no copy (the simulation's hot path)
            k = range(len(self.node_idx))[key]  # out of range: IndexError, which ends ``a, b = snapped``
            one = slice(k, k + 1)
            return Snapped(self.lat[one], self.lon[one], self.node_idx[one], self.snap_m[one])
        return Snapped(self.lat[key], self.lon[key], self.node_idx[key], self.snap_m[key])


@dataclass(frozen=True, eq=False)
class RoadNetwork:
    """A directed road network in canonical form (see the module docstring for the representation)."""

    name: str
    node_id: IntArray
    node_lat: FloatArray
    node_lon: FloatArray
    arc_tail: IntArray
    arc_head: IntArray
    arc_length_m: FloatArray
    arc_class: npt.NDArray[np.uint8]
    arc_maxspeed_kph: FloatArray
    shape_ptr: IntArray
    shape_lat: FloatArray
    shape_lon: FloatArray
    report: BuildReport
    cch_order: IntArray | None = field(default=None)
    """A precomputed contraction order for this exact graph (the bundled artefact ships one), or None."""

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.node_lat)

    @property
    def n_arcs(self) -> int:
        """Number of directed arcs."""
        return len(self.arc_tail)

    @cached_property
    def arc_points(self) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
        """(ptr, lat, lon, step_m): each arc's points after its tail, its interior shape vertices then its head node.

        Arc ``a``'s are ``lat[ptr[a]:ptr[a + 1]]``, so a route's polyline is one gather of its arcs' ranges, not a
        dozen small NumPy steps (a replay and an evaluation draw thousands of routes). ``step_m`` is each point's
        straight distance from the one before it along its arc (the tail node before the first), so a polyline's
        steps are a gather too.
        """
        n_shape = self.shape_ptr[1:] - self.shape_ptr[:-1]
        block = n_shape + 1
        ptr = np.concatenate([[0], np.cumsum(block)]).astype(np.int64)
        is_head = np.zeros(int(ptr[-1]), dtype=bool)
        is_head[ptr[1:] - 1] = True
        shape_idx = np.repeat(self.shape_ptr[:-1], n_shape) + (
            np.arange(int(n_shape.sum())) - np.repeat(np.cumsum(n_shape) - n_shape, n_shape)
        )
        lat, lon = np.empty(len(is_head)), np.empty(len(is_head))
        lat[is_head], lon[is_head] = self.node_lat[self.arc_head], self.node_lon[self.arc_head]
        lat[~is_head], lon[~is_head] = self.shape_lat[shape_idx], self.shape_lon[shape_idx]
        prev_lat, prev_lon = np.roll(lat, 1), np.roll(lon, 1)
        prev_lat[ptr[:-1]], prev_lon[ptr[:-1]] = self.node_lat[self.arc_tail], self.node_lon[self.arc_tail]
        return ptr, lat, lon, haversine_m(prev_lat, prev_lon, lat, lon)

    @cached_property
    def arc_walk(self) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
        """(ptr, lat, lon, cum_m): each arc's points from its tail to its head, and the length along it at each.

        Arc ``a``'s are ``lat[ptr[a]:ptr[a + 1]]``, ``cum_m`` from 0 there: the arrays a point along one arc is
        interpolated in, ready rather than joined for every point (the idle fleet reads tens of thousands). Each
        arc's lengths are its :attr:`arc_points` steps summed one after the other, as a cumsum of that arc's steps
        would have them, to the bit.
        """
        ptr, p_lat, p_lon, step = self.arc_points
        n = ptr[1:] - ptr[:-1]
        w_ptr = np.concatenate([[0], np.cumsum(n + 1)]).astype(np.int64)
        lat, lon, cum = np.empty(int(w_ptr[-1])), np.empty(int(w_ptr[-1])), np.zeros(int(w_ptr[-1]))
        lat[w_ptr[:-1]], lon[w_ptr[:-1]] = self.node_lat[self.arc_tail], self.node_lon[self.arc_tail]
        for k in range(int(n.max()) if len(n) else 0):  # the k-th point of every arc that has one, at once
            has = np.flatnonzero(n > k)
            at = w_ptr[has] + k + 1
            lat[at], lon[at] = p_lat[ptr[has] + k], p_lon[ptr[has] + k]
            cum[at] = cum[at - 1] + step[ptr[has] + k]
        return w_ptr, lat, lon, cum

    @cached_property
    def arc_polyline_m(self) -> FloatArray:
        """Each arc's length along its shape: the sum of its :attr:`arc_points` steps."""
        ptr, _, _, step = self.arc_points
        return np.add.reduceat(step, ptr[:-1]) if len(step) else np.zeros(0)

    @cached_property
    def node_is_junction(self) -> npt.NDArray[np.bool_]:
        """Whether each node joins three or more neighbouring nodes (a junction, not a bend or a dead end)."""
        pairs = np.unique(np.sort(np.c_[self.arc_tail, self.arc_head], axis=1), axis=0)
        degree = np.bincount(pairs.ravel(), minlength=self.n_nodes)
        return np.asarray(degree >= 3)

    @cached_property
    def _origin(self) -> tuple[float, float, float]:
        lat0 = float(np.mean(self.node_lat))
        return lat0, float(np.mean(self.node_lon)), float(EARTH_RADIUS_M * np.cos(np.radians(lat0)))

    def project_m(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Points on a local plane around the network (equirectangular, metres), shape ``(n, 2)``.

        Snapping runs on every call of an auction, and pyproj's per-call overhead (about 0.1 ms) was larger than
        the routing query itself; this plane costs microseconds, and its scale error is under 0.5% within 50 km
        of the network's centre: negligible for snap distances.
        """
        lat0, lon0, r_cos = self._origin
        lat_a = np.atleast_1d(np.asarray(lat, dtype=float))
        xy = np.empty((len(lat_a), 2))
        xy[:, 0] = np.atleast_1d(np.asarray(lon, dtype=float)) - lon0
        xy[:, 0] *= np.pi / 180 * r_cos
        xy[:, 1] = (lat_a - lat0) * (np.pi / 180 * EARTH_RADIUS_M)
        return xy

    @cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.project_m(self.node_lat, self.node_lon))

    def nodes_within_m(self, lat: float, lon: float, radius_m: float) -> IntArray:
        """Nodes within ``radius_m`` metres (straight distance) of a point, in no particular order."""
        return np.asarray(self._tree.query_ball_point(self.project_m(lat, lon)[0], radius_m), dtype=np.int64)

    def _nearest(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], IntArray]:
        """Each point's distance to its nearest node and that node, one query per distinct point."""
        dist, idx = on_distinct_points(self._nearest_each, lat, lon)
        return dist, idx

    def _nearest_each(self, lat: FloatArray, lon: FloatArray) -> tuple[FloatArray, IntArray]:
        xy = self.project_m(lat, lon)
        workers = -1 if len(xy) >= _PARALLEL_QUERY else 1  # a data set's points at once: every core
        if np.isfinite(xy.sum()):  # the usual case, without the masking (a NaN or inf makes the sum one)
            dist, idx = self._tree.query(xy, workers=workers)
            return dist, idx.astype(np.int64, copy=False)
        ok = np.isfinite(xy).all(axis=1)
        dist, idx = np.full(len(xy), np.inf), np.zeros(len(xy), dtype=np.int64)
        if ok.any():
            dist[ok], idx[ok] = self._tree.query(xy[ok], workers=workers)
        return dist, idx

    def nearest_nodes(
        self, lat: npt.ArrayLike, lon: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.float64], IntArray]:
        """Each point's straight distance to its nearest node (m; inf for NaN coordinates) and that node.

        The same answer as :meth:`snap` point by point, for many points in one KD-tree query.
        """
        return self._nearest(lat, lon)

    def distance_to_network_m(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Straight distance from each point to its nearest node, in metres (NaN coordinates give inf)."""
        return self._nearest(lat, lon)[0]

    def on_road(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> Snapped:
        """Vehicles' positions as their nearest nodes, with no off-road leg and no distance limit.

        A vehicle is on a road; an estimated position (a straight-line interpolation, a recorded point) is only
        near it, so the point moves to the node instead of being costed as a walk to it.
        """
        idx = self._nearest(lat, lon)[1]
        return Snapped(self.node_lat[idx], self.node_lon[idx], idx, np.zeros(len(idx)))

    def snap(self, lat: npt.ArrayLike, lon: npt.ArrayLike, *, max_snap_m: float) -> Snapped:
        """Snap points to their nearest node (a KD-tree on :meth:`project_m` coordinates).

        Parameters
        ----------
        lat, lon
            WGS84 degrees, scalars or arrays of equal length.
        max_snap_m
            Largest acceptable distance from a point to its node, in metres.

        Raises
        ------
        OutsideNetworkError
            For the first point farther than ``max_snap_m`` from every node; its ``index`` says which.
        """
        lat_a = np.atleast_1d(np.asarray(lat, dtype=float))
        lon_a = np.atleast_1d(np.asarray(lon, dtype=float))
        if lat_a.shape != lon_a.shape:
            msg = f"lat and lon differ in length: {lat_a.shape} vs {lon_a.shape}"
            raise DataError(msg)
        dist, idx = self._nearest(lat_a, lon_a)
        far = np.flatnonzero(~(dist <= max_snap_m))
        if far.size:
            i = int(far[0])
            msg = (
                f"point {i} ({lat_a[i]:.6f}, {lon_a[i]:.6f}) is {dist[i] / 1000:.1f} km from the nearest road "
                f"of {self.name} (the limit is {max_snap_m / 1000:.1f} km)"
            )
            raise OutsideNetworkError(msg, index=i, distance_m=float(dist[i]))
        return Snapped(lat_a, lon_a, idx, dist)


def build_network(raw: RawNetwork, *, name: str | None = None) -> RoadNetwork:
    """Clean a loader's output into a :class:`RoadNetwork` (steps in the module docstring).

    Raises
    ------
    DataError
        If an edge names a node position that does not exist, or nothing is left after cleaning.
    """
    n = len(raw.node_lat)
    bad = np.flatnonzero((raw.edge_u < 0) | (raw.edge_u >= n) | (raw.edge_v < 0) | (raw.edge_v >= n))
    if bad.size:
        msg = f"{raw.source}: edge {int(bad[0])} refers to a node that does not exist"
        raise DataError(msg)

    self_loop = raw.edge_u == raw.edge_v
    zero = ~self_loop & ~(raw.edge_length_m > 0)
    edges = np.flatnonzero(~self_loop & ~zero)

    # 2. arcs: every kept edge forwards, two-way edges backwards too
    back = edges[~raw.edge_oneway[edges]]
    arc_edge = np.concatenate([edges, back])
    arc_rev = np.concatenate([np.zeros(len(edges), bool), np.ones(len(back), bool)])
    tail = np.where(arc_rev, raw.edge_v[arc_edge], raw.edge_u[arc_edge])
    head = np.where(arc_rev, raw.edge_u[arc_edge], raw.edge_v[arc_edge])

    # 3. parallel arcs: keep the fastest at the speed limit per (tail, head)
    freeflow_s = raw.edge_length_m[arc_edge] / raw.edge_maxspeed_kph[arc_edge]
    key = tail.astype(np.int64) * n + head
    order = np.lexsort((freeflow_s, key))
    first = np.ones(len(order), bool)
    first[1:] = key[order][1:] != key[order][:-1]
    keep = np.sort(order[first])
    parallel = len(arc_edge) - len(keep)
    arc_edge, arc_rev, tail, head = arc_edge[keep], arc_rev[keep], tail[keep], head[keep]

    # 4. the largest strongly connected component
    graph = csr_array((np.ones(len(tail)), (tail, head)), shape=(n, n))
    _, label = connected_components(graph, directed=True, connection="strong")
    if len(label) == 0 or len(tail) == 0:
        msg = f"{raw.source}: no edges are left after dropping self-loops and zero-length edges"
        raise DataError(msg)
    biggest = np.bincount(label).argmax()
    node_keep = label == biggest
    arc_keep = node_keep[tail] & node_keep[head]
    new_index = np.cumsum(node_keep) - 1
    arc_edge, arc_rev = arc_edge[arc_keep], arc_rev[arc_keep]
    tail, head = new_index[tail[arc_keep]], new_index[head[arc_keep]]

    shape_ptr, shape_idx = _arc_shapes(raw.shape_ptr, arc_edge, arc_rev)
    report = BuildReport(
        source=raw.source,
        nodes_in=n,
        edges_in=len(raw.edge_u),
        self_loops=int(self_loop.sum()),
        zero_length=int(zero.sum()),
        parallel_arcs=parallel,
        nodes_outside_scc=int(n - node_keep.sum()),
        arcs_outside_scc=int((~arc_keep).sum()),
        nodes=int(node_keep.sum()),
        arcs=len(tail),
    )
    logger.info(report.summary())
    return RoadNetwork(
        name=name or raw.source,
        node_id=raw.node_id[node_keep],
        node_lat=raw.node_lat[node_keep],
        node_lon=raw.node_lon[node_keep],
        arc_tail=tail.astype(np.int64),
        arc_head=head.astype(np.int64),
        arc_length_m=raw.edge_length_m[arc_edge],
        arc_class=raw.edge_class[arc_edge],
        arc_maxspeed_kph=raw.edge_maxspeed_kph[arc_edge],
        shape_ptr=shape_ptr,
        shape_lat=raw.shape_lat[shape_idx],
        shape_lon=raw.shape_lon[shape_idx],
        report=report,
    )


def _arc_shapes(
    edge_ptr: IntArray, arc_edge: IntArray, arc_rev: npt.NDArray[np.bool_]
) -> tuple[IntArray, IntArray]:
    """Per-arc shape pointers and the edge-shape vertex index of each arc's vertices, reversed arcs reversed."""
    start, stop = edge_ptr[arc_edge], edge_ptr[arc_edge + 1]
    lens = stop - start
    ptr = np.zeros(len(arc_edge) + 1, dtype=np.int64)
    np.cumsum(lens, out=ptr[1:])
    within = np.arange(ptr[-1]) - np.repeat(ptr[:-1], lens)
    idx = np.where(
        np.repeat(arc_rev, lens), np.repeat(stop - 1, lens) - within, np.repeat(start, lens) + within
    )
    return ptr, idx.astype(np.int64)
