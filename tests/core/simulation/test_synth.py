from __future__ import annotations

import json
import re
from datetime import date, timedelta
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from core.errors import ConfigError
from core.io.dataset import read_dataset, write_dataset
from core.records.incidents import Dataset
from core.records.kpis import response_times, summarise
from core.routing.engine import RoutingEngine
from core.simulation.synth import generate_dataset, read_synth_config

START = date(2016, 10, 30)  # a Sunday, when the clocks go back: 25 local hours


@pytest.fixture(scope="module")
def two_days(engine: RoutingEngine) -> Dataset:
    return generate_dataset(engine, start=START, days=2, seed=7)


TWO_DAYS = "73d87a81914cf978"
""":meth:`Dataset.fingerprint` of the two days of :func:`two_days` (seed 7), as calibration round 17 generates them.
Speed work must keep it (issue 36); a change that must alter the world changes it here, in its own commit, saying
why."""


def test_two_generated_days_are_what_they_were_before_the_speed_work(two_days: Dataset) -> None:
    assert two_days.fingerprint() == TWO_DAYS


def test_one_handling_spread_for_every_category_is_still_read(tmp_path: Path) -> None:
    doc = json.loads(Path(str(resources.files("core") / "data" / "synth" / "london_2016.json")).read_text())
    doc["job_cycle"]["call_handling_sigma"] = 0.6
    (tmp_path / "c.json").write_text(json.dumps(doc))
    assert set(read_synth_config(tmp_path / "c.json").job_cycle["call_handling_sigma"].values()) == {0.6}


def test_deterministic_for_a_seed(engine: RoutingEngine, two_days: Dataset) -> None:
    again = generate_dataset(engine, start=START, days=2, seed=7)
    for table in ("incidents", "responses", "vehicles", "stations", "hospitals"):
        pd.testing.assert_frame_equal(again.table(table), two_days.table(table), obj=table)
    other = generate_dataset(engine, start=START, days=1, seed=8)
    assert not other.incidents["lat"].head(50).equals(two_days.incidents["lat"].head(50))


def test_labelled_synthetic_with_its_seed(two_days: Dataset) -> None:
    assert two_days.meta.synthetic and two_days.meta.seed == 7
    assert "SYNTHETIC" in two_days.meta.label and "OpenStreetMap" in two_days.meta.attribution


def test_no_vehicle_in_two_jobs_and_times_in_order(two_days: Dataset) -> None:
    r = two_days.responses.sort_values(["vehicle_id", "dispatch_time"])
    same = r["vehicle_id"].to_numpy()[1:] == r["vehicle_id"].to_numpy()[:-1]
    assert (r["dispatch_time"].to_numpy()[1:][same] >= r["clear_time"].to_numpy()[:-1][same]).all()
    went = r["arrival_time"].notna()  # else stood down on the way (diverted to a more urgent call)
    assert (r["dispatch_time"] <= r["clear_time"]).all() and (r["arrival_time"] <= r["clear_time"])[
        went
    ].all()
    assert (r["dispatch_time"] <= r["arrival_time"])[went].all() and 0 < (~went).sum() < 0.2 * len(r)
    call = r["incident_id"].map(two_days.incidents.set_index("incident_id")["call_time"])
    assert (r["dispatch_time"] >= call).all()
    assert set(r["vehicle_id"]) <= set(two_days.vehicles["vehicle_id"])
    assert set(two_days.vehicles["home_station_id"]) <= set(two_days.stations["station_id"])
    assert r.loc[r["conveyed"].astype(bool), "vehicle_type"].eq("AEU").all()
    assert r.loc[r["conveyed"].astype(bool), "hospital_id"].notna().all()
    # one first responder per attended incident, and it is the earliest dispatch
    first = r[r["first_responder"].astype(bool)]
    assert first["incident_id"].is_unique and set(first["incident_id"]) == set(r["incident_id"])
    earliest = r.groupby("incident_id")["dispatch_time"].min()
    assert (first.set_index("incident_id")["dispatch_time"] == earliest.reindex(first["incident_id"])).all()


