"""The whole fleet at one moment: which vehicles are busy, which are idle, and where, for the replay map.

A vehicle is *busy* from a dispatch to its clear and is drawn at that job's incident; it is *idle* otherwise, at
the position :class:`core.idle.IdleFleet` estimates (the same estimate the auction's bidders get). Vehicles off
shift are left out.
"""

from __future__ import annotations

from datetime import datetime

import numpy as np
import pandas as pd

from core.idle import IdleFleet
from core.incidents import Dataset

__all__ = ["LONDON_CENTRE", "fleet_at"]

LONDON_CENTRE = (51.5074, -0.1278)
"""Charing Cross, the centre of the whole-London idle query (lat, lon)."""
_ALL_LONDON_KM2 = np.pi * 45.0**2
"""A circle of 45 km radius round Charing Cross holds every point of Greater London."""


def fleet_at(ds: Dataset, idle: IdleFleet, when: datetime | pd.Timestamp) -> pd.DataFrame:
    """``vehicle_id, vehicle_type, status ("busy"/"idle"), lat, lon, incident_id`` (the busy ones' job)."""
    t = pd.Timestamp(when)
    r = ds.responses
    on_job = r[(r["dispatch_time"] <= t) & (r["clear_time"] > t)].drop_duplicates("vehicle_id", keep="last")
    where = ds.incidents.set_index("incident_id").loc[on_job["incident_id"], ["lat", "lon"]]
    busy = pd.DataFrame(
        {
            "vehicle_id": on_job["vehicle_id"].astype(str).to_numpy(),
            "vehicle_type": on_job["vehicle_type"].astype(str),
            "status": "busy",
            "lat": where["lat"].to_numpy(float),
            "lon": where["lon"].to_numpy(float),
            "incident_id": on_job["incident_id"].astype(str).to_numpy(),
        }
    )
    free = idle.at(t, *LONDON_CENTRE, area_km2=_ALL_LONDON_KM2)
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
    return pd.concat([busy.reset_index(drop=True), idle_rows], ignore_index=True)
