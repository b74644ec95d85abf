"""An experiment, or a control, on several generated worlds: how much its figures vary from world to world.

SYNTHETIC. An experiment on one data set has CIs over its calls, which say nothing of how another draw of the same
world would have come out. Here each seed generates the condition's span afresh (its calls, fleet and dispatches),
the experiment runs on every Category A call with its negative control on the same calls, and the seeds' figures
are summarised with a t-based 95% CI over seeds (n = seeds). Each seed is one item of an ``"experiment"`` sweep
(:mod:`core.simulation.sweep`), so the seeds can run on workers side by side. The negative and the positive
control (:mod:`core.study.negative_control`, :mod:`core.study.positive_control`) are run the same way, a world (or
a pair of worlds) each: the positive control's true loss on one week is within the two worlds' knock-on noise of 0,
and only more worlds narrow it.
"""

from __future__ import annotations

from datetime import date
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from core.routing.engine import RoutingEngine
from core.simulation.sweep import Item, Mapper, Result, in_process
from core.simulation.synth import generate_dataset
from core.simulation.synth.kept import worlds_folder
from core.study.evaluation import CallEvaluator
from core.study.experiments import CONDITIONS, Condition, run_experiment
from core.study.negative_control import beyond_bias, bias_for, run_negative_control
from core.study.positive_control import parse_error, run_positive_control
from core.study.stats import BOOTSTRAP_RESAMPLES

__all__ = [
    "SEED_COLUMNS",
    "experiment_items",
    "over_seeds",
    "seed_summary",
    "simulate_experiment",
    "world_span",
]

SEED_COLUMNS = ("seed", "calls", "n_compared", "gain_s", "bias_s", "beyond_bias_s", "study_method_s")
"""One row per generated world: its Category A calls, the calls compared, and the three figures (s)."""


def world_span(condition: Condition, start: date) -> tuple[date, int]:
    """The days a world is generated for: a week from ``start``, or January, or the whole year of ``start``."""
    if condition.period == "1W":
        return start, 7
    first = date(start.year, 1, 1)
    last = date(start.year, 1, 31) if condition.period == "1M" else date(start.year, 12, 31)
    return first, (last - first).days + 1


def experiment_items(condition: str, start: date, seeds: int, options: dict[str, Any]) -> list[Item]:
    """Seeds 1..N of ``condition``'s span from ``start``, every Category A call, evaluated with ``options``."""
    first, days = world_span(CONDITIONS[condition], start)
    return [
        {
            "label": f"{condition}, world seed {k}",
            "condition": condition,
            "start": first.isoformat(),
            "days": days,
            "seed": k,
            "options": dict(options),
        }
        for k in range(1, seeds + 1)
    ]


def simulate_experiment(engine: RoutingEngine, item: Item) -> Result:
    """One world of :func:`experiment_items`: generated, evaluated, and its negative control on the same calls."""
    start, days, seed = date.fromisoformat(item["start"]), int(item["days"]), int(item["seed"])
    options = dict(item["options"])
    ds = generate_dataset(engine, start=start, days=days, seed=seed)
    evaluator = CallEvaluator(ds, engine, **options)
    result = run_experiment(
        evaluator, CONDITIONS[item["condition"]], sample=None, seed=seed, engine=options["profile"]
    )
    ids = result.calls["incident_id"].tolist()
    control = bias_for(ds, engine, ids, seed=seed, **options)
    study = run_experiment(
        CallEvaluator(ds, engine, **{**options, "estimator": "study", "neighbourhood": "study"}),
        CONDITIONS[item["condition"]],
        sample=None,
        seed=seed,
        engine=options["profile"],
    )
    left = beyond_bias(result, control)
    return {
        "seed": seed,
        "calls": len(ids),
        "n_compared": result.comparison.n,
        "gain_s": result.comparison.mean_difference_s,
        "bias_s": control.result.comparison.mean_difference_s,
        "beyond_bias_s": left["mean_s"],
        "study_method_s": study.comparison.mean_difference_s,
    }


