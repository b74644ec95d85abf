"""The stack's rules (core.dispatch.stack): the pure choice, and the simulation following it on a scarce day."""

from __future__ import annotations

import math
from datetime import date
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import core.simulation.events as simulation
from core.coords import haversine_m
from core.dispatch.policy import VehicleType
from core.dispatch.stack import PRIORITY, StackRules, stack_order, stack_pick
from core.errors import ConfigError
from core.routing.engine import RoutingEngine
from core.simulation.synth import SyntheticWorld, generate_world

RULES = StackRules(reach_m=(10_000.0,) * 6)


def test_the_most_urgent_then_longest_waiting_call_within_reach() -> None:
    priority = np.array([3, 1, 1, 0])
    ready = np.array([0.0, 50.0, 10.0, 5.0])
    distance = np.array([1_000.0, 2_000.0, 3_000.0, 20_000.0])  # the red1 call is out of reach
    assert stack_pick(priority, ready, distance, RULES) == 2
    assert list(stack_order(priority, ready)) == [3, 2, 1, 0]


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 5), st.integers(0, 4), st.booleans(), st.booleans()), min_size=1, max_size=30
    )
)
def test_the_pick_is_the_first_reachable_call_in_stack_order(
    calls: list[tuple[int, int, bool, bool]],
) -> None:
    """The pick (no sort) is the first eligible call within reach in :func:`stack_order`, ties included."""
    priority = np.array([c[0] for c in calls])
    ready = np.array([float(c[1]) for c in calls])  # few distinct times: many ties
    distance = np.where([c[2] for c in calls], 5_000.0, 50_000.0)
    eligible = np.array([c[3] for c in calls])
    order = stack_order(priority, ready)
    first = [int(i) for i in order if distance[i] <= RULES.reach_m[priority[i]] and eligible[i]]
    got = stack_pick(priority, ready, distance, RULES, eligible=eligible, nearest_if_none=False)
    assert got == (first[0] if first else None)


def test_nothing_in_reach_an_ambulance_takes_the_nearest_a_car_nothing() -> None:
    priority, ready = np.array([4, 2]), np.array([0.0, 1.0])
    distance = np.array([30_000.0, 25_000.0])
    assert stack_pick(priority, ready, distance, RULES) == 1
    assert stack_pick(priority, ready, distance, RULES, nearest_if_none=False) is None
    assert stack_pick(priority, ready, distance, RULES, eligible=np.array([True, False])) == 0


@pytest.mark.parametrize(
    ("urgent", "current", "allowed"),
    [(0, 3, True), (1, 5, True), (1, 2, False), (2, 5, False), (1, 1, False), (0, 0, False)],
)
def test_diversion_only_upward_and_only_as_set(urgent: int, current: int, allowed: bool) -> None:
    rules = StackRules(divert_up_to=PRIORITY["red2"], divert_from=PRIORITY["green2"])
    assert bool(rules.may_divert(urgent, np.array([current]))[0]) is allowed
    assert not StackRules().may_divert(0, np.array([5]))[0]  # off by default


@pytest.mark.parametrize(
    "settings",
    [
        {"reach_m": (0.0,) * 6},
        {"reach_m": (1.0,) * 5},
        {"welfare_cancel_share": 0.7, "welfare_upgrade_share": 0.4},
        {"welfare_cancel_share": -0.1},
        {"welfare_after_s": 0.0},
    ],
)
def test_impossible_rules_are_refused(settings: dict[str, Any]) -> None:
    with pytest.raises(ConfigError, match="stack"):
        StackRules(**settings)