def test_fru_first_then_aeu(two_days: Dataset) -> None:
    r = two_days.responses
    both = r.groupby("incident_id")["vehicle_type"].agg(set)
    both = both[both.map(lambda s: s == {"AEU", "FRU"})].index
    assert len(both) > 500
    sub = r[r["incident_id"].isin(both)]
    first = sub[sub["first_responder"].astype(bool)]["vehicle_type"].value_counts(normalize=True)
    assert first["FRU"] > 0.8


def test_volumes_within_calibration_bands(two_days: Dataset) -> None:
    cfg = read_synth_config()
    inc, r = two_days.incidents, two_days.responses
    local = inc["call_time"].dt.tz_convert("Europe/London")
    per_day = local.dt.date.value_counts()
    expected = cfg.demand.incidents_per_day * cfg.demand.month_factor[9]  # October (the 31st is November's)
    assert (per_day.between(0.85 * expected, 1.2 * expected)).all(), per_day
    share_a = inc["category"].isin(["red1", "red2"]).mean()
    assert abs(share_a - 0.40) < 0.03
    arrived = r[
        "arrival_time"
    ].notna()  # responses per incident as published: vehicles that reached the scene
    # the rest were stood down: the 2016 rule sends the nearest of either type, then an ambulance, and diversion
    # stands one dispatch in six down on the way
    assert 1.2 < arrived.sum() / len(inc) < 1.5 and len(r) / len(inc) < 1.9
    a = summarise(response_times(two_days))["A"]
    assert 0.55 < a.within_target < 0.78 and 360 < a.mean_s < 560
    # 04:00 is quieter than 11:00, every day
    by_hour = local.dt.hour.value_counts()
    assert by_hour[4] < 0.6 * by_hour[11]


def test_clock_change_day_has_25_hours_of_calls(two_days: Dataset) -> None:
    local = two_days.incidents["call_time"].dt.tz_convert("Europe/London")
    sunday = local[local.dt.date == START]
    assert sunday.dt.hour.value_counts()[1] > 1.5 * np.median(
        sunday.dt.hour.value_counts()
    )  # 01:00 happens twice


def test_locations_on_the_100_m_grid_inside_london(two_days: Dataset) -> None:
    from core.coords import to_bng

    x, y = to_bng(two_days.incidents["lat"], two_days.incidents["lon"])
    assert np.abs(x - np.round(x, -2)).max() < 1.0 and np.abs(y - np.round(y, -2)).max() < 1.0
    assert two_days.incidents["ccg"].notna().all() and two_days.incidents["ccg"].nunique() == 32


def test_written_data_validates(tmp_path: Path, two_days: Dataset) -> None:
    write_dataset(two_days, tmp_path / "out")
    back = read_dataset(tmp_path / "out")
    assert len(back.responses) == len(two_days.responses)
    assert back.meta.synthetic and back.meta.seed == 7


def test_bundled_demo_is_a_valid_synthetic_week() -> None:
    from core.io.dataset import bundled_demo_path
    from core.simulation.synth.demo_week import median_week

    ds = read_dataset(bundled_demo_path())
    assert ds.meta.synthetic and len(ds.days()) == 7
    assert ds.meta.seed is not None
    assert ds.days()[0] == median_week(2016, ds.meta.seed).start  # bundled by the rule, not by hand
    assert ds.shifts is not None and ds.escalation is not None and "chief_complaint_time" in ds.incidents


