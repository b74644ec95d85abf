"""The fleet at one moment: busy vehicles on their job, idle ones where the auction's bidders are placed."""

from __future__ import annotations

import pandas as pd
import pytest

from core.fleet_status import fleet_at
from core.idle import IdleFleet
from core.incidents import Dataset
from core.routing import RoutingEngine


@pytest.fixture(scope="module")
def idle(demo: Dataset, engine: RoutingEngine) -> IdleFleet:
    return IdleFleet(demo, engine)


@pytest.mark.parametrize("hour", [3, 9, 17])
def test_busy_and_idle_vehicles(demo: Dataset, idle: IdleFleet, hour: int) -> None:
    when = pd.Timestamp(f"2016-01-05 {hour:02d}:00", tz="UTC")
    fleet = fleet_at(demo, idle, when)
    assert not fleet["vehicle_id"].duplicated().any()
    assert set(fleet["vehicle_id"]) <= set(demo.vehicles["vehicle_id"])
    r = demo.responses
    on_job = set(r.loc[(r["dispatch_time"] <= when) & (r["clear_time"] > when), "vehicle_id"])
    busy = fleet[fleet["status"] == "busy"]
    assert set(busy["vehicle_id"]) == on_job and len(on_job) > 0
    incidents = demo.incidents.set_index("incident_id")
    assert (busy["lat"].to_numpy() == incidents.loc[busy["incident_id"], "lat"].to_numpy()).all()
    free = fleet[fleet["status"] == "idle"]
    assert len(free) > 0 and free["incident_id"].isna().all()
    one = free.iloc[0]  # the same estimate as the auction's bidders get
    near = idle.at(when, float(one["lat"]), float(one["lon"]), area_km2=0.01)
    assert one["vehicle_id"] in near.vehicle_id
