"""The negative control: how much "gain" the study's method finds when the dispatcher was already the best.

The synthetic calls are simulated with a dispatcher that always sends the truly fastest idle vehicle
(:class:`core.dispatch.policies.FastestPolicy`: true positions, the same blue-light engine), of either type for the
first unit of each Category A call, other calls as their plans ask (``plan_types=True``: only of the type the
call's plan asks for, an FRU first, say).
Evaluated the study's way (:mod:`core.study.evaluation`: idle positions *estimated*, a 20 km² neighbourhood, the winner
timed from its estimated position), such a record should show no gain at all. Whatever mean difference the method
still reports is the method's own bias:

- the minimum over noisily estimated positions is biased low: the *estimation bias*, measured directly by timing
  the winner from its true position as well (the oracle, :class:`core.simulation.true_positions.TruePositions`);
- the study's bidders are idle vehicles of any type, so against a dispatcher held to the plan's types the auction
  "gains" by sending a car where the plan sent an ambulance: split out as ``bias_same_type``/``bias_other_type``.

:func:`idle_position_errors` scores each idle-position model against the simulation's truth.

SYNTHETIC by construction. It measures the method, not any dispatcher.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.coords import haversine_m
from core.dispatch.policies import FastestPolicy
from core.errors import DataError
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.simulation.synth import SyntheticWorld, generate_world, generated_span
from core.simulation.synth.generate import check_same_calls
from core.simulation.synth.kept import RecordedWorld, kept_world
from core.simulation.true_positions import TruePositions
from core.study.evaluation import CallEvaluator
from core.study.experiments import ExperimentResult, category_a_ids, distribution, experiment_result
from core.study.idle import IDLE_MODELS, IdleFleet
from core.study.stats import bootstrap_mean_ci

__all__ = [
    "CONTROL_CONDITION",
    "ERROR_TIMES",
    "TOLERANCE_S",
    "NegativeControl",
    "beyond_bias",
    "bias_for",
    "control_key",
    "control_of",
    "control_world",
    "evaluate_control",
    "idle_position_errors",
    "run_negative_control",
    "span_control",
]

TOLERANCE_S = 20.0
"""A negative control passes when its bias's 95% CI lies within ±this (s): only then is a gain shown as a finding."""

CONTROL_CONDITION = "negative-control"
"""The condition name of the negative control's result."""

ERROR_TIMES = 200
"""Call times (spread evenly over the period) at which every idle vehicle's position is scored."""


def idle_position_errors(
    ds: Dataset,
    engine: RoutingEngine,
    truth: TruePositions,
    times: list[pd.Timestamp],
    *,
    model: str,
) -> npt.NDArray[np.float64]:
    """Metres between the estimated (``model``) and the true position of every idle vehicle at each of ``times``."""
    fleet = IdleFleet(ds, engine, model=model)
    errors = []
    for t in times:
        idle = fleet.everywhere(t)
        if len(idle):
            lat, lon = truth.at(idle.vehicle_id, t)
            errors.append(haversine_m(idle.lat, idle.lon, lat, lon))
    return np.concatenate(errors) if errors else np.zeros(0)