def test_require_days_says_how_to_generate(two_days: Dataset) -> None:
    from core.errors import DataError

    two_days.require_days(START, date(2016, 10, 31), what="replay")
    with pytest.raises(
        DataError, match=r"12M-1C needs 366 days .* bluelight generate --start 2016-01-01 --days 366"
    ):
        two_days.require_days(date(2016, 1, 1), date(2016, 12, 31), what="condition 12M-1C")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["fleet"].pop("aeu_units"), "field 'fleet.aeu_units': missing"),
        (lambda d: d["demand"].update(jitter_m="far"), "field 'demand.jitter_m': malformed"),
        (lambda d: d["fleet"]["shifts"][0].pop("hours"), "field 'fleet.shifts[0].hours': missing"),
        (lambda d: d["fleet"].update(aeu_units=-5), "field 'fleet.aeu_units': negative (-5)"),
        (
            lambda d: d["job_cycle"]["convey_probability"].update(red1=1.2),
            "field 'job_cycle.convey_probability.red1': a share or probability, so at most 1",
        ),
        (lambda d: d["plans"]["green4"].update(aeu=3), "field 'plans.green4.aeu': a share or probability"),
        (
            lambda d: d["stack"].update(welfare_cancel_share=1.5),
            "field 'stack.welfare_cancel_share': a share",
        ),
        (lambda d: d["fleet"].update(off_road_share=-0.1), "field 'fleet.off_road_share': negative"),
        (
            lambda d: d["job_cycle"].update(handover_median_s=0),
            "field 'job_cycle.handover_median_s': must be positive: the handover distribution needs support",
        ),
        (
            lambda d: d["job_cycle"].update(handover_by_hour=[0.0] * 24),
            "field 'job_cycle.handover_by_hour': 24",
        ),
        (
            lambda d: d["job_cycle"].update(handover_by_hour=[1.0] * 23),
            "field 'job_cycle.handover_by_hour': 24",
        ),
        (lambda d: d["stack"].update(divert_up_to="purple"), "field 'stack.divert_up_to': 'purple' is not a"),
        (lambda d: d["stack"]["reach_km"].update(green4=0), "field 'stack': stack reach"),
        (lambda d: d["stack"].update(welfare_cancel_share=0.6, welfare_upgrade_share=0.6), "field 'stack'"),
        (lambda d: d["demand"]["surge_days"].update({"01-01": [2.0]}), "field 'demand.surge_days': 24"),
        (
            lambda d: d["fleet"].update(roster_follows_demand="false"),
            "field 'fleet.roster_follows_demand': true or false, not 'false'",
        ),
        (
            lambda d: d["plans"]["green2"].update(bicycle=0.0),
            "field 'plans.green2.bicycle': unknown plan type",
        ),
        (
            lambda d: d["plans"]["green2"].update(aeu=0.5),
            "field 'plans.green2': the shares add up to 0.55, not 1",
        ),
        (lambda d: d["plans"].pop("red1"), "field 'plans': no plan for red1"),
        (
            lambda d: d["fleet"]["shifts"][1].update(share=0.5),
            "field 'fleet.shifts[].share': the shares add up",
        ),
        (
            lambda d: d["fleet"]["shifts"][0].update(hours=30),
            "field 'fleet.shifts[0]': a start hour 0-23 and 1-24",
        ),
        (lambda d: d["dispatch"].update(second_unit=["red9"]), "field 'dispatch.second_unit': red9 is not a"),
        (
            lambda d: d["stack"].update(cars_lower_if_no_category_a=1),
            "'stack.cars_lower_if_no_category_a': true",
        ),
        (
            lambda d: d["reap"]["levels"][2].update(stack_calls=10),
            "field 'reap': REAP rules: the triggers must rise",
        ),
        (lambda d: d["reap"]["levels"][1].update(level=5), "field 'reap.levels[1].level': levels run 1, 2"),
        (lambda d: d["reap"].update(hold_from="amber"), "field 'reap.hold_from': 'amber' is not a category"),
        (
            lambda d: d["reap"].update(hold_max_minutes=0),
            "field 'reap': REAP rules: the longest hold must be",
        ),
        (lambda d: d["reap"].update(hold_max_minutes="long"), "'reap.hold_max_minutes'"),
        (
            lambda d: d["reap"]["levels"][3].pop("oldest_wait_minutes"),
            "'reap.levels[3].oldest_wait_minutes': missing",
        ),
        (
            lambda d: d["job_cycle"]["call_handling_sigma"].pop("green3"),
            "field 'job_cycle.call_handling_sigma': one value per category, missing green3",
        ),
        (
            lambda d: d["job_cycle"].update(call_handling_median_s=240),
            "field 'job_cycle.call_handling_median_s': one value per category, missing red1",
        ),
    ],
)
def test_a_calibration_file_error_names_the_field(tmp_path: Path, edit: Any, message: str) -> None:
    doc = json.loads(Path(str(resources.files("core") / "data" / "synth" / "london_2016.json")).read_text())
    edit(doc)
    (tmp_path / "c.json").write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=re.escape(message)):
        read_synth_config(tmp_path / "c.json")