# --- the simulation follows the rules -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scarce_day(engine: RoutingEngine) -> tuple[SyntheticWorld, list[dict[str, Any]]]:
    """A synthetic winter day (scarce by calibration) with every dispatch's stack state logged."""
    log: list[dict[str, Any]] = []
    original = simulation._Simulation.dispatch

    def logged(self: Any, v: int, call: int, t: float, start: Any, *, at_station: bool, **how: Any) -> None:
        log.append(
            {
                "t": t,
                "v": v,
                "vtype": int(self.fleet.vtype[v]),
                "call": call,
                "priority": int(self.priority[call]),
                "ready": float(self.calls.t_s[call] + self.calls.ready_s[call]),
                "lat": float(start.lat[0]),
                "lon": float(start.lon[0]),
                "queue": list(self.queue),
                "unit_sent": self.first_sent.copy(),
                "lats": self.calls.lat,
                "lons": self.calls.lon,
                "rules": self.rules,
                "left": int(self.job_call[v]) if self.job_arrival[v] > t else -1,
            }
        )
        original(self, v, call, t, start, at_station=at_station, **how)

    mp = pytest.MonkeyPatch()
    mp.setattr(simulation._Simulation, "dispatch", logged)
    try:
        world = generate_world(engine, start=date(2016, 1, 5), days=1, seed=11)
    finally:
        mp.undo()
    return world, log


def test_the_day_is_scarce_and_every_rule_is_exercised(scarce_day: tuple[SyntheticWorld, list[Any]]) -> None:
    extra = scarce_day[0].data.meta.extra
    assert int(extra["diverted"]) > 0
    assert int(extra["welfare_cancelled"]) > 0
    assert max(len(d["queue"]) for d in scarce_day[1]) > 20


def test_no_call_is_sent_while_a_more_urgent_one_the_vehicle_could_reach_waited_longer(
    scarce_day: tuple[SyntheticWorld, list[dict[str, Any]]],
) -> None:
    checked = 0
    for d in scarce_day[1]:
        rules: StackRules = d["rules"]
        for prio, ready, call in d["queue"]:
            if call == d["call"] or (prio, ready) >= (d["priority"], d["ready"]):
                continue
            if d["vtype"] == VehicleType.FRU and (prio > rules.fru_up_to or d["unit_sent"][call]):
                continue  # a car may not take it (rule 2)
            gap = haversine_m(d["lat"], d["lon"], d["lats"][call], d["lons"][call])
            assert gap > rules.reach_m[prio], (d["t"], d["call"], call)
            checked += 1
    assert checked > 100  # the rule was tested on many waiting calls, not vacuously


def test_diverted_ambulances_only_go_to_more_urgent_calls(
    scarce_day: tuple[SyntheticWorld, list[dict[str, Any]]],
) -> None:
    world, log = scarce_day
    r = world.data.responses
    stood_down = r[r["arrival_time"].isna()]
    assert len(stood_down) == int(world.data.meta.extra["diverted"])  # the record shows each, no arrival
    assert (stood_down["vehicle_type"] == "AEU").all()
    diversions = [d for d in log if d["left"] >= 0]  # sent on before reaching the call it was heading to
    assert len(diversions) == len(stood_down)
    original = world.data.incidents["category"].map(PRIORITY).to_numpy()
    for d in diversions:
        assert d["priority"] < original[d["left"]], (
            d
        )  # upward only (a welfare upgrade only lowers the left rank)
        assert original[d["left"]] >= d["rules"].divert_from >= PRIORITY["green1"]
        assert d["priority"] <= d["rules"].divert_up_to == PRIORITY["red2"]


def test_breaks_and_vehicles_off_the_road_cost_hours(engine: RoutingEngine) -> None:
    from core.simulation.synth import read_synth_config
    from core.simulation.synth.calibrate import apply_parameters

    config = read_synth_config()
    plain = apply_parameters(config, {"fleet.off_road_share": 0.0, "fleet.break_minutes": 0.0})
    kw: dict[str, Any] = {"start": date(2016, 7, 5), "days": 1, "seed": 3}
    with_both = generate_world(engine, config=config, **kw).data
    without = generate_world(engine, config=plain, **kw).data
    assert with_both.incidents.equals(without.incidents)
    wait = {
        n: pd.Series(
            (
                ds.responses.groupby("incident_id")["dispatch_time"].min()
                - ds.incidents.set_index("incident_id")["call_time"]
            ).dt.total_seconds()
        ).mean()
        for n, ds in (("with", with_both), ("without", without))
    }
    assert wait["with"] > wait["without"]
    assert math.isfinite(wait["with"])
