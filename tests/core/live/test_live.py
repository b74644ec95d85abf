"""Live mode's domain: every CAD message checked (a valid object or our error naming the field), the live fleet,
and the recommendation being the replay's own auction."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.io.geography import load_geography
from core.live.shadow import (
    LiveCall,
    LiveInputError,
    Reported,
    StatusUpdate,
    TimeWindow,
    live_bidders,
    parse_call,
    parse_status,
    recommend,
    recommendation,
)
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.evaluation import CallEvaluator
from core.study.idle import IdlePositions

NOW = pd.Timestamp("2026-12-18T12:00:00Z")
WINDOW = TimeWindow(pd.Timestamp("2016-01-04T00:00:00Z"), pd.Timestamp("2016-01-10T23:59:00Z"))
GOOD = {
    "incident_id": "CAD-1",
    "call_time": "2016-01-05T08:30:00Z",
    "lat": 51.5,
    "lon": -0.12,
    "category": "red1",
}
FLEET = {"A1", "A2"}


def call(body: object) -> LiveCall:
    return parse_call(body, geography=load_geography(), window=WINDOW, now=NOW)


def status(vehicle: str, body: object) -> StatusUpdate:
    return parse_status(vehicle, body, fleet=FLEET, geography=load_geography(), window=WINDOW, now=NOW)


def test_a_good_call_is_read_in_utc_with_its_ccg() -> None:
    c = call({**GOOD, "call_time": "2016-01-05T08:30:00+01:00", "chief_complaint": "chest pain"})
    assert c.call_time == pd.Timestamp("2016-01-05T07:30:00Z") and str(c.call_time.tz) == "UTC"
    assert (c.lat, c.lon, c.category, c.ccg, c.chief_complaint) == (
        51.5,
        -0.12,
        "red1",
        "lambeth",
        "chest pain",
    )
    assert LiveCall.from_json(json.loads(json.dumps(c.to_json()))) == c


def test_a_call_may_give_british_national_grid() -> None:
    c = call(
        {k: v for k, v in GOOD.items() if k not in ("lat", "lon")} | {"easting": 530000, "northing": 180000}
    )
    assert c.ccg == "westminster" and abs(c.lat - 51.504) < 0.001 and abs(c.lon + 0.128) < 0.001


@pytest.mark.parametrize(
    ("change", "field", "words", "status"),
    [
        ({"category": None}, "category", "required", 400),
        ({"category": "red9"}, "category", "is not one of", 400),
        ({"incident_id": "has space"}, "incident_id", "does not match", 400),
        ({"lat": 52.5}, "lat", "greater than the maximum of 51.72", 400),  # outside London's box
        ({"lat": 51.30, "lon": 0.30}, "lat", "outside London", 422),  # in the box, not in a borough
        ({"lon": None}, "lon", "give both lat and lon", 400),
        ({"lat": None, "lon": None}, "lat", "no place", 400),
        ({"lat": "51.5"}, "lat", "not of type", 400),
        ({"call_time": "2019-06-01T10:00:00Z"}, "call_time", "neither within", 422),
        ({"call_time": "2027-01-01T10:00:00Z"}, "call_time", "neither within", 422),
        ({"call_time": "2016-01-05T08:30:00"}, "call_time", "no UTC offset", 422),
        ({"call_time": "yesterday"}, "call_time", "not an ISO 8601 time", 422),
        ({"colour": "red"}, "colour", "Additional properties", 400),
    ],
)
def test_a_bad_call_names_its_field(change: dict[str, Any], field: str, words: str, status: int) -> None:
    """400 where the call breaks its schema, 422 where it keeps to it but cannot be taken."""
    body = {k: v for k, v in {**GOOD, **change}.items() if v is not None}
    with pytest.raises(LiveInputError) as err:
        call(body)
    assert err.value.field == field and words in str(err.value), str(err.value)
    assert err.value.status == status


def test_now_is_accepted_as_well_as_the_data_sets_days() -> None:
    assert call({**GOOD, "call_time": "2026-12-18T11:59:00Z"}).call_time == pd.Timestamp(
        "2026-12-18T11:59:00Z"
    )


def test_statuses_are_checked_against_the_fleet_and_need_a_place_when_available() -> None:
    u = status("A1", {"time": "2016-01-05T08:00:00Z", "status": "available", "lat": 51.5, "lon": -0.12})
    assert (u.vehicle_id, u.status, u.lat) == ("A1", "available", 51.5)
    assert StatusUpdate.from_json(json.loads(json.dumps(u.to_json()))) == u
    busy = status("A2", {"time": "2016-01-05T08:00:00Z", "status": "on_scene"})
    assert np.isnan(busy.lat) and StatusUpdate.from_json(busy.to_json()).status == "on_scene"
    for vehicle, body, field in [
        (
            "ZZ9",
            {"time": "2016-01-05T08:00:00Z", "status": "available", "lat": 51.5, "lon": -0.1},
            "vehicle_id",
        ),
        ("A1", {"time": "2016-01-05T08:00:00Z", "status": "available"}, "lat"),
        ("A1", {"time": "2016-01-05T08:00:00Z", "status": "asleep"}, "status"),
        ("A1", {"status": "off_duty"}, "time"),
    ]:
        with pytest.raises(LiveInputError) as err:
            status(vehicle, body)
        assert err.value.field == field, str(err.value)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=30),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner, max_size=5),
    max_leaves=20,
)
PLAUSIBLE = st.fixed_dictionaries(
    {},
    optional={
        "incident_id": st.text(max_size=70) | st.integers(),
        "call_time": st.sampled_from(["2016-01-05T08:30:00Z", "2016-01-05T08:30:00", "2016-13-45T99:00Z", ""])
        | st.datetimes().map(lambda d: d.isoformat() + "Z")
        | st.text(max_size=40),
        "lat": st.floats(allow_nan=False) | st.floats(51.2, 51.8) | st.text(max_size=5),
        "lon": st.floats(allow_nan=False) | st.floats(-0.5, 0.3),
        "easting": st.floats(allow_nan=False) | st.floats(500_000, 560_000),
        "northing": st.floats(allow_nan=False) | st.floats(160_000, 200_000),
        "category": st.sampled_from(["red1", "green4", "C2", "red9", ""]) | st.integers(),
        "chief_complaint": st.none() | st.text(max_size=300),
        "status": st.sampled_from(["available", "on_scene", "asleep"]),
        "time": st.sampled_from(["2016-01-05T08:30:00Z", "1970-01-01T00:00:00Z", "2016-01-05"]),
    },
)


@settings(max_examples=300, deadline=None)
@given(st.one_of(JSON, PLAUSIBLE))
def test_any_json_is_a_call_or_our_error(body: object) -> None:
    try:
        c = call(body)
    except LiveInputError as err:
        assert err.field and str(err).startswith(err.field)
        return
    assert c.ccg is not None and c.call_time.tzinfo is not None and c.category


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["A1", "B7", ""]), st.one_of(JSON, PLAUSIBLE))
def test_any_json_is_a_status_or_our_error(vehicle: str, body: object) -> None:
    try:
        u = status(vehicle, body)
    except LiveInputError as err:
        assert err.field and str(err).startswith(err.field)
        return
    assert u.vehicle_id in FLEET and (u.status != "available" or np.isfinite(u.lat))


def _positions(ids: list[str], lat: list[float], lon: list[float]) -> IdlePositions:
    return IdlePositions(ids, ["AEU"] * len(ids), np.array(lat), np.array(lon), np.zeros(len(ids)))


def _reported(vehicle: str, state: str, lat: float = float("nan"), lon: float = float("nan")) -> Reported:
    return Reported(StatusUpdate(vehicle, pd.Timestamp("2016-01-05T08:00Z"), state, lat, lon), jobs_done=2)


def test_the_live_fleet_is_what_vehicles_reported_and_the_estimate_for_the_rest() -> None:
    estimate = _positions(
        ["E1", "E2", "R1", "R2"], [51.50, 51.51, 51.50, 51.50], [-0.12, -0.12, -0.12, -0.12]
    )
    reported = {
        "R1": _reported("R1", "on_scene"),  # busy: not bidding, whatever the estimate says
        "R2": _reported("R2", "available", 51.5005, -0.12),  # where it says it is
        "R3": _reported("R3", "available", 51.7, -0.12),  # too far
        "R4": _reported("R4", "available"),  # no place: cannot bid
    }
    idle, source = live_bidders(estimate, reported, {"R2": "FRU"}, 51.5, -0.12, 2_000)
    assert idle.vehicle_id == ["E1", "R2", "E2"] and source == ["estimated", "reported", "estimated"]
    assert idle.vehicle_type == ["?", "FRU", "?"]
    assert idle.lat[1] == 51.5005 and list(idle.distance_m) == sorted(idle.distance_m)


def test_a_call_without_reports_gets_the_fastest_vehicle_in_london(
    demo: Dataset, engine: RoutingEngine
) -> None:
    """However far: every idle vehicle of London timed one by one, the recommendation is the fastest (the study's
    weights: travel time alone), and never slower than the study's 20 km² circle's choice."""
    ev = CallEvaluator(demo, engine, coverage=True)
    inc = demo.incidents[demo.incidents["category"].isin(["red1", "red2"])].iloc[200:260]
    compared = beyond = 0
    for row in inc.itertuples(index=False):
        replayed = ev.evaluate(str(row.incident_id))
        live = LiveCall(
            "L-" + str(row.incident_id),
            row.call_time,
            float(row.lat),
            float(row.lon),
            str(row.category),
            None,
            row.ccg,
        )
        detail = recommend(ev, live, {})
        everyone = ev.idle.at(row.call_time, float(row.lat), float(row.lon), area_km2=30_000)
        times = ev.router.many_to_one(
            engine.net.on_road(everyone.lat, everyone.lon),
            engine.snap([float(row.lat)], [float(row.lon)]),
            depart=row.call_time.to_pydatetime(),
        )
        assert detail["winner"] is not None and len(detail["bidders"]) <= len(everyone)
        assert detail["winner"]["travel_s"] == pytest.approx(min(times), abs=0.06)
        if replayed.winner_vehicle is not None:
            assert detail["winner"]["travel_s"] <= round(replayed.winner_travel_s, 1)
            compared += 1
        beyond += replayed.winner_vehicle is None or detail["winner"]["vehicle_id"] != replayed.winner_vehicle
        rec = recommendation(detail, pd.Timestamp("2026-12-18T12:00Z"))
        if rec is not None:
            assert rec["eta_s"] == detail["winner"]["travel_s"]
            assert rec["bids"][0]["vehicle_id"] == detail["winner"]["vehicle_id"]
            # how sure: the bundled blue-light profile carries a spread fitted to real journeys
            assert rec["eta_p90_s"] > rec["eta_s"] and 0 <= rec["p_within_target"] <= 1
            assert rec["bids"][0]["eta_p90_s"] == rec["eta_p90_s"]
            assert all(0 <= b["p_within_target"] <= 1 for b in rec["bids"])
            assert sum(f["contribution"] or 0 for f in rec["bids"][0]["factors"].values()) == pytest.approx(
                rec["bids"][0]["bid"], abs=0.3
            )
    assert compared >= 30 and beyond >= 5  # calls the circle had no bidder for, or a slower one


def test_a_reported_vehicle_at_the_door_wins_and_busy_ones_do_not_bid(
    demo: Dataset, engine: RoutingEngine
) -> None:
    ev = CallEvaluator(demo, engine)
    red = demo.incidents[demo.incidents["category"] == "red1"]
    row = next(r for r in red.iloc[300:].itertuples(index=False) if ev.evaluate(r.incident_id).n_bidders >= 2)
    live = LiveCall("L-door", row.call_time, float(row.lat), float(row.lon), "red1", None, row.ccg)
    before = recommend(ev, live, {})
    assert len(before["bidders"]) >= 2
    busy = {b["vehicle_id"]: _reported(b["vehicle_id"], "dispatched") for b in before["bidders"]}
    door = next(v for v in demo.vehicles["vehicle_id"] if v not in busy)
    reported = {**busy, door: _reported(door, "available", float(row.lat) + 0.0003, float(row.lon))}
    after = recommend(ev, live, reported)
    assert [b["vehicle_id"] for b in after["bidders"]] == [door]
    assert after["winner"] is not None and after["winner"]["vehicle_id"] == door


def test_null_only_when_no_vehicle_in_london_is_free(demo: Dataset, engine: RoutingEngine) -> None:
    """The only free vehicle is 15 km away, far outside the study's circle: it is recommended. None free: None."""
    ev = CallEvaluator(demo, engine)
    row = demo.incidents[demo.incidents["category"] == "red1"].iloc[0]
    live = LiveCall("L-far", row.call_time, float(row.lat), float(row.lon), "red1", None, row.ccg)
    busy = {str(v): _reported(str(v), "off_duty") for v in demo.vehicles["vehicle_id"]}
    far = str(demo.vehicles["vehicle_id"].iloc[0])
    towards_centre = 0.135 if float(row.lat) < 51.5074 else -0.135  # 15 km, and inside London
    reported = {**busy, far: _reported(far, "available", float(row.lat) + towards_centre, float(row.lon))}
    detail = recommend(ev, live, reported)
    assert detail["winner"] is not None and detail["winner"]["vehicle_id"] == far
    assert recommendation(detail, pd.Timestamp("2026-12-18T12:00Z")) is not None
    nobody = recommend(ev, live, busy)
    assert nobody["winner"] is None and nobody["bidders"] == []
    assert recommendation(nobody, pd.Timestamp("2026-12-18T12:00Z")) is None