@dataclass(frozen=True)
class NegativeControl:
    """The study's evaluation of a record whose dispatcher always sent the truly fastest idle vehicle."""

    result: ExperimentResult
    data: Dataset
    """The simulated record (SYNTHETIC, fastest-vehicle dispatcher)."""
    plan_types: bool
    """Whether the dispatcher was held to the types of the call's plan (else: either type first)."""
    idle_model: str
    position_errors: dict[str, npt.NDArray[np.float64]] = field(default_factory=dict)
    """Idle model -> :func:`idle_position_errors` at :data:`ERROR_TIMES` call times."""
    world_kept: bool = False
    """Whether the control world was read back from a kept copy (:mod:`core.simulation.synth.kept`)."""

    def figures(self) -> dict[str, Any]:
        """The result's figures (with the oracle's), the bias, its split by vehicle type and the position errors.

        ``method_bias_s`` and ``method_bias_ci95_s`` are the mean difference the method found; ``bias_same_type``
        and ``bias_other_type`` (``n``, ``mean_difference_s``, ``share_of_gain``) split it by whether the winner
        has the historical vehicle's type; ``idle_position_error_m`` holds each idle model's error distribution
        (all idle vehicles at sampled call times), ``closer_idle_model`` the one with the lower median.
        """
        c, f = self.result.comparison, self.result.figures()
        errors = {m: distribution(pd.Series(e)) for m, e in self.position_errors.items()}
        closer = min(errors, key=lambda m: errors[m]["p50"]) if errors else None
        return {
            **f,
            "method_bias_s": c.mean_difference_s,
            "method_bias_ci95_s": c.mean_difference_ci95_s,
            "bias_same_type": f["gain_same_type"],
            "bias_other_type": f["gain_other_type"],
            "dispatcher_plan_types": self.plan_types,
            "idle_model": self.idle_model,
            "idle_position_error_m": errors,
            "closer_idle_model": closer,
        }


def control_world(
    engine: RoutingEngine, *, start: date, days: int, seed: int, plan_types: bool = False
) -> SyntheticWorld:
    """The same calls as ``generate`` with this seed, dispatched by the truly fastest idle vehicle (SYNTHETIC)."""
    world = generate_world(
        engine,
        start=start,
        days=days,
        seed=seed,
        policy=FastestPolicy(engine),
        first_unit_any_type=not plan_types,
    )
    return _as_control(world, plan_types=plan_types)


def _as_control(world: SyntheticWorld, *, plan_types: bool) -> SyntheticWorld:
    which = "of the plan's types" if plan_types else "of either type"
    name = world.data.meta.name + f", fastest-vehicle dispatcher {which} (negative control)"
    return dataclasses.replace(
        world, data=dataclasses.replace(world.data, meta=dataclasses.replace(world.data.meta, name=name))
    )


def evaluate_control(
    world: SyntheticWorld | RecordedWorld,
    engine: RoutingEngine,
    incident_ids: list[str],
    *,
    seed: int,
    plan_types: bool = False,
    score_positions: bool = True,
    oracle: bool = True,
    **options: Any,
) -> NegativeControl:
    """Evaluate the calls of a control world the study's way, with the oracle; ``options`` go to the evaluator.

    ``score_positions`` also scores every idle model against the truth (:func:`idle_position_errors`). ``oracle``
    False leaves out the winner's timing from its true position: a bias alone does not need it, and without it the
    calls are evaluated as a batch (a generated month's experiment with its kept control worlds: 14.2 -> 11.4 s).

    Raises
    ------
    DataError
        If no call had a bidder (nothing to compare).
    """
    ds = world.data
    evaluator = CallEvaluator(ds, engine, truth=world.truth if oracle else None, **options)
    result = experiment_result(
        evaluator.evaluate_many(incident_ids),
        CONTROL_CONDITION,
        engine="blue-light",
        mechanism=evaluator.mechanism,
        seed=seed,
    )
    if result.comparison.n == 0:
        msg = f"negative control: none of the {len(incident_ids):,} calls had a bidder; nothing to compare"
        raise DataError(msg)
    errors = {}
    if score_positions:
        when = ds.incidents.set_index("incident_id").loc[incident_ids, "call_time"].sort_values()
        times = when.iloc[np.linspace(0, len(when) - 1, min(ERROR_TIMES, len(when))).astype(int)]
        errors = {m: idle_position_errors(ds, engine, world.truth, list(times), model=m) for m in IDLE_MODELS}
    kept = isinstance(world, RecordedWorld) and world.kept
    return NegativeControl(result, ds, plan_types, evaluator.idle.model, errors, world_kept=kept)