def _waiting(ds: Dataset, local_day: str, hours: range) -> float:
    """Mean calls waiting for a first vehicle over those London hours of that day (the record's stack)."""
    from core.records.incidents import first_sent
    from core.records.kpis import calls_waiting

    sent = ds.incidents["incident_id"].map(first_sent(ds.responses).set_index("incident_id")["dispatch_time"])
    start = pd.Timestamp(f"{local_day} {hours.start:02d}:00", tz="Europe/London")
    at = pd.date_range(start, start + pd.Timedelta(hours=len(hours)), freq="min", inclusive="left")
    return float(calls_waiting(ds.incidents["call_time"], sent, at).mean())


def test_new_years_night_grows_the_stack_and_it_recovers(engine: RoutingEngine) -> None:
    ds = generate_dataset(engine, start=date(2016, 1, 1), days=2, seed=5)
    local = ds.incidents["call_time"].dt.tz_convert("Europe/London")
    small_hours = local.dt.hour < 5
    first, second = local.dt.day == 1, local.dt.day == 2
    assert (small_hours & first).sum() > 1.7 * (small_hours & second).sum()  # the surge, as configured
    peak = _waiting(ds, "2016-01-01", range(1, 5))
    assert peak > 1.4 * _waiting(
        ds, "2016-01-02", range(1, 5)
    )  # the stack grows with it (every night is long)
    evening = _waiting(ds, "2016-01-01", range(20, 24))  # and recovers the same day: by the evening, as usual
    assert evening < peak / 4 and evening < 1.5 * _waiting(ds, "2016-01-02", range(20, 24)) + 5


def test_a_heat_wave_scenario_is_more_calls_and_a_longer_stack(engine: RoutingEngine) -> None:
    day = {"start": date(2016, 7, 19), "days": 1, "seed": 9}
    usual = generate_dataset(engine, **day)
    hot = generate_dataset(engine, scenario="heatwave", **day)
    factor = read_synth_config().scenarios["heatwave"].demand_factor
    assert len(hot.incidents) == pytest.approx(factor * len(usual.incidents), rel=0.05)
    assert _waiting(hot, "2016-07-19", range(8, 20)) > _waiting(usual, "2016-07-19", range(8, 20))
    assert hot.meta.extra["scenario"] == "heatwave" and "scenario" not in usual.meta.extra
    with pytest.raises(ConfigError, match="no scenario 'ice-age'"):
        generate_dataset(engine, scenario="ice-age", **day)


