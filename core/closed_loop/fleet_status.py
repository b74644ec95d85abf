"""The whole fleet at one moment: which vehicles are busy, which are idle, and where, for the replay map.

A vehicle is *busy* from a dispatch to its clear; it is *idle* otherwise, at the position
:class:`core.study.idle.IdleFleet` estimates (the same estimate the auction's bidders get). Vehicles off shift are left
out. A busy vehicle on its way is drawn along its route from where it was sent (the blue-light engine's route,
covered in proportion to the time until its recorded arrival, or to the route's time if it was stood down), and
at the incident from its arrival on; without an engine, at the incident throughout. :class:`FleetStatus` sorts
the jobs once, so a replay that asks every second scans only the jobs that may be running, not a year of
responses.
"""

from __future__ import annotations

from datetime import datetime
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.records.incidents import Dataset, epoch_ns
from core.routing.engine import RoutingEngine
from core.study.idle import IdleFleet, IdlePositions

__all__ = ["ROUTES_KEPT", "FleetStatus", "IdleSource", "fleet_at"]

ROUTES_KEPT = 5_000
"""Routes of jobs on their way kept (a replay moves forward: only the current ones are asked for again)."""


class IdleSource(Protocol):
    """Where the idle fleet is: the record's estimate (:class:`core.study.idle.IdleFleet`) or a simulation's truth."""

    def everywhere(self, when: datetime | pd.Timestamp) -> IdlePositions:
        """Every idle (or on-shift) vehicle at ``when``; those busy on a job of the data set are dropped."""
        ...


class FleetStatus:
    """Every job of a data set by dispatch time, with its incident's place, and the idle fleet beside it."""

    def __init__(self, ds: Dataset, idle: IdleSource, engine: RoutingEngine | None = None) -> None:
        self.idle, self.engine = idle, engine
        self.router = None if engine is None else engine.router("blue-light")
        r = ds.responses.sort_values("dispatch_time", kind="stable")
        where = ds.incidents.set_index("incident_id").loc[r["incident_id"], ["lat", "lon"]]
        self.dispatch_ns = epoch_ns(r["dispatch_time"])
        self.clear_ns = epoch_ns(r["clear_time"])
        arrival = r["arrival_time"]
        self.arrival_ns = np.where(arrival.notna(), epoch_ns(arrival.fillna(r["clear_time"])), -1)
        """Each job's recorded arrival (ns), -1 where it was stood down on the way."""
        self.from_lat = r["dispatch_lat"].to_numpy(float)
        self.from_lon = r["dispatch_lon"].to_numpy(float)
        self._routes: dict[
            int, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], float]
        ] = {}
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
        lat, lon = self.lat[last].copy(), self.lon[last].copy()
        if self.router is not None:
            for k, job in enumerate(last.tolist()):
                if self.arrival_ns[job] < 0 or t_ns < self.arrival_ns[job]:
                    lat[k], lon[k] = self._on_the_way(job, t_ns)
        busy = pd.DataFrame(
            {
                "vehicle_id": self.vehicle_id[last],
                "vehicle_type": self.vehicle_type[last],
                "status": "busy",
                "lat": lat,
                "lon": lon,
                "incident_id": self.incident_id[last],
            }
        )
        free = self.idle.everywhere(t)
        idle_rows = pd.DataFrame(
            {
                "vehicle_id": free.vehicle_id,
                "vehicle_type": free.vehicle_type,
                "status": "idle",
                "lat": free.lat,
                "lon": free.lon,
                "incident_id": None,
            }
        )
        idle_rows = idle_rows[~idle_rows["vehicle_id"].isin(busy["vehicle_id"])]
        return pd.concat([busy, idle_rows], ignore_index=True)

    def _on_the_way(self, job: int, t_ns: int) -> tuple[float, float]:
        """Where a vehicle sent on ``job`` is at ``t_ns`` on its way there (its route, routed once and kept)."""
        route = self._routes.get(job)
        if route is None:
            assert self.engine is not None and self.router is not None
            start = self.engine.net.on_road(self.from_lat[job : job + 1], self.from_lon[job : job + 1])
            target = self.engine.net.on_road(self.lat[job : job + 1], self.lon[job : job + 1])
            sent = pd.Timestamp(int(self.dispatch_ns[job]), tz="UTC").to_pydatetime()
            found = self.router.route(start, target, depart=sent)
            along = np.concatenate([[0.0], np.cumsum(found.step_m)])
            route = (along / along[-1] if along[-1] > 0 else along, found.lat, found.lon, found.travel_time_s)
            if len(self._routes) > ROUTES_KEPT:
                self._routes.clear()
            self._routes[job] = route
        share, lat, lon, travel_s = route
        arrival = self.arrival_ns[job]
        span_ns = (arrival - self.dispatch_ns[job]) if arrival >= 0 else travel_s * 1e9
        f = min(max((t_ns - self.dispatch_ns[job]) / span_ns, 0.0), 1.0) if span_ns > 0 else 1.0
        return float(np.interp(f, share, lat)), float(np.interp(f, share, lon))


def fleet_at(ds: Dataset, idle: IdleFleet, when: datetime | pd.Timestamp) -> pd.DataFrame:
    """The fleet at one moment (:meth:`FleetStatus.at`), for a single question; a replay keeps a FleetStatus."""
    return FleetStatus(ds, idle).at(when)
