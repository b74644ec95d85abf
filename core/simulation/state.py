"""The vehicles' state during a simulation: arrays, one row per vehicle, so that searches run over the fleet.

An idle vehicle on its way is at the straight-line interpolation between where it left and where it will wait
(:func:`progress_home`), then waits there.
"""

from __future__ import annotations

import numpy as np

from core.arrays import BoolArray, FloatArray, IntArray
from core.simulation.model import Fleet

__all__ = ["FleetState", "progress_home"]


def progress_home(
    from_lat: FloatArray,
    from_lon: FloatArray,
    station_lat: FloatArray,
    station_lon: FloatArray,
    t0: FloatArray,
    t1: FloatArray,
    t: float,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Where vehicles that left (from) at ``t0`` for their station, reached at ``t1``, are at ``t``; at home yet.

    The simulation's model of an idle vehicle: straight-line progress at the route's pace, then waiting.
    """
    # np.clip's arithmetic without its Python wrapper: this runs for every request
    frac = np.minimum(np.maximum((t - t0) / np.maximum(t1 - t0, 1e-9), 0.0), 1.0)
    lat = from_lat + frac * (station_lat - from_lat)
    lon = from_lon + frac * (station_lon - from_lon)
    return lat, lon, t >= t1  # not ``frac >= 1``: at its shift's first instant (t0 = t1 = t) it is home too


class FleetState:
    """Mutable vehicle state as arrays, so candidate search is vectorised over the fleet."""

    def __init__(self, fleet: Fleet) -> None:
        n = len(fleet)
        self.on_shift = np.zeros(n, dtype=bool)
        self.busy = np.zeros(n, dtype=bool)
        """On a job or on a break: not to be sent."""
        self.off_after_job = np.zeros(n, dtype=bool)
        self.break_due = np.zeros(n, dtype=bool)
        """The crew's meal break has fallen due and is not yet taken."""
        self.from_lat = fleet.station_lat.copy()
        self.from_lon = fleet.station_lon.copy()
        self.t0 = np.zeros(n)
        self.t1 = np.zeros(n)
        """Moving from (from_lat, from_lon) at t0 to where it waits (dest_lat, dest_lon) at t1; there from t1 on."""
        self.station_lat = fleet.station_lat
        self.station_lon = fleet.station_lon
        self.dest_lat = fleet.station_lat.copy()
        self.dest_lon = fleet.station_lon.copy()
        """Where each idle vehicle waits: its station, unless relocation sent it elsewhere
        (:mod:`core.dispatch.relocation`)."""
        self.at_home = np.ones(n, dtype=bool)
        """Whether that is its own station (where a crew needs the longer station mobilisation)."""

    def positions(self, idx: IntArray, t: float) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Where vehicles ``idx`` are at ``t`` (straight-line progress), and whether they are where they wait."""
        return progress_home(
            self.from_lat[idx],
            self.from_lon[idx],
            self.dest_lat[idx],
            self.dest_lon[idx],
            self.t0[idx],
            self.t1[idx],
            t,
        )
