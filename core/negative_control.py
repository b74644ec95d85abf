"""The negative control: how much "gain" the study's method finds when the dispatcher was already the best.

The synthetic calls are simulated with a dispatcher that always sends the truly fastest idle vehicle
(:class:`core.dispatchers.FastestPolicy`: true positions, the same blue-light engine). Evaluated the study's way
(:mod:`core.evaluation`: idle positions *estimated* along routes, a 20 km² neighbourhood, the winner timed from
its estimated position), such a record should show no gain at all. Whatever mean difference the method still
reports is the method's own bias: the minimum over noisily estimated positions is biased low, and the estimate
moves vehicles along their clear → next-dispatch routes, while the simulation drives them home and parks them.

The simulated dispatcher sends the truly fastest vehicle *of the type the call's plan asks for* (an FRU first,
say), while the study's bidders are idle vehicles of any type; so the bias is also split between calls whose
auction winner has the historical vehicle's type and calls where it does not (a car sent where the plan sent an
ambulance, or the reverse). A control whose dispatcher ignores the plan's types is still to be built.

SYNTHETIC by construction. It measures the method, not any dispatcher.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import date
from typing import Any

from core.categories import CATEGORY_A
from core.dispatchers import FastestPolicy
from core.errors import DataError
from core.evaluation import CallEvaluator
from core.experiments import ExperimentResult, experiment_result, gain_part
from core.idle import DEFAULT_AREA_KM2
from core.incidents import Dataset
from core.routing import RoutingEngine
from core.synth import generate_dataset

__all__ = ["CONTROL_CONDITION", "NegativeControl", "run_negative_control"]

CONTROL_CONDITION = "negative-control"
"""The condition name of the negative control's result."""


@dataclass(frozen=True)
class NegativeControl:
    """The study's evaluation of a record whose dispatcher always sent the truly fastest idle vehicle."""

    result: ExperimentResult
    data: Dataset
    """The simulated record (SYNTHETIC, fastest-vehicle dispatcher)."""

    def figures(self) -> dict[str, Any]:
        """The result's figures, the bias and its split by vehicle type.

        ``method_bias_s`` and ``method_bias_ci95_s`` are the mean difference the method found; ``bias_same_type``
        and ``bias_other_type`` (``n``, ``mean_difference_s``, ``share_of_gain``) split it by whether the winner
        has the historical vehicle's type.
        """
        c, calls = self.result.comparison, self.result.calls
        types = self.data.vehicles.set_index("vehicle_id")["vehicle_type"]
        compared = calls[(calls["n_bidders"] > 0) & calls["historical_vehicle"].notna()]
        gain = compared["historical_travel_s"] - compared["winner_travel_s"]
        same = compared["historical_vehicle"].map(types) == compared["winner_vehicle"].map(types)

        return {**self.result.figures(), "method_bias_s": c.mean_difference_s,
                "method_bias_ci95_s": c.mean_difference_ci95_s, "bias_same_type": gain_part(gain, same),
                "bias_other_type": gain_part(gain, ~same)}  # fmt: skip


def run_negative_control(
    engine: RoutingEngine,
    *,
    start: date,
    days: int,
    seed: int,
    weights: dict[str, float] | None = None,
    area_km2: float = DEFAULT_AREA_KM2,
) -> NegativeControl:
    """Simulate ``days`` from ``start`` with the fastest-vehicle dispatcher, then evaluate every Category A call.

    Raises
    ------
    DataError
        If no call had a bidder (nothing to compare).
    """
    ds = generate_dataset(engine, start=start, days=days, seed=seed, policy=FastestPolicy(engine))
    ds = dataclasses.replace(ds, meta=dataclasses.replace(
        ds.meta, name=ds.meta.name + ", fastest-vehicle dispatcher (negative control)"))  # fmt: skip
    inc = ds.incidents
    ids = inc.loc[inc["category"].isin([c.value for c in CATEGORY_A])].sort_values("call_time")["incident_id"]
    evaluator = CallEvaluator(ds, engine, weights=weights, area_km2=area_km2)
    result = experiment_result(
        evaluator.evaluate_many(ids.tolist()),
        CONTROL_CONDITION,
        engine="blue-light",
        mechanism="ssi",
        seed=seed,
    )
    if result.comparison.n == 0:
        msg = f"negative control: none of the {len(ids):,} Category A calls had a bidder; nothing to compare"
        raise DataError(msg)
    return NegativeControl(result, ds)
