"""The first allocation of each incident: the vehicles the dispatcher sent in its first dispatch second.

The corrected estimator (:mod:`core.study.evaluation`) holds the auction at that moment, and these vehicles bid in
it from where the record says they were sent: they were free then, and their positions need no estimate. Their
first arrival is the historical side (:func:`core.records.incidents.first_arrived`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from core.arrays import FloatArray, IntArray
from core.records.incidents import as_text, first_allocation, first_row_of

__all__ = ["Allocated", "FirstAllocation"]


@dataclass(frozen=True)
class Allocated:
    """Some calls' first allocations, one row a vehicle, grouped by call."""

    call: IntArray
    """Each row's call (its index among the calls asked for)."""
    vehicle: IntArray
    """Its row of the idle fleet."""
    lat: FloatArray
    lon: FloatArray
    """Where it was sent from."""


class FirstAllocation:
    """Every incident's first allocation, looked up by incident row (those of its vehicles in the fleet)."""

    def __init__(
        self, responses: pd.DataFrame, incident_row: IntArray, n_incidents: int, fleet: list[str]
    ) -> None:
        """``incident_row``: each response's row of the incidents table (-1: none); ``fleet``: the vehicle ids."""
        fleet_row = first_row_of(as_text(responses["vehicle_id"]), fleet)
        lat, lon = responses["dispatch_lat"].to_numpy(float), responses["dispatch_lon"].to_numpy(float)
        rows = np.flatnonzero(
            first_allocation(responses, incident_row)
            & (incident_row >= 0)
            & (fleet_row >= 0)
            & np.isfinite(lat + lon)
        )
        rows = rows[np.argsort(incident_row[rows], kind="stable")]
        self._ptr = np.searchsorted(incident_row[rows], np.arange(n_incidents + 1))
        self._vehicle = fleet_row[rows]
        self._lat, self._lon = lat[rows], lon[rows]

    def of(self, incidents: IntArray) -> Allocated:
        """The first allocations of the calls at incident rows ``incidents``, in their order."""
        counts = self._ptr[incidents + 1] - self._ptr[incidents]
        ptr = np.r_[0, np.cumsum(counts)].astype(np.int64)
        rows = np.repeat(self._ptr[incidents], counts) + (np.arange(ptr[-1]) - np.repeat(ptr[:-1], counts))
        return Allocated(
            call=np.repeat(np.arange(len(incidents)), counts),
            vehicle=self._vehicle[rows],
            lat=self._lat[rows],
            lon=self._lon[rows],
        )
