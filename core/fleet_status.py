"""The whole fleet at one moment: which vehicles are busy, which are idle, and where, for the replay map.

A vehicle is *busy* from a dispatch to its clear and is drawn at that job's incident; it is *idle* otherwise, at
the position :class:`core.idle.IdleFleet` estimates (the same estimate the auction's bidders get). Vehicles off
shift are left out. :class:`FleetStatus` sorts the jobs once, so a replay that asks every second scans only the
jobs that may be running, not a year of responses.
"""

from __future__ import annotations

from datetime import datetime
from typing import Protocol

import numpy as np
import pandas as pd

from core.idle import IdleFleet, IdlePositions
from core.incidents import Dataset, epoch_ns

__all__ = ["FleetStatus", "IdleSource", "fleet_at"]


class IdleSource(Protocol):
    """Where the idle fleet is: the record's estimate (:class:`core.idle.IdleFleet`) or a simulation's truth."""

    def everywhere(self, when: datetime | pd.Timestamp) -> IdlePositions:
        """Every idle (or on-shift) vehicle at ``when``; those busy on a job of the data set are dropped."""
        ...


class FleetStatus:
    """Every job of a data set by dispatch time, with its incident's place, and the idle fleet beside it."""

    def __init__(self, ds: Dataset, idle: IdleSource) -> None:
        self.idle = idle
        r = ds.responses.sort_values("dispatch_time", kind="stable")
        where = ds.incidents.set_index("incident_id").loc[r["incident_id"], ["lat", "lon"]]
        self.dispatch_ns = epoch_ns(r["dispatch_time"])
        self.clear_ns = epoch_ns(r["clear_time"])
        self.longest_ns = int((self.clear_ns - self.dispatch_ns).max()) if len(r) else 0
        self.vehicle_id = r["vehicle_id"].astype(str).to_numpy()
        self.vehicle_type = r["vehicle_type"].astype(str).to_numpy()
        self.incident_id = r["incident_id"].astype(str).to_numpy()
        self.lat = where["lat"].to_numpy(float)
        self.lon = where["lon"].to_numpy(float)

    def at(self, when: datetime | pd.Timestamp) -> pd.DataFrame:
        """``vehicle_id, vehicle_type, status ("busy"/"idle"), lat, lon, incident_id`` (the busy ones' job)."""
        t = pd.Timestamp(when)
        t_ns = t.value
        lo, hi = np.searchsorted(self.dispatch_ns, [t_ns - self.longest_ns, t_ns], side="right")
        running = lo + np.flatnonzero(self.clear_ns[lo:hi] > t_ns)
        # the latest job of each vehicle, as when a vehicle was sent on while still clearing
        last = running[::-1][np.unique(self.vehicle_id[running][::-1], return_index=True)[1]]
        last.sort()
        busy = pd.DataFrame({
            "vehicle_id": self.vehicle_id[last], "vehicle_type": self.vehicle_type[last], "status": "busy",
            "lat": self.lat[last], "lon": self.lon[last], "incident_id": self.incident_id[last],
        })  # fmt: skip
        free = self.idle.everywhere(t)
        idle_rows = pd.DataFrame({
            "vehicle_id": free.vehicle_id, "vehicle_type": free.vehicle_type, "status": "idle",
            "lat": free.lat, "lon": free.lon, "incident_id": None,
        })  # fmt: skip
        idle_rows = idle_rows[~idle_rows["vehicle_id"].isin(busy["vehicle_id"])]
        return pd.concat([busy, idle_rows], ignore_index=True)


def fleet_at(ds: Dataset, idle: IdleFleet, when: datetime | pd.Timestamp) -> pd.DataFrame:
    """The fleet at one moment (:meth:`FleetStatus.at`), for a single question; a replay keeps a FleetStatus."""
    return FleetStatus(ds, idle).at(when)
