from __future__ import annotations

import dataclasses
import shutil
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from core.coords import haversine_m
from core.errors import ConfigError
from core.io.dataset import read_dataset
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.idle import SWEPT_AHEAD_S, IdleFleet
from tests.conftest import DATA

HORNSEY = (51.5904, -0.1097)
ROYAL_FREE = (51.5532, -0.1654)
BANK = (51.5155, -0.0922)
I1 = (51.58, -0.11)


def utc(hh: int, mm: int, ss: int = 0) -> datetime:
    return datetime(2016, 1, 4, hh, mm, ss, tzinfo=UTC)  # January: London time is UTC


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    """The tiny data set, with A1's second job dispatched from Hornsey station (so its idle route is a real one)."""
    folder = tmp_path_factory.mktemp("idle") / "tiny"
    shutil.copytree(DATA / "datasets" / "tiny", folder)
    r = pd.read_csv(folder / "responses.csv", dtype=str, keep_default_na=False)
    r.loc[2, ["dispatch_lat", "dispatch_lon"]] = [str(HORNSEY[0]), str(HORNSEY[1])]
    r.to_csv(folder / "responses.csv", index=False)
    return read_dataset(folder)


@pytest.fixture(scope="module")
def idle(engine: RoutingEngine, tiny: Dataset) -> IdleFleet:
    """The study's model: uniformly along the route to the next dispatch."""
    return IdleFleet(tiny, engine, model="interpolate")


@pytest.fixture(scope="module")
def home(engine: RoutingEngine, tiny: Dataset) -> IdleFleet:
    """Home then wait, with A1's second job sent at 09:51 (longer than its 22-minute civilian drive home)."""
    r = tiny.responses.copy()
    r.loc[2, "dispatch_time"] = pd.Timestamp("2016-01-04 09:51", tz="UTC")
    return IdleFleet(dataclasses.replace(tiny, responses=r), engine, model="home-then-wait")


