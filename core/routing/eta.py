"""Travel-time tables between two point sets: what ``bluelight eta`` computes.

One many-to-one query per target (all sources at once, the auction's hot path), then the fastest path of each
reported pair for its distance. Times and distances include the off-road legs at both ends; ``snap_m`` is the sum
of those legs (0 for the straight-line profile, which does not use the roads).
"""

from __future__ import annotations

from datetime import datetime
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.errors import DataError, OutsideNetworkError
from core.routing.engine import Router, RoutingEngine, StraightLineRouter
from core.routing.network import Snapped
from core.routing.spread import ResidualModel

__all__ = ["ETA_COLUMNS", "Points", "eta_table", "quantile_column", "with_spread"]


class Points(Protocol):
    """What a travel-time table needs of a point set (:class:`core.routing.eta.Points` is one)."""

    @property
    def ids(self) -> list[str]:
        """Each point's id, as written."""
        ...

    @property
    def lat(self) -> npt.NDArray[np.float64]:
        """WGS84 degrees."""
        ...

    @property
    def lon(self) -> npt.NDArray[np.float64]:
        """WGS84 degrees."""
        ...

    @property
    def times(self) -> list[datetime | None] | None:
        """Each point's own departure time (None: the caller's)."""
        ...

    def where(self, index: int, field: str) -> str:
        """Where point ``index`` came from, for error messages."""
        ...


ETA_COLUMNS = ["target_id", "source_id", "eta_s", "distance_m", "snap_m"]
"""Columns of an ETA table, in order."""


def _snap(engine: RoutingEngine, table: Points) -> Snapped:
    try:
        return engine.snap(table.lat, table.lon)
    except OutsideNetworkError as err:
        msg = f"{table.where(err.index, 'lat/lon')}: {err}"
        raise DataError(msg) from err


def eta_table(
    engine: RoutingEngine,
    router: Router,
    sources: Points,
    targets: Points,
    *,
    depart: datetime,
    nearest: bool = False,
) -> pd.DataFrame:
    """Every (target, source) pair's time, distance and off-road legs, or with ``nearest`` each target's fastest.

    A target's ``time`` (if its table has that column and the cell is not blank) overrides ``depart``. Rows are in
    target order, then source order (by time with ``nearest``). Unreachable pairs have NaN times.
    """
    src, tgt = _snap(engine, sources), _snap(engine, targets)
    straight = isinstance(router, StraightLineRouter)
    rows = []
    for j in range(len(tgt)):
        when = (targets.times[j] if targets.times is not None else None) or depart
        target = tgt[j]
        times = router.many_to_one(src, target, depart=when)
        picks = [int(np.argmin(times))] if nearest else range(len(src))
        for i in picks:
            if not np.isfinite(times[i]):
                rows.append((targets.ids[j], sources.ids[i], np.nan, np.nan, np.nan))
                continue
            route = router.route(src[i], target, depart=when)
            snap_m = 0.0 if straight else float(src.snap_m[i] + target.snap_m[0])
            rows.append((targets.ids[j], sources.ids[i], float(times[i]), route.distance_m, snap_m))
    return pd.DataFrame(rows, columns=ETA_COLUMNS)


def quantile_column(level: float) -> str:
    """The column of a drive's quantile at ``level``: ``eta_p90_s`` for 0.9, ``eta_p2.5_s`` for 0.025."""
    return f"eta_p{100 * level:g}_s"


def with_spread(
    table: pd.DataFrame,
    spread: ResidualModel,
    *,
    levels: tuple[float, ...] | None = None,
    within_s: float | None = None,
) -> pd.DataFrame:
    """``table`` (an ETA table) with its drives' quantiles and chance of arriving in time, from ``spread``.

    Columns :func:`quantile_column` of each of ``levels``, and ``p_within_s`` for ``within_s`` seconds;
    unreachable pairs stay NaN.
    """
    out = table.copy()
    t = out["eta_s"].to_numpy(float)
    ok = np.isfinite(t)
    if levels:
        q = np.full((len(t), len(levels)), np.nan)
        q[ok] = spread.travel_quantiles(t[ok], levels)
        for k, level in enumerate(levels):
            out[quantile_column(level)] = q[:, k]
    if within_s is not None:
        p = np.full(len(t), np.nan)
        p[ok] = spread.within(t[ok], within_s)
        out["p_within_s"] = p
    return out
