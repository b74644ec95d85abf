"""The 2016 dispatch rules and REAP in the fleet simulation, on hand-built worlds (issue 34)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from core.dispatch.policies import FastestPolicy
from core.dispatch.policy import Candidates, Request
from core.dispatch.reap import ReapRules
from core.dispatch.stack import PRIORITY, StackRules
from core.errors import ConfigError
from core.routing.engine import RoutingEngine
from core.simulation.events import simulate
from core.simulation.model import Calls, Fleet, SimulationResult
from tests.core.simulation.test_simulation import (
    AEU,
    EPOCH,
    FAR,
    FRU,
    HORNSEY,
    NEAR,
    NO_NOISE,
    ROYAL_FREE,
    calls,
    fleet,
    two_stations,
)

GREEN2, GREEN4 = PRIORITY["green2"], PRIORITY["green4"]
SCENE = {"lat": 51.58, "lon": -0.11}


def sim(
    engine: RoutingEngine, c: Calls, f: Fleet, policy: object | None = None, **kwargs: object
) -> SimulationResult:
    return simulate(
        engine,
        c,
        f,
        ROYAL_FREE,
        policy or FastestPolicy(engine),  # type: ignore[arg-type]
        NO_NOISE,
        epoch=EPOCH,
        rng=np.random.default_rng(0),
        first_unit_any_type=True,
        **kwargs,  # type: ignore[arg-type]
    )


def with_second_unit(c: Calls, second: bool) -> Calls:
    return dataclasses.replace(c, second_unit=np.full(len(c), second))


def test_red1_gets_a_second_resource_where_one_is_free(engine: RoutingEngine) -> None:
    def sent(types: list[int], *, second: bool) -> list[int]:
        c = with_second_unit(calls({"t_s": 0.0, "priority": 0, **SCENE}), second)
        out = sim(engine, c, two_stations(types, [NEAR, HORNSEY, FAR])).responses
        return out.sort_values("dispatch_s", kind="stable")["vtype"].tolist()

    # the nearest is an ambulance: it conveys; Red 1 sends the next nearest too, Red 2 does not
    assert sent([AEU, FRU, AEU], second=True) == [AEU, FRU]
    assert sent([AEU, FRU, AEU], second=False) == [AEU]
    # the nearest is a car: the transport-capable vehicle follows, and that is the second resource
    assert sent([FRU, AEU, AEU], second=True) == [FRU, AEU]


def test_cars_are_kept_for_category_a(engine: RoutingEngine) -> None:
    green = {"t_s": 100.0, "priority": GREEN2, "category_a": False, "urgent": True, **SCENE}
    cat_a = {"t_s": 0.0, "lat": 51.57, "lon": -0.10}
    rules = StackRules(fru_up_to=PRIORITY["red2"], cars_lower_if_no_category_a=True)

    def car_sent_to_green(*rows: dict[str, object], stack: StackRules) -> bool:
        c = calls(*rows)
        out = sim(engine, c, fleet([FRU, FRU]), stack=stack).responses
        return bool((out["call"] == len(rows) - 1).any())

    # no ambulance anywhere: a green call gets a car while no Category A call waits ...
    assert car_sent_to_green(green, stack=rules)
    # ... not while one does (the Category A call's car went, its ambulance is on the stack) ...
    assert not car_sent_to_green(cat_a, green, stack=rules)
    # ... and never without the rule
    assert not car_sent_to_green(green, stack=dataclasses.replace(rules, cars_lower_if_no_category_a=False))


class Farthest:
    """A dispatcher that always sends the last candidate offered (the farthest by straight line)."""

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        return len(candidates.vehicle) - 1


def test_the_nearest_first_unit_is_counted_against_the_truth(engine: RoutingEngine) -> None:
    c = calls(*({"t_s": 7200.0 * k, **SCENE} for k in range(3)))
    f = two_stations([AEU, AEU], [NEAR, FAR])
    fastest, farthest = sim(engine, c, f), sim(engine, c, f, Farthest())
    assert fastest.first_unit_choices == farthest.first_unit_choices == 3
    assert fastest.first_unit_nearest == 3
    assert farthest.first_unit_nearest == 0


REAP = ReapRules(
    review_s=600.0,
    stack_calls=(2,),
    oldest_wait_s=(1e9,),
    hold_at_level=2,
    hold_from=GREEN4,
    overtime_at_level=2,
    overtime_fill_share=1.0,
)


def test_reap_holds_low_calls_until_the_level_drops(engine: RoutingEngine) -> None:
    busy = [{"t_s": 0.0, **SCENE} for _ in range(3)]  # one ambulance, three Category A calls: two wait
    low = {"t_s": 60.0, "priority": GREEN4, "category_a": False, "urgent": False, **SCENE}
    rules = dataclasses.replace(REAP, review_s=3000.0)  # the ambulance is free between two reviews
    out = sim(engine, calls(*busy, low), fleet([AEU]), reap=rules)
    levels = out.reap_levels
    assert levels["level"].tolist()[:2] == [2, 1]  # escalated at the first review, back at a later one
    r = out.responses.set_index("call")
    cleared_last_red = r.loc[[0, 1, 2], "clear_s"].max()
    back_to_normal = float(levels["t_s"].iloc[1])
    # the green4 call waited past the last red clear (the ambulance stood idle) until the review released it
    assert r.loc[3, "dispatch_s"] == pytest.approx(back_to_normal)
    assert back_to_normal > cleared_last_red
    without = sim(engine, calls(*busy, low), fleet([AEU])).responses.set_index("call")
    assert without.loc[3, "dispatch_s"] == pytest.approx(cleared_last_red)  # no plan: taken at once


def test_a_capped_hold_ends_when_the_call_has_waited_long_enough(engine: RoutingEngine) -> None:
    busy = [{"t_s": 0.0, **SCENE} for _ in range(3)]
    low = {"t_s": 60.0, "priority": GREEN4, "category_a": False, "urgent": False, **SCENE}
    uncapped = dataclasses.replace(REAP, review_s=3000.0)
    held = sim(engine, calls(*busy, low), fleet([AEU]), reap=uncapped)
    freed = held.responses.set_index("call").loc[[0, 1, 2], "clear_s"].max()
    back_to_normal = float(held.reap_levels["t_s"].iloc[1])
    ready = 60.0 + float(calls(low).ready_s[0])

    assert held.responses.set_index("call").loc[3, "dispatch_s"] == pytest.approx(back_to_normal)
    assert back_to_normal > freed  # held past the ambulance's return, as the uncapped test shows
    # past its cap before the ambulance is free: taken when it is, though the level still holds
    capped = dataclasses.replace(uncapped, hold_max_s=freed - ready - 1.0)
    r = sim(engine, calls(*busy, low), fleet([AEU]), reap=capped).responses.set_index("call")
    assert r.loc[3, "dispatch_s"] == pytest.approx(freed)
    # a cap longer than the wait changes nothing
    long = dataclasses.replace(uncapped, hold_max_s=back_to_normal)
    r = sim(engine, calls(*busy, low), fleet([AEU]), reap=long).responses.set_index("call")
    assert r.loc[3, "dispatch_s"] == pytest.approx(back_to_normal)


def test_reap_hear_and_treat_closes_low_calls_when_escalated(engine: RoutingEngine) -> None:
    rules = dataclasses.replace(REAP, hear_and_treat_share=(0.0, 1.0), hold_at_level=99)
    busy = [{"t_s": 0.0, **SCENE} for _ in range(3)]
    low = {"t_s": 60.0, "priority": GREEN4, "category_a": False, "urgent": False, **SCENE}
    out = sim(engine, calls(*busy, low), fleet([AEU]), reap=rules)
    assert out.hear_and_treat == 1 and not (out.responses["call"] == 3).any()
    calm = sim(engine, calls(low), fleet([AEU]), reap=rules)  # at level 1 the same call is attended
    assert calm.hear_and_treat == 0 and len(calm.responses) == 1


def test_reap_overtime_fills_a_vacant_shift(engine: RoutingEngine) -> None:
    def with_vacancy(fill: float) -> SimulationResult:
        f = fleet([AEU, AEU])
        f = dataclasses.replace(f, shift_start_s=np.array([0.0, 900.0]), shift_vacant=np.array([False, True]))
        rules = dataclasses.replace(REAP, overtime_fill_share=fill, hold_at_level=99)
        return sim(engine, calls(*({"t_s": 0.0, **SCENE} for _ in range(3))), f, reap=rules)

    filled, left = with_vacancy(1.0), with_vacancy(0.0)
    assert filled.filled_shifts == (1,) and left.filled_shifts == ()
    assert 1 in set(filled.responses["vehicle"]) and 1 not in set(left.responses["vehicle"])
    assert filled.responses.loc[filled.responses["vehicle"] == 1, "dispatch_s"].min() == pytest.approx(900.0)


def test_reap_levels_follow_the_triggers() -> None:
    r = ReapRules(stack_calls=(20, 40), oldest_wait_s=(1200, 1800))
    assert [r.level(n, 0) for n in (0, 19, 20, 39, 40, 500)] == [1, 1, 2, 2, 3, 3]
    assert r.level(0, 1500) == 2 and r.level(5, 1800) == 3
    assert ReapRules().level(10_000, 1e9) == 1 and not ReapRules().active


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"stack_calls": (20, 40), "oldest_wait_s": (1200,)}, "one stack size and one oldest wait"),
        ({"stack_calls": (40, 20), "oldest_wait_s": (1200, 1800)}, "rise with the level"),
        ({"stack_calls": (20,), "oldest_wait_s": (1200,), "hear_and_treat_share": (0.1,)}, "per level (2)"),
        ({"overtime_fill_share": 1.5}, "shares lie in [0, 1]"),
        ({"hold_max_s": 0.0}, "longest hold must be positive"),
    ],
)
def test_a_bad_escalation_plan_is_refused(kwargs: dict[str, object], words: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(words)):
        ReapRules(**kwargs)  # type: ignore[arg-type]


def test_engine_error_draws_each_blue_light_drive_from_the_spread(engine: RoutingEngine) -> None:
    """With a spread of real journeys' errors, a drive takes the engine's time plus a draw from it."""
    from core.routing.spread import LEVELS, ResidualModel

    late = ResidualModel((), LEVELS, (tuple(300.0 + 100.0 * q for q in LEVELS),), (1000,))  # 300-400 s late
    c = calls({"t_s": 0.0, **SCENE})
    exact = sim(engine, c, fleet([AEU])).responses
    erring = simulate(
        engine,
        c,
        fleet([AEU]),
        ROYAL_FREE,
        FastestPolicy(engine),
        dataclasses.replace(NO_NOISE, travel_error=late),
        epoch=EPOCH,
        rng=np.random.default_rng(0),
        first_unit_any_type=True,
    ).responses
    extra = float(erring["arrival_s"].iloc[0] - exact["arrival_s"].iloc[0])
    assert 300.0 <= extra <= 400.0
