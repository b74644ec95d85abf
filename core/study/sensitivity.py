"""The synthetic gain as a function of its assumptions, changed one at a time.

The "historical" record of the synthetic world is written by a *model* of a dispatcher
(:mod:`core.dispatch.policies`), and the study's method brings assumptions of its own; the gain the method reports
depends on both. Each :class:`Setting` changes one assumption from the baseline
(``core/data/synth/dispatcher.json``, the corrected estimator London-wide, the default idle model), generates the
same calls again (same seed: demand is on its own random streams) with that dispatcher where it changed, and
evaluates every Category A call; the ``estimator`` rows the study's way instead. Each of the dispatcher model's
named errors (:mod:`core.dispatch.policies`) is switched off and doubled (or turned over); with all of them off the
model is the perfect dispatcher of 2016's rule. The last settings replace the model by a dispatcher that sends the
truly fastest vehicle: only of the types the call's plan asks for (the rule before 2016's), and of either type
first (the negative control, whose "gain" is the estimator's own bias), evaluated both ways.

SYNTHETIC: a finding here is about the model, not about any ambulance service.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import date
from typing import Any, Literal

import numpy as np
import pandas as pd

from core.dispatch.policies import DispatcherModel, FastestPolicy, read_dispatcher_model
from core.routing.engine import RoutingEngine
from core.simulation.sweep import Item, Mapper, Result, in_process
from core.simulation.synth import generate_dataset
from core.study.evaluation import CallEvaluator
from core.study.experiments import category_a_ids, experiment_result
from core.study.idle import DEFAULT_IDLE_MODEL, IdleFleet

__all__ = [
    "SENSITIVITY_COLUMNS",
    "Setting",
    "run_sensitivity",
    "sensitivity_items",
    "settings",
    "simulate_settings",
]

SENSITIVITY_COLUMNS = (
    "assumption",
    "value",
    "calls",
    "n_with_bidders",
    "historical_mean_s",
    "auction_mean_s",
    "gain_s",
    "gain_ci95_low_s",
    "gain_ci95_high_s",
    "all_calls_gain_s",
    "share_different",
    "paired_p",
    "other_type_share_of_gain",
)
"""The columns of the sensitivity table, one row per setting."""


@dataclass(frozen=True)
class Setting:
    """One assumption changed from the baseline (or none: the baseline itself)."""

    assumption: str
    value: str
    dispatcher: DispatcherModel
    box_km: float | None = None
    """The neighbourhood as a square of this side, instead of the 20 km² circle."""
    idle_model: str = DEFAULT_IDLE_MODEL
    fastest: Literal["either type", "plan's types"] | None = None
    """The negative control's dispatcher instead of the model: the truly fastest vehicle, of either type first or
    only of the types of the call's plan."""
    estimator: str = "corrected"
    neighbourhood: str = "london"
    """The estimator (:mod:`core.study.evaluation`): the corrected one, London-wide, unless the setting says."""


def settings(base: DispatcherModel | None = None) -> list[Setting]:
    """The baseline, then each assumption set to "none" and to twice the baseline, and the method's choices."""
    b = base or read_dispatcher_model()
    r = dataclasses.replace
    other_profile = "blue-light" if b.estimate_profile != "blue-light" else "civilian"
    return [
        Setting(
            "baseline",
            f"{b.estimate_profile} estimates, AVL lag {b.avl_lag_s:g} s, home-CCG "
            f"{b.home_ccg_penalty_s:g} s, noise {b.choice_noise_s:g} s, returning crews "
            f"{'offered' if b.offer_returning else 'not offered'}",
            b,
        ),
        Setting("AVL lag", "0 s", r(b, avl_lag_s=0.0)),
        Setting("AVL lag", f"{2 * b.avl_lag_s:g} s", r(b, avl_lag_s=2 * b.avl_lag_s)),
        Setting("dispatcher's estimates", other_profile, r(b, estimate_profile=other_profile)),
        Setting("home-CCG preference", "0 s", r(b, home_ccg_penalty_s=0.0)),
        Setting(
            "home-CCG preference",
            f"{2 * b.home_ccg_penalty_s:g} s",
            r(b, home_ccg_penalty_s=2 * b.home_ccg_penalty_s),
        ),
        Setting("choice noise", "0 s", r(b, choice_noise_s=0.0)),
        Setting("choice noise", f"{2 * b.choice_noise_s:g} s", r(b, choice_noise_s=2 * b.choice_noise_s)),
        Setting(
            "returning crews",
            "not offered until at station" if b.offer_returning else "offered on the way",
            r(b, offer_returning=not b.offer_returning),
        ),
        Setting(
            "estimator", "the study's method (20 km² circle)", b, estimator="study", neighbourhood="study"
        ),
        Setting(
            "estimator",
            "the study's method, 20 × 20 km box",
            b,
            box_km=20.0,
            estimator="study",
            neighbourhood="study",
        ),
        Setting("idle model", "interpolate (the study's)", b, idle_model="interpolate"),
        Setting(
            "every dispatcher error",
            "none (blue-light estimates, no lag, no preference, no noise, returning crews offered)",
            r(
                b,
                estimate_profile="blue-light",
                avl_lag_s=0.0,
                home_ccg_penalty_s=0.0,
                choice_noise_s=0.0,
                offer_returning=True,
            ),
        ),
        Setting("dispatcher", "truly fastest of the plan's types", b, fastest="plan's types"),
        Setting("dispatcher", "truly fastest of either type (negative control)", b, fastest="either type"),
        Setting(
            "dispatcher",
            "truly fastest of either type, the study's method",
            b,
            fastest="either type",
            estimator="study",
            neighbourhood="study",
        ),
    ]


