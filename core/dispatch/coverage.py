"""Live coverage: the expected demand, in calls per hour, that only one idle vehicle reaches in 8 minutes.

A vehicle sent to a call leaves its neighbourhood uncovered; how much that costs depends on how many calls are
expected there and whether another idle vehicle, anywhere in London, would still reach them in time. This module
turns a data set's own history into that quantity:

- **Demand surface** (:class:`DemandSurface`): Category A incidents (the 8-minute target is theirs) counted per
  square cell of :data:`CELL_M` metres, and London's Category A calls per hour by hour of week. The expected rate of
  a cell in an hour is ``London's rate that hour of week × the cell's share of all calls``: separable, so that a
  few days of history give a stable surface. Only the days *before* the replayed one count (no peeking at the calls
  being evaluated); with less than a week before it the hour-of-week rate is the hour-of-day rate, and a day with
  no history before it uses the data set's other days instead (said in :attr:`CoverageSnapshot.source`).
- **Reach** (an assumption, as in the study's proposal): a vehicle reaches a cell when the cell's centre lies
  within ``target_s × speed / detour`` metres in a straight line of the centre of the vehicle's cell (the
  defaults, 480 s at 40 km/h with a detour factor of 1.4, give 3.8 km). Cells are where the sums are cheap: a
  London-wide count over every idle vehicle is one row sum per vehicle.
- **Coverage loss** (:func:`coverage_loss_per_hour`): for each bidder, the summed rate of the cells it reaches that
  no other idle vehicle reaches. Unit: calls per hour; its bid weight is in seconds per call-per-hour.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date
from functools import cached_property

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.arrays import FloatArray
from core.clock import HOURS_PER_WEEK, LONDON_TZ, hours_of_week
from core.coords import EARTH_RADIUS_M
from core.records.categories import CATEGORY_A
from core.records.incidents import Dataset

__all__ = [
    "CELL_M",
    "CoverageSnapshot",
    "DemandSurface",
    "coverage_loss_per_hour",
    "reach_m",
]


CELL_M = 1000.0
"""Side of a demand cell, metres: small against the 3.8 km reach, large enough for a stable share per cell."""


def reach_m(target_s: float = 480.0, speed_kph: float = 40.0, detour_factor: float = 1.4) -> float:
    """The straight-line distance a vehicle covers in ``target_s`` (module docstring: an assumption)."""
    return target_s * speed_kph / 3.6 / detour_factor


@dataclass(frozen=True)
class CoverageSnapshot:
    """The demand surface for one hour and the reach between cells: all a coverage query needs."""

    rate: FloatArray
    """Expected Category A calls per hour in each demand cell."""
    covers: npt.NDArray[np.bool_]
    """``covers[g, c]``: whether a vehicle in grid cell ``g`` reaches demand cell ``c``."""
    grid: _Grid
    source: str
    """Which days the rates come from ("days before", "other days" or "none")."""

    def cells_of(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Grid cells of points (-1 outside the grid, which reaches nothing)."""
        return self.grid.cell(lat, lon)