def test_the_roster_follows_the_demand_forecast() -> None:
    """A January Monday gets more crews than an August Wednesday, in the ratio of their forecasts.

    Without the roster every day gets the same.
    """
    import dataclasses

    from core.dispatch.policy import VehicleType
    from core.io.geography import load_geography
    from core.io.reference import las_stations
    from core.simulation.synth.fleet import make_fleet

    config = read_synth_config()
    geo = load_geography()
    lat, lon = np.array([51.5, 51.45, 51.55]), np.array([-0.12, -0.2, 0.0])
    days = {"winter": date(2016, 1, 4), "summer": date(2016, 8, 3)}

    def crews(plan: Any, day: date) -> float:
        """Mean staffed AEU day shifts (07:00) over 40 seeds (the vacant ones left out)."""
        counts = []
        for seed in range(40):
            epoch = pd.Timestamp(day.isoformat(), tz="Europe/London").tz_convert("UTC")
            _, fleet = make_fleet(
                plan,
                las_stations(geo),
                geo,
                lat,
                lon,
                day,
                1,
                epoch,
                np.random.default_rng(seed),
                config.demand,
            )
            assert fleet.shift_vacant is not None  # the roster keeps its vacant shifts, marked
            seven = (
                np.isclose(fleet.shift_start_s, 7 * 3600)
                & (fleet.vtype[fleet.shift_vehicle] == VehicleType.AEU)
                & ~fleet.shift_vacant
            )
            counts.append(seven.sum())
        return float(np.mean(counts))

    assert config.fleet.roster_follows_demand
    winter, summer = (crews(config.fleet, d) for d in days.values())
    want = config.demand.forecast(days["winter"]) / config.demand.forecast(days["summer"])
    assert winter / summer == pytest.approx(want, rel=0.03) and want > 1.1
    flat = dataclasses.replace(config.fleet, roster_follows_demand=False)
    assert crews(flat, days["winter"]) == pytest.approx(crews(flat, days["summer"]), rel=0.03)


def test_the_demo_week_is_chosen_by_volume_and_the_count_is_the_generators(engine: RoutingEngine) -> None:
    """The rule's counts are exactly the Category A calls the generator makes, and the week the median one."""
    from core.simulation.synth.demand import category_a_by_day
    from core.simulation.synth.demo_week import median_week

    config = read_synth_config()
    for start, days, seed in ((date(2016, 3, 7), 2, 2016), (date(2016, 7, 4), 1, 9)):
        ds = generate_dataset(engine, start=start, days=days, seed=seed)
        local = ds.incidents["call_time"].dt.tz_convert("Europe/London").dt.date
        cat_a = ds.incidents["category"].isin(["red1", "red2"])
        made = [int((cat_a & (local == start + timedelta(days=d))).sum()) for d in range(days)]
        assert category_a_by_day(config, start, days, seed).tolist() == made
    week = median_week(2016, 2016, config)
    assert (
        len(week.year_weeks) == len(week.candidates) == 51
    )  # 26 Dec's week ends in 2017 and min(week.candidates) == date(2016, 1, 4)
    assert week.start.weekday() == 0 and week.category_a == week.candidates[week.start]
    assert week.median == float(np.median(list(week.year_weeks.values())))
    assert abs(week.category_a - week.median) == min(abs(c - week.median) for c in week.candidates.values())
    # generated alone, 4-10 January (the demo week before issue 34) is busier than nine in ten of the year's weeks
    assert week.candidates[date(2016, 1, 4)] > np.percentile(list(week.year_weeks.values()), 90)


def test_a_world_with_the_engines_real_errors_is_recorded_and_regenerated(
    engine: RoutingEngine, tmp_path: Path
) -> None:
    """``travel_error``: the same calls, drives drawn from the real journeys' spread; the record says so."""
    from core.simulation.synth.generate import truth_of

    day = {"start": date(2016, 3, 9), "days": 1, "seed": 4}
    plain = generate_dataset(engine, **day)
    erring = generate_dataset(engine, **day, travel_error="blue-light")
    assert erring.meta.extra["travel_error"] == "blue-light" and "travel_error" not in plain.meta.extra
    pd.testing.assert_frame_equal(plain.incidents, erring.incidents)  # the same calls
    assert not plain.responses["arrival_time"].equals(erring.responses["arrival_time"])
    write_dataset(erring, tmp_path / "erring")
    back = read_dataset(tmp_path / "erring")
    assert truth_of(back, engine) is not None  # generated again from its dataset.json, engine error included
    with pytest.raises(ConfigError, match="no spread to draw drive times from"):
        generate_dataset(engine, **day, travel_error="civilian")
