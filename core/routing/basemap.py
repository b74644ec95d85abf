"""A light vector basemap from the bundled road network, for maps without tiles (offline, or tiles unreachable).

Motorways, A and B roads (:data:`BASEMAP_CLASSES`) are joined into chains between junctions and simplified
(Douglas-Peucker, :data:`TOLERANCE_M`): about 19,000 road arcs become a few thousand lines, well under 2 MB of
GeoJSON (a few tens of kB compressed). Each road feature is one class's ``MultiLineString``; the tidal Thames, when
given, is a polygon feature of its own (``layer: "river"``; traced from the borough boundaries, see
``scripts/build_thames.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from core.coords import METRES_PER_DEGREE
from core.routing.network import ROAD_CLASSES, RoadNetwork

__all__ = ["BASEMAP_CLASSES", "TOLERANCE_M", "basemap_geojson", "road_chains", "simplify"]

BASEMAP_CLASSES = ("motorway", "a_road", "b_road")
"""The road classes the basemap draws."""
TOLERANCE_M = 15.0
"""Largest distance a simplified line strays from the road, metres."""


def simplify(
    lat: npt.NDArray[np.float64], lon: npt.NDArray[np.float64], tolerance_m: float
) -> npt.NDArray[np.bool_]:
    """Which points of a polyline Douglas-Peucker keeps at ``tolerance_m`` (the ends always)."""
    n = len(lat)
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    if n < 3:
        return keep
    x = (lon - lon[0]) * METRES_PER_DEGREE * np.cos(np.radians(lat[0]))
    y = (lat - lat[0]) * METRES_PER_DEGREE
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        dx, dy = x[b] - x[a], y[b] - y[a]
        norm = float(np.hypot(dx, dy))
        px, py = x[a + 1 : b] - x[a], y[a + 1 : b] - y[a]
        d = np.abs(dx * py - dy * px) / norm if norm > 0 else np.hypot(px, py)
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            keep[a + 1 + k] = True
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return keep


def road_chains(net: RoadNetwork, road_class: str) -> list[npt.NDArray[np.float64]]:
    """The roads of one class as polylines (``(n, 2)`` arrays of lat, lon) joined through nodes of degree 2.

    Two-way roads are two arcs; each road is drawn once.
    """
    code = ROAD_CLASSES.index(road_class)
    arcs = np.flatnonzero(net.arc_class == code)
    tail, head = net.arc_tail[arcs], net.arc_head[arcs]
    _, first = np.unique(np.c_[np.minimum(tail, head), np.maximum(tail, head)], axis=0, return_index=True)
    arcs, tail, head = arcs[first], tail[first], head[first]
    ptr, lat, lon, _ = net.arc_points
    out_of: dict[int, list[int]] = {}
    for k, (u, v) in enumerate(zip(tail.tolist(), head.tolist(), strict=True)):
        out_of.setdefault(u, []).append(k)
        out_of.setdefault(v, []).append(k)
    used = np.zeros(len(arcs), dtype=bool)

    def points(k: int, forward: bool) -> npt.NDArray[np.float64]:
        a = int(arcs[k])
        body = np.c_[lat[ptr[a] : ptr[a + 1]], lon[ptr[a] : ptr[a + 1]]]
        start = np.array([[net.node_lat[tail[k]], net.node_lon[tail[k]]]])
        pts = np.vstack([start, body])
        return pts if forward else pts[::-1]

    def walk(k: int, node: int) -> npt.NDArray[np.float64]:
        """The chain from ``node`` along arc ``k`` onwards while the far end has degree 2."""
        parts: list[npt.NDArray[np.float64]] = []
        while True:
            used[k] = True
            forward = int(tail[k]) == node
            parts.append(points(k, forward) if not parts else points(k, forward)[1:])
            node = int(head[k]) if forward else int(tail[k])
            nxt = [j for j in out_of[node] if not used[j]]
            if len(out_of[node]) != 2 or not nxt:
                return np.vstack(parts)
            k = nxt[0]

    chains = []
    ends = [n for n, ks in out_of.items() if len(ks) != 2]
    for node in ends + list(out_of):  # from every end first, then what is left (loops)
        for k in out_of[node]:
            if not used[k]:
                chains.append(walk(k, node))
    return chains


def basemap_geojson(
    net: RoadNetwork, *, river: dict[str, Any] | None = None, tolerance_m: float = TOLERANCE_M
) -> dict[str, Any]:
    """A FeatureCollection: ``river`` (a GeoJSON geometry) first, then one ``MultiLineString`` per road class.

    Roads carry ``layer: "road"`` and ``road_class``; coordinates have 5 decimals (1 m).
    """
    features: list[dict[str, Any]] = []
    if river is not None:
        features.append(
            {"type": "Feature", "properties": {"layer": "river", "name": "River Thames"}, "geometry": river}
        )
    for road_class in BASEMAP_CLASSES:
        lines = []
        for chain in road_chains(net, road_class):
            kept = chain[simplify(chain[:, 0], chain[:, 1], tolerance_m)]
            lines.append([[round(float(lo), 5), round(float(la), 5)] for la, lo in kept])
        features.append(
            {
                "type": "Feature",
                "properties": {"layer": "road", "road_class": road_class},
                "geometry": {"type": "MultiLineString", "coordinates": lines},
            }
        )
    return {"type": "FeatureCollection", "features": features}
