"""The closed-loop world of a data set: the record's calls, the configuration's dispatches, the true idle fleet."""

from __future__ import annotations

import dataclasses
from datetime import date

import pandas as pd
import pytest

from core.clock import LONDON_TZ
from core.closed_loop.comparison import Config
from core.closed_loop.replay_world import ClosedLoopWorld, world_tables
from core.errors import ConfigError, DataError
from core.records.incidents import Dataset
from core.records.kpis import response_times
from core.routing.engine import RoutingEngine
from core.simulation.model import DECIDED_BY
from core.simulation.synth import generate_dataset
from core.study.idle import shift_hours

CONFIG = "ssi/60s+compliance"
"""Epochs and a relocation that moves crews to posts that are not their stations: the truth is not the estimate."""


@pytest.fixture(scope="module")
def record(engine: RoutingEngine) -> Dataset:
    return generate_dataset(engine, start=date(2016, 1, 6), days=1, seed=3)


@pytest.fixture(scope="module")
def tables(engine: RoutingEngine, record: Dataset) -> tuple[pd.DataFrame, pd.DataFrame]:
    return world_tables(engine, record, Config.parse(CONFIG))


@pytest.fixture(scope="module")
def world(record: Dataset, tables: tuple[pd.DataFrame, pd.DataFrame]) -> ClosedLoopWorld:
    responses, moves = tables
    as_text = {
        c: responses[c].map(lambda t: None if pd.isna(t) else t.isoformat())
        for c in ("dispatch_time", "arrival_time", "clear_time")
    }
    return ClosedLoopWorld.read(record, CONFIG, responses.assign(**as_text), moves)  # as the workers store it


def test_the_world_answers_the_records_calls_with_its_own_dispatches(
    record: Dataset, tables: tuple[pd.DataFrame, pd.DataFrame], world: ClosedLoopWorld
) -> None:
    responses, moves = tables
    assert set(responses["incident_id"]) <= set(record.incidents["incident_id"])
    assert set(responses["decided_by"]) <= set(DECIDED_BY) and responses["decided_by"].notna().all()
    assert (responses["decided_by"] == "epoch").sum() > 0  # the epochs dispatched, not the record's model
    assert not responses[["incident_id", "vehicle_id", "dispatch_time"]].duplicated().any()
    # a different set of dispatches from the record's, on the same calls
    record_jobs = set(zip(record.responses["incident_id"], record.responses["vehicle_id"], strict=True))
    assert set(zip(responses["incident_id"], responses["vehicle_id"], strict=True)) != record_jobs
    # crews moved to posts, read back as the moves log says
    assert (moves["to_lat"] != moves["from_lat"]).any() and set(moves["vehicle_id"]) <= set(
        record.vehicles["vehicle_id"]
    )
    # each call's outcome in both worlds: the world's own response times and the record's
    out = world.outcome
    assert list(out.index) == record.incidents["incident_id"].tolist()
    theirs = response_times(record).set_index("incident_id")["response_s"]
    mine = response_times(world.data).set_index("incident_id")["response_s"]
    pd.testing.assert_series_equal(out["record_response_s"], theirs.reindex(out.index), check_names=False)
    pd.testing.assert_series_equal(out["response_s"], mine.reindex(out.index), check_names=False)
    first = world.data.responses.dropna(subset=["arrival_time"]).sort_values("arrival_time")
    iid = str(first["incident_id"].iloc[0])
    assert out.loc[iid, "vehicle_id"] == first["vehicle_id"].iloc[0]
    assert world.jobs_of(iid)["dispatch_time"].is_monotonic_increasing


def test_the_worlds_fleet_is_its_own_jobs_and_its_true_idle_positions(
    tables: tuple[pd.DataFrame, pd.DataFrame], world: ClosedLoopWorld
) -> None:
    r, log = world.data.responses, tables[1].sort_values(["vehicle_id", "start_s"], kind="stable")
    epoch = pd.Timestamp("2016-01-06", tz=LONDON_TZ).tz_convert("UTC")
    vehicles = world.data.vehicles.reset_index(drop=True)
    on_shift = shift_hours(vehicles)
    assert on_shift is not None
    checked = 0
    for hour in (3, 11, 17, 22):
        t = epoch + pd.Timedelta(hours=hour, minutes=7)
        fleet = world.fleet.at(t)
        assert not fleet["vehicle_id"].duplicated().any()
        running = r[(r["dispatch_time"] <= t) & (r["clear_time"] > t)]
        busy = fleet[fleet["status"] == "busy"]
        assert set(busy["vehicle_id"]) == set(running["vehicle_id"])
        idle = fleet[fleet["status"] == "idle"].set_index("vehicle_id")
        local = t.tz_convert(LONDON_TZ).hour
        index = {v: k for k, v in enumerate(vehicles["vehicle_id"])}
        assert all(on_shift[index[v], local] for v in idle.index)  # off-shift crews are not drawn
        t_s = (t - epoch).total_seconds()
        for v, row in idle.iterrows():
            mine = log[(log["vehicle_id"] == v) & (log["start_s"] <= t_s)]
            if len(mine) and mine["end_s"].iloc[-1] <= t_s:  # arrived where its last move took it
                assert (row["lat"], row["lon"]) == pytest.approx(
                    (mine["to_lat"].iloc[-1], mine["to_lon"].iloc[-1]), abs=1e-9
                )
                checked += 1
    assert checked > 50


def test_the_worlds_kpis_set_both_worlds_on_the_same_calls(record: Dataset, world: ClosedLoopWorld) -> None:
    kpis = world.kpis(record.incidents)
    assert list(kpis) == ["Category A", "green1", "green2-3", "green4"]
    cat_a = record.incidents["category"].isin(["red1", "red2"])
    rec, closed = kpis["Category A"]
    times = world.outcome.loc[record.incidents.loc[cat_a, "incident_id"]]
    assert rec.n == times["record_response_s"].notna().sum() and closed.n == times["response_s"].notna().sum()
    assert closed.mean_s == pytest.approx(times["response_s"].mean())
    assert rec.within_target == pytest.approx((times["record_response_s"].dropna() <= 480).mean())


def test_only_bluelights_own_synthetic_data_gets_a_world(engine: RoutingEngine, record: Dataset) -> None:
    real = dataclasses.replace(record, meta=dataclasses.replace(record.meta, synthetic=False))
    with pytest.raises(DataError, match="not generated by Bluelight"):
        world_tables(engine, real, Config.parse("closest"))
    moved = record.incidents.copy()
    moved.loc[0, "call_time"] = moved.loc[0, "call_time"] + pd.Timedelta(seconds=1)
    with pytest.raises(DataError, match="gives other calls"):
        world_tables(engine, dataclasses.replace(record, incidents=moved), Config.parse("closest"))
    with pytest.raises(ConfigError, match="needs decision epochs"):
        world_tables(engine, record, Config("psi"))
