"""Coordinates: WGS84 latitude/longitude in and out, British National Grid (EPSG:27700) inside.

Ambulance data often arrives as easting/northing quantised to a 100 m grid, and snapping needs planar metres, so
the network keeps both. pyproj's default WGS84 -> BNG transform (a Helmert fit, a few metres) is used everywhere:
it needs no grid file, and because nodes and queries go through the same transform, snapping stays consistent.

Every transform runs on one thread of its own: a pyproj transformer belongs to the thread that made it, and one
used from another thread is built again there, which takes tens of milliseconds. A web server that answers each
request on a new thread (the live API checks each call's place) would pay that on every request.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from pyproj import Transformer

from core.arrays import FloatArray

__all__ = [
    "EARTH_RADIUS_M",
    "METRES_PER_DEGREE",
    "haversine_m",
    "haversine_one_m",
    "on_distinct_points",
    "to_bng",
    "to_wgs84",
]

EARTH_RADIUS_M = 6_371_008.8
"""Mean Earth radius in metres (IUGG), for great-circle distances."""

METRES_PER_DEGREE = 111_195.0
"""A degree of latitude (and of longitude at the equator) on that sphere, to the metre: for flat-earth
distances over a few kilometres, where a cosine of the latitude scales longitude."""


DISTINCT_FROM = 10_000
"""Points from which :func:`on_distinct_points` looks for repeats."""


def on_distinct_points(
    fn: Callable[[FloatArray, FloatArray], tuple[npt.NDArray[Any], ...]],
    lat: npt.ArrayLike,
    lon: npt.ArrayLike,
) -> tuple[npt.NDArray[Any], ...]:
    """``fn(lat, lon)``, a function computed point by point, computed once for each distinct point.

    A data set's points repeat: a year's 3.4 million response positions are 300,000 places (stations, hospitals,
    scenes) and its 1.1 million incidents 115,000. Points with a NaN coordinate may share one answer, which ``fn``
    must give the same for all of them (inf, -1).
    """
    lat_a, lon_a = np.atleast_1d(np.asarray(lat, dtype=float)), np.atleast_1d(np.asarray(lon, dtype=float))
    if len(lat_a) < DISTINCT_FROM:
        return fn(lat_a, lon_a)
    points = np.empty(len(lat_a), dtype=complex)
    points.real, points.imag = lat_a, lon_a
    codes, places = pd.factorize(points, use_na_sentinel=False)
    if len(places) > len(points) // 2:
        return fn(lat_a, lon_a)
    return tuple(
        values[codes] for values in fn(np.ascontiguousarray(places.real), np.ascontiguousarray(places.imag))
    )


_PROJECTING = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pyproj")
"""The one thread that owns the transformers (module docstring); a forked child starts its own."""


def _after_fork() -> None:
    global _PROJECTING
    _PROJECTING = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pyproj")


os.register_at_fork(after_in_child=_after_fork)


@lru_cache(maxsize=2)
def _transformer(inverse: bool) -> Transformer:
    src, dst = ("EPSG:27700", "EPSG:4326") if inverse else ("EPSG:4326", "EPSG:27700")
    return Transformer.from_crs(src, dst, always_xy=True)


def _transform(inverse: bool, a: npt.ArrayLike, b: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    def run() -> tuple[FloatArray, FloatArray]:
        x, y = _transformer(inverse).transform(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        return np.atleast_1d(np.asarray(x, dtype=float)), np.atleast_1d(np.asarray(y, dtype=float))

    return _PROJECTING.submit(run).result()


def to_bng(lat: npt.ArrayLike, lon: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Project WGS84 degrees to British National Grid easting and northing in metres.

    >>> x, y = to_bng([51.5007], [-0.1246])  # Westminster Bridge
    >>> round(float(x[0]), -2), round(float(y[0]), -2)
    (530300.0, 179600.0)
    """
    return _transform(False, lon, lat)


def to_wgs84(x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`to_bng`: easting/northing in metres to latitude and longitude in degrees."""
    lon, lat = _transform(True, x_m, y_m)
    return lat, lon


def haversine_one_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """:func:`haversine_m` of one pair of points, in plain floats: a tenth of the array call's cost."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = (
        math.sin((p2 - p1) / 2) ** 2
        + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    )
    return 2 * EARTH_RADIUS_M * math.asin(math.sqrt(a))


def haversine_m(
    lat1: npt.ArrayLike, lon1: npt.ArrayLike, lat2: npt.ArrayLike, lon2: npt.ArrayLike
) -> FloatArray:
    """Great-circle distance in metres, broadcasting over arrays.

    >>> round(float(haversine_m(51.5, 0.0, 51.5, 0.001)), 1)
    69.2
    """
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp, dl = p2 - p1, np.radians(np.asarray(lon2) - np.asarray(lon1))
    a = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return np.asarray(2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(a)), dtype=float)
