"""A small, fixed showcase of the routing engine for ``bluelight demo`` (until the dashboard exists)."""

from __future__ import annotations

from datetime import datetime

import numpy as np
import pandas as pd

from core.routing.engine import RoutingEngine

__all__ = ["DEMO_CALLS", "DEMO_TIMES", "nearest_stations"]

DEMO_CALLS: dict[str, tuple[float, float]] = {
    "Oxford Circus": (51.5152, -0.1418),
    "Croydon town centre": (51.3762, -0.0982),
    "Romford market": (51.5768, 0.1801),
    "Hounslow West": (51.4735, -0.3860),
    "Barnet High Street": (51.6530, -0.2003),
    "Greenwich": (51.4826, -0.0077),
}
"""Illustrative call locations across Greater London."""

DEMO_TIMES: dict[str, datetime] = {
    "Mon 08:30": datetime(2016, 1, 4, 8, 30),
    "Mon 03:00": datetime(2016, 1, 4, 3, 0),
}
"""A weekday rush hour and a quiet night (London time)."""


def _mmss(seconds: float) -> str:
    return f"{int(seconds // 60)}:{round(seconds % 60):02d}"


def nearest_stations(
    engine: RoutingEngine, calls: dict[str, tuple[float, float]], stations: pd.DataFrame
) -> pd.DataFrame:
    """For each call, the blue-light-nearest station and its time under each profile and hour.

    ``stations`` has ``name, lat, lon`` (the LAS stations of :func:`core.io.reference.las_stations`, say).

    Stations farther from the network than the engine snaps (outside its area) take no part.
    """
    s_lat, s_lon = stations["lat"].to_numpy(float), stations["lon"].to_numpy(float)
    on_net = engine.net.distance_to_network_m(s_lat, s_lon) <= engine.max_snap_m
    names = stations["name"][on_net].tolist()
    src = engine.snap(s_lat[on_net], s_lon[on_net])
    rows = []
    for call, (lat, lon) in calls.items():
        target = engine.snap([lat], [lon])
        row: dict[str, str] = {"call": call}
        for label, when in DEMO_TIMES.items():
            blue = engine.router("blue-light").many_to_one(src, target, depart=when)
            best = int(np.argmin(blue))
            row.setdefault("nearest station (blue-light)", names[best])
            row[f"blue-light {label}"] = _mmss(float(blue[best]))
            civ = engine.router("civilian").many_to_one(src[best], target, depart=when)
            row[f"civilian {label}"] = _mmss(float(civ[0]))
        line = engine.router("straight-line").many_to_one(src[best], target, depart=0)
        row["straight-line"] = _mmss(float(line[0]))
        rows.append(row)
    return pd.DataFrame(rows)