def run_negative_control(
    engine: RoutingEngine,
    *,
    start: date,
    days: int,
    seed: int,
    plan_types: bool = False,
    keep: Path | None = None,
    **options: Any,
) -> NegativeControl:
    """Simulate ``days`` from ``start`` with the fastest-vehicle dispatcher, then evaluate every Category A call.

    The winner is also timed from its true position (the oracle), and every idle model is scored against the
    truth; ``options`` go to the evaluator (``idle_model``, ``area_km2``, ``weights`` …). The world is simulated
    once and kept in ``keep`` (:func:`core.simulation.synth.kept.kept_world`).
    """

    def make() -> SyntheticWorld:
        return control_world(engine, start=start, days=days, seed=seed, plan_types=plan_types)

    which = "the plan's types" if plan_types else "either type"
    key = {"world": f"negative-control, {which}", "start": start, "days": days, "seed": seed}
    world = kept_world(keep, key, make)
    return evaluate_control(
        world, engine, category_a_ids(world.data), seed=seed, plan_types=plan_types, **options
    )


def bias_for(
    ds: Dataset,
    engine: RoutingEngine,
    incident_ids: list[str],
    *,
    seed: int,
    keep: Path | None = None,
    **options: Any,
) -> NegativeControl:
    """The method's own bias on the very calls of an experiment on Bluelight's synthetic data ``ds``.

    The data set's calls are generated again (:func:`control_of`, kept in ``keep``), dispatched by the
    fastest-vehicle dispatcher, and the same calls evaluated with the same ``options`` (without the oracle, which
    the bias does not need).

    Raises
    ------
    DataError
        If ``ds`` is not Bluelight's synthetic data, or its calls cannot be generated again.
    """
    world = control_of(ds, engine, keep=keep)
    return evaluate_control(
        world, engine, incident_ids, seed=seed, score_positions=False, oracle=False, **options
    )


def control_of(ds: Dataset, engine: RoutingEngine, *, keep: Path | None = None) -> RecordedWorld:
    """The control world of Bluelight's synthetic data set ``ds``: its calls, the fastest vehicle of either type.

    Simulated once per span and seed, and kept in ``keep`` (:func:`core.simulation.synth.kept.kept_world`); a kept
    world is checked to hold ``ds``'s calls as one simulated now is.

    Raises
    ------
    DataError
        If ``ds`` was not generated by Bluelight, or its seed generated again gives other calls.
    """
    world = span_control(engine, generated_span(ds), keep=keep)
    check_same_calls(ds, world.data)
    return world


def span_control(
    engine: RoutingEngine, span: Mapping[str, Any], *, keep: Path | None = None
) -> RecordedWorld:
    """The control world of the data set generated from ``span`` (:func:`core.simulation.synth.generate.span_of`).

    What :func:`control_of` reads: simulated once and kept in ``keep``. Its calls are not checked against a data
    set here; :func:`control_of` does that each time it reads one back.
    """

    def make() -> SyntheticWorld:
        world = generate_world(engine, **span, policy=FastestPolicy(engine), first_unit_any_type=True)
        return _as_control(world, plan_types=False)

    return kept_world(keep, control_key(span), make)


def control_key(span: Mapping[str, Any]) -> dict[str, Any]:
    """What the control world of ``span`` is kept under (:func:`core.simulation.synth.kept.kept_world`)."""
    return {"world": "negative-control", **span}


def beyond_bias(result: ExperimentResult, control: NegativeControl | ExperimentResult) -> dict[str, Any]:
    """The experiment's gain minus the control's, call by call over calls compared in both, with a bootstrap CI.

    What is left once the method's own bias on the same calls is taken away: an estimate of the part of the gain
    that is the modelled dispatcher's worse choices (SYNTHETIC; the two records' fleets also differ after each call).
    ``control`` is the negative control, or its result alone.
    """
    bias = control.result if isinstance(control, NegativeControl) else control
    both = result.compared_gain().to_frame("gain").join(bias.compared_gain().to_frame("bias"), how="inner")
    d = (both["gain"] - both["bias"]).to_numpy(float)
    return {
        "n": len(d),
        "mean_s": float(d.mean()) if len(d) else float("nan"),
        "ci95_s": bootstrap_mean_ci(d, seed=result.seed),
    }