def over_seeds(
    engine: RoutingEngine,
    condition: str,
    *,
    start: date,
    seeds: int,
    options: dict[str, Any],
    mapper: Mapper | None = None,
) -> pd.DataFrame:
    """:data:`SEED_COLUMNS`, one row per world, run by ``mapper`` (default: here, one world after another)."""
    items = experiment_items(condition, start, seeds, options)
    return pd.DataFrame((mapper or in_process(engine))("experiment", items), columns=list(SEED_COLUMNS))


def seed_summary(
    table: pd.DataFrame, columns: tuple[str, ...] = ("gain_s", "bias_s", "beyond_bias_s", "study_method_s")
) -> dict[str, dict[str, Any]]:
    """Each figure's mean over the worlds with its t-based 95% CI (n = worlds) and its spread (SD)."""
    out = {}
    for col in columns:
        x = table[col].to_numpy(float)
        m, sd = float(np.mean(x)), float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")
        half = float(stats.t.ppf(0.975, len(x) - 1) * sd / np.sqrt(len(x))) if len(x) > 1 else float("nan")
        out[col] = {"mean_s": m, "ci95_s": [m - half, m + half], "sd_s": sd, "n": len(x)}
    return out


def control_items(kind: str, *, start: date, days: int, seeds: list[int], **settings: Any) -> list[Item]:
    """One item per seed of a control (``kind``: ``"negative-control"`` or ``"positive-control"``) and its settings."""
    return [
        {"label": f"{kind}, seed {k}", "start": start.isoformat(), "days": days, "seed": k, **settings}
        for k in seeds
    ]


def simulate_negative_control(engine: RoutingEngine, item: Item) -> Result:
    """One world of the negative control (:func:`core.study.negative_control.run_negative_control`): its figures."""
    control = run_negative_control(
        engine,
        start=date.fromisoformat(item["start"]),
        days=int(item["days"]),
        seed=int(item["seed"]),
        plan_types=bool(item["plan_types"]),
        idle_model=item["idle_model"],
        estimator=item["estimator"],
        neighbourhood=item["neighbourhood"],
        keep=worlds_folder(),
    )
    return {"seed": int(item["seed"]), "label": control.data.meta.label, **control.figures()}


def simulate_positive_control(engine: RoutingEngine, item: Item) -> Result:
    """One pair of worlds of the positive control (:func:`core.study.positive_control.run_positive_control`)."""
    control = run_positive_control(
        engine,
        start=date.fromisoformat(item["start"]),
        days=int(item["days"]),
        seed=int(item["seed"]),
        error=parse_error(item["error"]),
        estimator=item["estimator"],
        neighbourhood=item["neighbourhood"],
        travel_error=item["travel_error"],
        keep=worlds_folder(),
    )
    return {"seed": int(item["seed"]), **control.figures()}


def positive_summary(table: pd.DataFrame) -> dict[str, Any]:
    """Over the worlds: the true, estimated and beyond-the-bias losses (t CIs) and the recovery ratio.

    The ratio is the mean estimated loss over the mean true loss, its CI a percentile bootstrap over the worlds
    (the calls of one world are not independent of each other: its knock-on noise is shared).
    """
    out: dict[str, Any] = seed_summary(
        table, ("true_loss_s", "estimated_loss_s", "estimated_loss_beyond_bias_s")
    )
    rng = np.random.default_rng(0)
    true = table["true_loss_s"].to_numpy(float)
    k = rng.integers(0, len(table), size=(BOOTSTRAP_RESAMPLES, len(table)))
    for name, column in (
        ("recovery_ratio", "estimated_loss_s"),
        ("recovery_ratio_beyond_bias", "estimated_loss_beyond_bias_s"),
    ):
        est = table[column].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = est[k].mean(axis=1) / true[k].mean(axis=1)
        finite = ratios[np.isfinite(ratios)]
        low, high = np.quantile(finite, [0.025, 0.975]) if len(finite) else (np.nan, np.nan)
        out[name] = {"ratio": float(est.mean() / true.mean()), "ci95": [float(low), float(high)]}
    return out
