"""One experiment on several generated worlds: how much the gain and the method's bias vary from world to world.

SYNTHETIC. An experiment on one data set has CIs over its calls, which say nothing of how another draw of the same
world would have come out. Here each seed generates the condition's span afresh (its calls, fleet and dispatches),
the experiment runs on every Category A call with its negative control on the same calls, and the seeds' figures
are summarised with a t-based 95% CI over seeds (n = seeds). Each seed is one item of an ``"experiment"`` sweep
(:mod:`core.simulation.sweep`), so the seeds can run on workers side by side.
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
from core.study.evaluation import CallEvaluator
from core.study.experiments import CONDITIONS, Condition, run_experiment
from core.study.negative_control import beyond_bias, bias_for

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


def seed_summary(table: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Each figure's mean over the worlds with its t-based 95% CI (n = worlds) and its spread (SD)."""
    out = {}
    for col in ("gain_s", "bias_s", "beyond_bias_s", "study_method_s"):
        x = table[col].to_numpy(float)
        m, sd = float(np.mean(x)), float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")
        half = float(stats.t.ppf(0.975, len(x) - 1) * sd / np.sqrt(len(x))) if len(x) > 1 else float("nan")
        out[col] = {"mean_s": m, "ci95_s": [m - half, m + half], "sd_s": sd, "n": len(x)}
    return out
