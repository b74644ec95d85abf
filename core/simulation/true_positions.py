"""Where idle vehicles truly were: the fleet simulation's ground truth, for SYNTHETIC data only.

A real record never says where an idle ambulance was, which is why the study's method estimates it
(:mod:`core.study.idle`). A simulated record can: the simulation logs every idle vehicle's way home, or to a post
(:attr:`core.simulation.model.SimulationResult.moves`), and this replays that log at any time. It lets the method be
checked against the truth: how far the estimated positions are from the true ones, and how much the auction's
winner's travel time changes when it is timed from where it really was (the *oracle* timing).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from core.arrays import FloatArray
from core.simulation.state import progress_home

__all__ = ["TruePositions"]


class TruePositions:
    """Every simulated vehicle's true position while idle, at any time (module docstring)."""

    def __init__(
        self,
        vehicle_id: Sequence[str],
        station_lat: FloatArray,
        station_lon: FloatArray,
        moves: pd.DataFrame,
        epoch: pd.Timestamp,
    ) -> None:
        self.vehicle_id = [str(v) for v in vehicle_id]
        self.index = {v: k for k, v in enumerate(self.vehicle_id)}
        self.station_lat, self.station_lon, self.epoch = station_lat, station_lon, epoch
        m = moves.sort_values(["vehicle", "start_s"], kind="stable")
        self._vehicle = m["vehicle"].to_numpy(np.int64)
        self._start = m["start_s"].to_numpy(float)
        self._end = m["end_s"].to_numpy(float)
        self._from_lat = m["from_lat"].to_numpy(float)
        self._from_lon = m["from_lon"].to_numpy(float)
        # a log without destinations (written before move-up, or by hand) has every move head for the station
        self._to_lat = m["to_lat"].to_numpy(float) if "to_lat" in m else station_lat[self._vehicle]
        self._to_lon = m["to_lon"].to_numpy(float) if "to_lon" in m else station_lon[self._vehicle]
        self._first = np.searchsorted(self._vehicle, np.arange(len(vehicle_id) + 1))
        """Rows of vehicle k: ``_first[k]:_first[k + 1]``."""

    def tables(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The vehicles with their stations, and the moves: all it is made of (with its ``epoch``), to be kept."""
        fleet = pd.DataFrame(
            {"vehicle_id": self.vehicle_id, "station_lat": self.station_lat, "station_lon": self.station_lon}
        )
        moves = pd.DataFrame(
            {
                "vehicle": self._vehicle,
                "start_s": self._start,
                "end_s": self._end,
                "from_lat": self._from_lat,
                "from_lon": self._from_lon,
                "to_lat": self._to_lat,
                "to_lon": self._to_lon,
            }
        )
        return fleet, moves

    def at(self, vehicle_ids: Sequence[str], when: pd.Timestamp) -> tuple[FloatArray, FloatArray]:
        """(lat, lon) of each vehicle at ``when``, by the simulation's own model of an idle vehicle.

        Meaningful for vehicles that were idle then (a busy vehicle is wherever its last move home put it).
        """
        t = (pd.Timestamp(when) - self.epoch).total_seconds()
        k = np.array([self.index[str(v)] for v in vehicle_ids], dtype=np.int64)
        lo, hi = self._first[k], self._first[k + 1]
        row = np.array(
            [lo[j] + np.searchsorted(self._start[lo[j] : hi[j]], t, side="right") - 1 for j in range(len(k))],
            dtype=np.int64,
        )
        home_lat, home_lon = self.station_lat[k], self.station_lon[k]
        moved = row >= lo  # else: no move yet, at its station
        if not moved.any():
            return home_lat.copy(), home_lon.copy()
        r = np.where(moved, row, 0)
        lat, lon, _ = progress_home(
            np.where(moved, self._from_lat[r], home_lat),
            np.where(moved, self._from_lon[r], home_lon),
            np.where(moved, self._to_lat[r], home_lat),
            np.where(moved, self._to_lon[r], home_lon),
            np.where(moved, self._start[r], t),
            np.where(moved, self._end[r], t),
            t,
        )
        return lat, lon