@dataclass(frozen=True)
class _Grid:
    """Square cells on a local equirectangular plane (scale error under 0.5% within 50 km of its centre)."""

    lat0: float
    lon0: float
    x0: float
    y0: float
    nx: int
    ny: int

    def xy(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        k = np.pi / 180 * EARTH_RADIUS_M
        lat_a, lon_a = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
        return (lon_a - self.lon0) * k * np.cos(np.radians(self.lat0)), (lat_a - self.lat0) * k

    def cell(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> npt.NDArray[np.int64]:
        x, y = self.xy(lat, lon)
        with np.errstate(invalid="ignore"):
            i = np.floor((x - self.x0) / CELL_M)
            j = np.floor((y - self.y0) / CELL_M)
        ok = (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)
        return np.where(ok, np.nan_to_num(j) * self.nx + np.nan_to_num(i), -1).astype(np.int64)

    def centres(self) -> tuple[FloatArray, FloatArray]:
        """Every grid cell's centre on the plane, row by row."""
        i, j = np.meshgrid(np.arange(self.nx), np.arange(self.ny))
        x = np.asarray(self.x0 + (i.ravel() + 0.5) * CELL_M, dtype=float)
        return x, np.asarray(self.y0 + (j.ravel() + 0.5) * CELL_M, dtype=float)


class DemandSurface:
    """Category A demand per cell and hour from a data set's incidents (module docstring).

    ``lat``/``lon`` of the places vehicles may be (stations, say) widen the grid beyond the incidents, so that a
    vehicle there still has a cell.
    """

    def __init__(
        self,
        incidents: pd.DataFrame,
        *,
        reach: float | None = None,
        extra_lat: npt.ArrayLike = (),
        extra_lon: npt.ArrayLike = (),
    ) -> None:
        a = incidents[incidents["category"].isin([c.value for c in CATEGORY_A])]
        a = a[np.isfinite(a["lat"].to_numpy(float)) & np.isfinite(a["lon"].to_numpy(float))]
        local = a["call_time"].dt.tz_convert(LONDON_TZ)
        self.reach_m = reach_m() if reach is None else float(reach)
        lat = np.r_[a["lat"].to_numpy(float), np.asarray(extra_lat, dtype=float)]
        lon = np.r_[a["lon"].to_numpy(float), np.asarray(extra_lon, dtype=float)]
        lat0 = float(np.mean(lat)) if len(lat) else 51.5
        lon0 = float(np.mean(lon)) if len(lon) else -0.12
        probe = _Grid(lat0, lon0, 0.0, 0.0, 1, 1)
        x, y = probe.xy(lat, lon)
        pad = self.reach_m + CELL_M
        x0 = float(np.floor(((x.min() if len(x) else 0.0) - pad) / CELL_M) * CELL_M)
        y0 = float(np.floor(((y.min() if len(y) else 0.0) - pad) / CELL_M) * CELL_M)
        nx = int(np.ceil(((x.max() if len(x) else 0.0) + pad - x0) / CELL_M))
        ny = int(np.ceil(((y.max() if len(y) else 0.0) + pad - y0) / CELL_M))
        self.grid = _Grid(lat0, lon0, x0, y0, nx, ny)
        cell = self.grid.cell(a["lat"].to_numpy(float), a["lon"].to_numpy(float))
        self._day = np.asarray([d.toordinal() for d in local.dt.date], dtype=np.int64)
        self._hour = hours_of_week(local)
        self._cell = cell
        self._snapshots: dict[tuple[int, int], CoverageSnapshot] = {}

    @classmethod
    def of(cls, ds: Dataset) -> DemandSurface:
        """The surface of a data set's incidents, its grid widened to its stations (where idle vehicles wait)."""
        return cls(ds.incidents, extra_lat=ds.stations["lat"], extra_lon=ds.stations["lon"])

    @cached_property
    def demand_cells(self) -> npt.NDArray[np.int64]:
        """Grid cells with at least one Category A incident in the data set."""
        return np.unique(self._cell[self._cell >= 0])

    @cached_property
    def _covers(self) -> npt.NDArray[np.bool_]:
        gx, gy = self.grid.centres()
        cx, cy = gx[self.demand_cells], gy[self.demand_cells]
        return np.asarray(np.hypot(gx[:, None] - cx[None, :], gy[:, None] - cy[None, :]) <= self.reach_m)

    def _history(self, day: date) -> tuple[npt.NDArray[np.bool_], str]:
        before = self._day < day.toordinal()
        if before.any():
            return before, "days before"
        other = self._day != day.toordinal()
        return other, ("other days" if other.any() else "none")

    def rates(self, day: date, hour_of_week: int) -> tuple[FloatArray, str]:
        """Expected Category A calls per hour in each of :attr:`demand_cells`, on ``day`` at ``hour_of_week``."""
        use, source = self._history(day)
        days = np.unique(self._day[use])
        if not days.size:
            return np.zeros(len(self.demand_cells)), source
        cells, hours = self._cell[use], self._hour[use]
        share = np.bincount(
            np.searchsorted(self.demand_cells, cells[cells >= 0]), minlength=len(self.demand_cells)
        )
        share = share / max(share.sum(), 1)
        weekdays = {int(date.fromordinal(int(d)).weekday()) for d in days}
        if len(days) >= 7 and len(weekdays) == 7:  # every hour of week seen: its own rate
            seen = np.bincount([date.fromordinal(int(d)).weekday() for d in days], minlength=7)
            per_hour = np.bincount(hours, minlength=HOURS_PER_WEEK) / np.repeat(seen, 24)
            london = float(per_hour[hour_of_week % HOURS_PER_WEEK])
        else:  # less than a week: the hour of day's rate over the days seen
            london = float(np.sum(hours % 24 == hour_of_week % 24)) / len(days)
        return np.asarray(share * london, dtype=np.float64), source

    def snapshot(self, day: date, hour_of_week: int) -> CoverageSnapshot:
        """The rates of ``day`` at ``hour_of_week`` with the reach table (kept: a day asks for 24 of them)."""
        key = (day.toordinal(), int(hour_of_week))
        snap = self._snapshots.get(key)
        if snap is None:
            rate, source = self.rates(day, hour_of_week)
            snap = self._snapshots[key] = CoverageSnapshot(rate, self._covers, self.grid, source)
        return snap

    def snapshot_at(self, when: pd.Timestamp) -> CoverageSnapshot:
        """:meth:`snapshot` for a moment (London-local day and hour of week)."""
        local = pd.Timestamp(when).tz_convert(LONDON_TZ)
        return self.snapshot(local.date(), local.day_of_week * 24 + local.hour)

    def days_of_history(self, day: date) -> int:
        """How many days of incidents the rates of ``day`` rest on."""
        return int(np.unique(self._day[self._history(day)[0]]).size)


def coverage_loss_per_hour(
    snap: CoverageSnapshot,
    bidder_lat: npt.ArrayLike,
    bidder_lon: npt.ArrayLike,
    other_lat: npt.ArrayLike,
    other_lon: npt.ArrayLike,
) -> FloatArray:
    """Each bidder's uncovered demand if it left: calls per hour that it alone reaches in 8 minutes.

    ``other_*`` are every other idle vehicle London-wide (bidders need not be repeated there).
    """
    mine = snap.cells_of(bidder_lat, bidder_lon)
    others = snap.cells_of(other_lat, other_lon)
    if len(mine) == 0:
        return np.zeros(0)
    covers = snap.covers
    rows_mine = covers[np.maximum(mine, 0)] & (mine >= 0)[:, None]
    count = rows_mine.sum(axis=0)
    if len(others):
        count = count + (covers[np.maximum(others, 0)] & (others >= 0)[:, None]).sum(axis=0)
    alone = rows_mine & (count == 1)[None, :]
    return np.asarray(alone @ snap.rate, dtype=float)
