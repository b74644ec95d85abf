"""The offline basemap: every motorway, A and B road drawn once, simplified within its tolerance, and small."""

from __future__ import annotations

import json

import numpy as np

from core.coords import haversine_m
from core.io.geography import thames_outline
from core.routing.basemap import BASEMAP_CLASSES, basemap_geojson, road_chains, simplify
from core.routing.network import ROAD_CLASSES, RoadNetwork


def test_simplify_keeps_the_ends_and_corners_and_drops_wiggles_within_tolerance() -> None:
    lon = np.linspace(-0.1, -0.09, 50)
    lat = 51.5 + np.where(np.arange(50) % 2, 3e-5, 0.0)  # about 3 m of zigzag
    assert simplify(lat, lon, 15.0).sum() == 2
    corner_lat = np.r_[np.full(10, 51.5), np.linspace(51.5, 51.51, 10)[1:]]
    corner_lon = np.r_[np.linspace(-0.1, -0.09, 10), np.full(9, -0.09)]
    kept = np.flatnonzero(simplify(corner_lat, corner_lon, 15.0))
    assert list(kept) == [0, 9, 18]


def _length_m(points: np.ndarray) -> float:
    return float(haversine_m(points[:-1, 0], points[:-1, 1], points[1:, 0], points[1:, 1]).sum())


def test_chains_draw_each_road_once(london: RoadNetwork) -> None:
    """The motorways' chains are as long as their roads, each counted once whichever way its arcs run."""
    arcs = london.arc_class == ROAD_CLASSES.index("motorway")
    pairs = np.unique(np.sort(np.c_[london.arc_tail[arcs], london.arc_head[arcs]], axis=1), axis=0)
    roads_m = 0.0
    for u, v in pairs:
        a = np.flatnonzero(
            arcs
            & (
                ((london.arc_tail == u) & (london.arc_head == v))
                | ((london.arc_tail == v) & (london.arc_head == u))
            )
        )[0]
        roads_m += float(london.arc_length_m[a])
    chains_m = sum(_length_m(c) for c in road_chains(london, "motorway"))
    assert roads_m > 10_000 and abs(chains_m - roads_m) / roads_m < 0.02, (chains_m, roads_m)


def test_the_basemap_is_small_and_inside_london(london: RoadNetwork) -> None:
    doc = basemap_geojson(london, river=thames_outline())
    river, *roads = doc["features"]
    assert river["properties"]["layer"] == "river" and river["geometry"]["type"] in (
        "Polygon",
        "MultiPolygon",
    )
    assert [f["properties"]["road_class"] for f in roads] == list(BASEMAP_CLASSES)
    assert len(json.dumps(doc, separators=(",", ":"))) < 2_000_000
    points = np.array([p for f in roads for line in f["geometry"]["coordinates"] for p in line])
    assert (points[:, 0] > -0.6).all() and (points[:, 0] < 0.4).all()
    assert (points[:, 1] > 51.2).all() and (points[:, 1] < 51.8).all()
    a_roads = roads[1]["geometry"]["coordinates"]
    assert len(a_roads) > 1000 and all(len(line) >= 2 for line in a_roads)


def _inside(ring: np.ndarray, lon: float, lat: float) -> bool:
    """Even-odd ray casting (a ring of [lon, lat])."""
    x0, y0 = ring[:-1, 0], ring[:-1, 1]
    x1, y1 = ring[1:, 0], ring[1:, 1]
    crosses = ((y0 > lat) != (y1 > lat)) & (lon < x0 + (lat - y0) * (x1 - x0) / (y1 - y0 + 1e-300))
    return bool(crosses.sum() % 2)


def test_the_thames_is_the_river_through_london() -> None:
    """The traced river covers the water under three bridges and a ferry, and none of four places on land."""
    river = thames_outline()
    assert river["type"] == "Polygon"
    outer = np.array(river["coordinates"][0])
    water = {
        "Westminster Bridge": (51.5008, -0.1218),
        "London Bridge": (51.5080, -0.0877),
        "Woolwich ferry": (51.4963, 0.0621),
        "Kew Bridge": (51.4873, -0.2877),
    }
    land = {
        "Trafalgar Square": (51.5080, -0.1281),
        "Greenwich Park": (51.4769, -0.0005),
        "Clapham Common": (51.4614, -0.1474),
        "Richmond Park": (51.4430, -0.2750),
    }
    assert all(_inside(outer, lon, lat) for lat, lon in water.values()), water
    assert not any(_inside(outer, lon, lat) for lat, lon in land.values()), land
