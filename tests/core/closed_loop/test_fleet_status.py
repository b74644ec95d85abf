"""The fleet at one moment: busy vehicles on their job, idle ones where the auction's bidders are placed."""

from __future__ import annotations

import pandas as pd
import pytest

from core.closed_loop.fleet_status import FleetStatus, fleet_at
from core.coords import haversine_m
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.idle import IdleFleet
from tests.conftest import demo_day


@pytest.fixture(scope="module")
def idle(demo: Dataset, engine: RoutingEngine) -> IdleFleet:
    return IdleFleet(demo, engine)


@pytest.mark.parametrize("hour", [3, 9, 17])
def test_busy_and_idle_vehicles(demo: Dataset, idle: IdleFleet, hour: int) -> None:
    when = pd.Timestamp(f"{demo_day(1)} {hour:02d}:00", tz="UTC")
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


def test_a_vehicle_on_its_way_is_drawn_along_its_route(
    demo: Dataset, idle: IdleFleet, engine: RoutingEngine
) -> None:
    fleet = FleetStatus(demo, idle, engine)
    r = demo.responses[demo.responses["arrival_time"].notna()]
    job = r[(r["arrival_time"] - r["dispatch_time"]).dt.total_seconds() > 300].iloc[50]
    incident = demo.incidents.set_index("incident_id").loc[job["incident_id"]]

    def where(t: pd.Timestamp) -> tuple[float, float]:
        row = fleet.at(t).set_index("vehicle_id").loc[job["vehicle_id"]]
        assert row["status"] == "busy" and row["incident_id"] == job["incident_id"]
        return float(row["lat"]), float(row["lon"])

    def from_scene(p: tuple[float, float]) -> float:
        return float(haversine_m(p[0], p[1], incident["lat"], incident["lon"]))

    sent, arrived = job["dispatch_time"], job["arrival_time"]
    start = where(sent + pd.Timedelta(seconds=1))
    middle = where(sent + (arrived - sent) / 2)
    assert from_scene(start) > from_scene(middle) > from_scene(where(arrived - pd.Timedelta(seconds=5)))
    assert float(haversine_m(*start, job["dispatch_lat"], job["dispatch_lon"])) < 300
    assert where(arrived + pd.Timedelta(seconds=1)) == (incident["lat"], incident["lon"])  # on scene
    route = engine.router("blue-light").route(
        engine.net.on_road([job["dispatch_lat"]], [job["dispatch_lon"]]),
        engine.net.on_road([incident["lat"]], [incident["lon"]]),
        depart=sent.to_pydatetime(),
    )
    assert float(haversine_m(middle[0], middle[1], route.lat, route.lon).min()) < 200  # on the route
    without = (
        FleetStatus(demo, idle).at(sent + (arrived - sent) / 2).set_index("vehicle_id").loc[job["vehicle_id"]]
    )
    assert (without["lat"], without["lon"]) == (incident["lat"], incident["lon"])