def run_sensitivity(
    engine: RoutingEngine,
    *,
    start: date,
    days: int,
    seed: int,
    sweep: list[Setting] | None = None,
    mapper: Mapper | None = None,
) -> pd.DataFrame:
    """One row per setting (:data:`SENSITIVITY_COLUMNS`): the gain over every Category A call, with its CI.

    ``other_type_share_of_gain`` is the share of the gain from calls whose winner has another type than the
    historical vehicle (the study's bidders are idle vehicles of any type).

    Settings with the same dispatcher share one generated record, and those with the same idle model too its idle
    fleet (its routes): each record is one item of a ``"sensitivity"`` sweep (:func:`sensitivity_items`), run by
    ``mapper`` (default: here, one after another).
    """
    items = sensitivity_items(start=start, days=days, seed=seed, sweep=settings() if sweep is None else sweep)
    results = (mapper or in_process(engine))("sensitivity", items)
    rows = sorted((row for r in results for row in r["rows"]), key=lambda row: int(row[0]))
    return pd.DataFrame([row[1:] for row in rows], columns=list(SENSITIVITY_COLUMNS))


def sensitivity_items(*, start: date, days: int, seed: int, sweep: list[Setting]) -> list[Item]:
    """The sweep's items: one per generated record (a dispatcher), each with its settings and their places."""
    groups: dict[tuple[DispatcherModel, str | None], list[Any]] = {}
    for k, setting in enumerate(sweep):
        groups.setdefault((setting.dispatcher, setting.fastest), []).append([k, dataclasses.asdict(setting)])
    return [
        {
            "label": f"{chosen[0][1]['assumption']}: {chosen[0][1]['value']}",
            "start": start.isoformat(),
            "days": days,
            "seed": seed,
            "settings": chosen,
        }
        for chosen in groups.values()
    ]


def simulate_settings(engine: RoutingEngine, item: Item) -> Result:
    """One record of :func:`sensitivity_items` generated, and each of its settings' row (its place first)."""
    start, days, seed = date.fromisoformat(item["start"]), int(item["days"]), int(item["seed"])
    chosen = [
        (int(k), Setting(**{**d, "dispatcher": DispatcherModel(**d["dispatcher"])}))
        for k, d in item["settings"]
    ]
    first = chosen[0][1]
    extra = (
        {}
        if first.fastest is None
        else {"policy": FastestPolicy(engine), "first_unit_any_type": first.fastest == "either type"}
    )
    ds = generate_dataset(engine, start=start, days=days, seed=seed, dispatcher=first.dispatcher, **extra)
    fleets: dict[tuple[str, bool], IdleFleet] = {}
    rows = []
    for k, s in chosen:
        staffed = s.neighbourhood == "london"
        idle = fleets.get((s.idle_model, staffed))
        if idle is None:
            idle = fleets[(s.idle_model, staffed)] = IdleFleet(
                ds, engine, model=s.idle_model, staffed=staffed
            )
        evaluator = CallEvaluator(
            ds, engine, box_km=s.box_km, idle=idle, estimator=s.estimator, neighbourhood=s.neighbourhood
        )
        result = experiment_result(
            evaluator.evaluate_many(category_a_ids(ds)),
            s.assumption,
            engine="blue-light",
            mechanism="ssi",
            seed=seed,
        )
        f, c = result.figures(), result.comparison
        low, high = c.mean_difference_ci95_s
        row = (
            s.assumption,
            s.value,
            f["calls"],
            f["n_with_bidders"],
            c.mean_a_s,
            c.mean_b_s,
            c.mean_difference_s,
            low,
            high,
            f["all_calls_mean_difference_s"],
            f["share_different"],
            c.paired_p,
            f["gain_other_type"]["share_of_gain"],
        )
        rows.append([k, *(v.item() if isinstance(v, np.generic) else v for v in row)])
    return {"rows": rows}