def along(
    engine: RoutingEngine, a: tuple[float, float], b: tuple[float, float], when: datetime
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    pts = engine.snap([a[0], b[0]], [a[1], b[1]])
    route = engine.router("civilian").route(pts[0], pts[1], depart=when)
    cum = np.concatenate(
        [[0], np.cumsum(haversine_m(route.lat[:-1], route.lon[:-1], route.lat[1:], route.lon[1:]))]
    )
    return route.lat, route.lon, cum, route.travel_time_s


def where(
    idle: IdleFleet, when: datetime, vehicle: str, near: tuple[float, float] = HORNSEY
) -> tuple[float, float] | None:
    found = idle.at(when, *near, area_km2=2000)
    return next(
        ((la, lo) for v, la, lo in zip(found.vehicle_id, found.lat, found.lon, strict=True) if v == vehicle),
        None,
    )


def test_between_jobs_at_the_elapsed_share_of_the_route(engine: RoutingEngine, idle: IdleFleet) -> None:
    # A1 clears at the Royal Free at 09:10 and is next dispatched at Hornsey at 09:31: at 09:20:30 it is halfway
    lat, lon, cum, _ = along(engine, ROYAL_FREE, HORNSEY, utc(9, 10))
    expect = np.interp(cum[-1] / 2, cum, lat), np.interp(cum[-1] / 2, cum, lon)
    got = where(idle, utc(9, 20, 30), "A1")
    assert got is not None and haversine_m(*got, *expect) < 1.0
    # a quarter of the way at 09:15:15
    got = where(idle, utc(9, 15, 15), "A1")
    quarter = np.interp(cum[-1] / 4, cum, lat), np.interp(cum[-1] / 4, cum, lon)
    assert got is not None and haversine_m(*got, *quarter) < 1.0


def test_before_the_first_job_and_while_busy(idle: IdleFleet) -> None:
    assert where(idle, utc(7, 30), "A1") == pytest.approx(HORNSEY)  # where it was first dispatched
    assert where(idle, utc(7, 30), "F1") == pytest.approx(BANK)
    assert where(idle, utc(8, 30), "A1") is None  # on I1 from 08:01:30 to 09:10
    assert where(idle, utc(8, 30), "F1") is None


def test_home_then_wait_drives_home_at_the_routes_pace_then_waits(
    engine: RoutingEngine, home: IdleFleet
) -> None:
    # A1 clears at the Royal Free at 09:10 and is next dispatched at 09:51: home to Hornsey at the route's pace
    lat, lon, cum, duration = along(engine, ROYAL_FREE, HORNSEY, utc(9, 10))
    assert duration < 35 * 60  # home before 09:45: then it waits there
    got = where(home, utc(9, 10) + pd.Timedelta(seconds=duration / 2), "A1")
    expect = np.interp(cum[-1] / 2, cum, lat), np.interp(cum[-1] / 2, cum, lon)
    assert got is not None and haversine_m(*got, *expect) < 1.0
    waiting = where(home, utc(9, 45), "A1")
    assert waiting is not None and haversine_m(*waiting, *HORNSEY) < 300
    # before its first job a vehicle is at its station, not where it was first dispatched
    assert where(home, utc(7, 30), "F1") == pytest.approx(BANK)


def test_the_models_differ_only_between_jobs(idle: IdleFleet, home: IdleFleet) -> None:
    for when in (utc(8, 50), utc(12, 0), utc(23, 0)):  # after F1's last job, and after A1's
        a, b = idle.everywhere(when), home.everywhere(when)
        assert a.vehicle_id == b.vehicle_id
        np.testing.assert_allclose(a.lat, b.lat)
    assert where(idle, utc(9, 20, 30), "A1") != where(home, utc(9, 20, 30), "A1")


def test_an_unknown_idle_model_is_refused(engine: RoutingEngine, tiny: Dataset) -> None:
    with pytest.raises(ConfigError, match="idle model 'nearest'"):
        IdleFleet(tiny, engine, model="nearest")


def test_the_neighbourhood_as_a_box(idle: IdleFleet) -> None:
    # Bank is 8.4 km from Hornsey: 1.3 km east, 8.3 km south; out of a 20 km² circle, inside a 20 x 20 km box
    assert idle.at(utc(7, 30), *HORNSEY).vehicle_id == ["A1"]
    assert idle.at(utc(7, 30), *HORNSEY, box_km=20).vehicle_id == ["A1", "F1"]
    assert idle.at(utc(7, 30), *HORNSEY, box_km=16).vehicle_id == [
        "A1"
    ]  # 8.3 km south: out of an 8 km half-side


def test_after_the_last_job_it_drives_home(engine: RoutingEngine, idle: IdleFleet) -> None:
    # F1 clears at I1 at 08:40 with no later job: home to Bank along the route at the route's own speed
    lat, lon, cum, duration = along(engine, I1, BANK, utc(8, 40))
    halfway = utc(8, 40) + pd.Timedelta(seconds=duration / 2)
    got = where(idle, halfway, "F1")
    expect = np.interp(cum[-1] / 2, cum, lat), np.interp(cum[-1] / 2, cum, lon)
    assert got is not None and haversine_m(*got, *expect) < 1.0
    home = where(idle, utc(8, 40) + pd.Timedelta(seconds=duration + 60), "F1")
    assert home is not None and haversine_m(*home, *BANK) < 300  # at the station (its snapped node)


def test_shifts_and_the_neighbourhood(idle: IdleFleet) -> None:
    assert where(idle, utc(20, 0), "A1") is None  # A1 works 07-19
    assert where(idle, utc(20, 0), "F1") is not None  # F1 has no shift given: always counted
    near = idle.at(utc(7, 30), *HORNSEY)  # 20 km2: a 2.52 km circle
    assert near.vehicle_id == ["A1"] and near.distance_m[0] < 1.0
    both = idle.at(utc(7, 30), *HORNSEY, area_km2=400)  # 11 km: Bank (8.4 km) too, nearest first
    assert both.vehicle_id == ["A1", "F1"] and both.vehicle_type == ["AEU", "FRU"]


def test_a_data_set_without_responses_has_every_vehicle_at_its_station(engine: RoutingEngine) -> None:
    ds = read_dataset(DATA / "datasets" / "tiny")
    empty = type(ds)(ds.incidents, ds.responses.iloc[0:0], ds.vehicles, ds.stations, ds.hospitals, ds.meta)
    found = IdleFleet(empty, engine).at(utc(12, 0), *HORNSEY, area_km2=400)
    assert found.vehicle_id == ["A1", "F1"]
    assert (found.lat[0], found.lon[0]) == pytest.approx(HORNSEY) and (
        found.lat[1],
        found.lon[1],
    ) == pytest.approx(BANK)


def test_time_units_do_not_change_the_estimate(engine: RoutingEngine) -> None:
    # pandas reads Parquet times as microseconds and CSV times as nanoseconds: the fleet must not care
    ds = read_dataset(DATA / "datasets" / "tiny")
    as_us = {c: ds.responses[c].dt.as_unit("us") for c in ("dispatch_time", "arrival_time", "clear_time")}
    micro = IdleFleet(type(ds)(**{**ds.__dict__, "responses": ds.responses.assign(**as_us)}), engine)
    nano = IdleFleet(ds, engine)
    for when in (utc(9, 20), utc(12, 0), utc(23, 0)):
        a, b = nano.at(when, *HORNSEY, area_km2=2000), micro.at(when, *HORNSEY, area_km2=2000)
        assert a.vehicle_id == b.vehicle_id
        np.testing.assert_allclose(a.lat, b.lat)
        np.testing.assert_allclose(a.lon, b.lon)


def test_prepared_intervals_answer_the_same(engine: RoutingEngine) -> None:
    ds = read_dataset(DATA / "datasets" / "tiny")
    prepared, lazy = IdleFleet(ds, engine), IdleFleet(ds, engine)
    routed = prepared.prepare(utc(0, 0), utc(23, 59))
    assert routed > 0 and prepared.prepare(utc(0, 0), utc(23, 59)) == 0  # once only
    for when in (utc(9, 20), utc(12, 0), utc(23, 0)):
        a, b = prepared.at(when, *HORNSEY, area_km2=2000), lazy.at(when, *HORNSEY, area_km2=2000)
        assert a.vehicle_id == b.vehicle_id
        np.testing.assert_allclose(a.lat, b.lat)
        np.testing.assert_allclose(a.lon, b.lon)


def test_a_job_stood_down_in_the_second_it_was_sent_keeps_the_vehicle_busy(
    engine: RoutingEngine, tmp_path: Path
) -> None:
    """A diversion within one second: sent (to I1 too, say) and stood down at 08:01:30, then on I1 until 09:10.

    The two rows share a dispatch time, in either order in the file; the record is valid and A1 is busy at 08:30
    (ordered by dispatch alone, the zero-length job came second and A1 looked idle from 08:01:30).
    """
    folder = tmp_path / "tiny"
    shutil.copytree(DATA / "datasets" / "tiny", folder)
    r = pd.read_csv(folder / "responses.csv", dtype=str, keep_default_na=False)
    stood_down = r.iloc[[1]].assign(
        arrival_time="", clear_time="2016-01-04T08:01:30", conveyed="0", hospital_id="", first_responder="0"
    )
    for rows in ([r.iloc[:2], stood_down, r.iloc[2:]], [r.iloc[:1], stood_down, r.iloc[1:]]):
        pd.concat(rows).to_csv(folder / "responses.csv", index=False)
        fleet = IdleFleet(read_dataset(folder), engine)  # read_dataset validates: no "two jobs at once"
        assert where(fleet, utc(8, 30), "A1") is None


def test_routes_dropped_from_a_full_cache_are_routed_again_the_same(
    engine: RoutingEngine, demo: Dataset, monkeypatch: pytest.MonkeyPatch
) -> None:
    import core.study.idle
    from core.study.calls import calls_fingerprint
    from core.study.evaluation import CallEvaluator

    calls = demo.incidents[demo.incidents["category"].isin(["red1", "red2"])]["incident_id"].tolist()[:400]
    roomy = CallEvaluator(demo, engine)
    kept = roomy.evaluate_many(calls)
    monkeypatch.setattr(core.study.idle, "ROUTES_KEPT", 20)
    small = CallEvaluator(demo, engine)
    again = small.evaluate_many(calls + calls[:50])  # the first calls again, their routes long dropped
    assert len(small.idle._routes) <= 20 < len(roomy.idle._routes)  # routes were dropped, and asked for again
    assert calls_fingerprint(again.iloc[:400]) == calls_fingerprint(kept)
    assert calls_fingerprint(again.iloc[400:].reset_index(drop=True)) == calls_fingerprint(kept.iloc[:50])


@pytest.fixture(scope="module")
def demo_fleet(engine: RoutingEngine, demo: Dataset) -> IdleFleet:
    return IdleFleet(demo, engine)


def demo_calls(demo: Dataset, n: int, seed: int) -> pd.DataFrame:
    return demo.incidents.sample(n, random_state=seed)


def test_a_batch_of_calls_gets_what_each_call_gets_alone(demo_fleet: IdleFleet, demo: Dataset) -> None:
    calls = demo_calls(demo, 120, 1)
    for box in (None, 6.0):
        batch = demo_fleet.at_many(calls["call_time"].array, calls["lat"], calls["lon"], box_km=box)
        assert len(batch) == len(calls)
        for k, (_, c) in enumerate(calls.iterrows()):
            alone, together = demo_fleet.at(c["call_time"], c["lat"], c["lon"], box_km=box), batch.of(k)
            assert alone.vehicle_id == together.vehicle_id
            np.testing.assert_array_equal(alone.distance_m, together.distance_m)
    assert sum(len(batch.of(k)) for k in range(len(calls))) > 100  # the calls had bidders to compare


def test_travel_times_from_the_sweeps_are_the_routes_to_the_bit(
    demo_fleet: IdleFleet, engine: RoutingEngine
) -> None:
    """An interval's duration (many-to-one, grouped by band and station) is its route's travel time."""
    iv = demo_fleet.iv
    ids = np.flatnonzero(iv.kind != 0)[::97]
    got = demo_fleet._durations(ids)
    router = engine.router("civilian")
    for i, d in zip(ids[:60], got[:60], strict=False):
        ends = engine.snap([iv.from_lat[i], iv.to_lat[i]], [iv.from_lon[i], iv.to_lon[i]])
        assert d == router.route(ends[0], ends[1], depart=int(iv.depart_hour[i])).travel_time_s
    # and the bound on each route's length holds
    for i in ids[:60]:
        assert demo_fleet._route(int(i)).cum_m[-1] <= iv.reach_m[i] + 1e-6


def test_the_routes_swept_ahead_of_a_query_get_their_own_times(engine: RoutingEngine, demo: Dataset) -> None:
    """A query also times the routes on the road in the day after its calls, each as its route has it."""
    fleet = IdleFleet(demo, engine)
    iv = fleet.iv
    asked = np.flatnonzero((iv.kind != 0) & np.isfinite(iv.start))[:5]
    t = iv.start[asked] + 1.0
    fleet._durations(asked, t)
    ahead = np.setdiff1d(np.flatnonzero(~np.isnan(iv.duration)), asked)
    assert len(ahead) > 100 and iv.start[ahead].max() > t.max()  # routes after the calls were timed ...
    assert (iv.end[ahead] >= t.min() - 3600).all()  # ... only those on the road in the hours of the window
    assert (iv.start[ahead] < t.max() + SWEPT_AHEAD_S + 3600).all()
    router = engine.router("civilian")
    for i in ahead[:: max(1, len(ahead) // 40)]:
        ends = engine.snap([iv.from_lat[i], iv.to_lat[i]], [iv.from_lon[i], iv.to_lon[i]])
        assert iv.duration[i] == router.route(ends[0], ends[1], depart=int(iv.depart_hour[i])).travel_time_s
        assert fleet._route(int(i)).cum_m[-1] <= iv.reach_m[i] + 1e-6


def test_a_vehicle_left_unplaced_is_truly_out_of_reach(demo_fleet: IdleFleet, demo: Dataset) -> None:
    """The bounds that skip placing (and routing) a vehicle on the road never skip one within the radius."""
    calls = demo_calls(demo, 300, 2)
    t = np.array([c.timestamp() for c in calls["call_time"]])
    iv = demo_fleet.iv
    skipped = placed = 0
    for radius in (2523.0, 6000.0):
        for k in range(len(calls)):
            ids = np.flatnonzero((iv.start <= t[k]) & (t[k] < iv.end) & (iv.kind != 0))
            when = np.full(len(ids), t[k])
            lat, lon = np.full(len(ids), calls["lat"].iloc[k]), np.full(len(ids), calls["lon"].iloc[k])
            bounded = demo_fleet._positions(ids, when, near=(lat, lon, radius))
            exact = demo_fleet._positions(ids, when)
            out = np.isnan(bounded[0])
            assert (haversine_m(lat[out], lon[out], exact[0][out], exact[1][out]) > radius).all()
            np.testing.assert_array_equal(bounded[0][~out], exact[0][~out])
            skipped, placed = skipped + int(out.sum()), placed + int((~out).sum())
    assert skipped > 1000 and placed > 100  # both branches were exercised
