"""A documented grid search of the synthetic world's free parameters against published response times.

The synthetic London is calibrated, not tuned by hand: a few parameters the file marks as assumptions (fleet
sizes, the welfare callbacks' cancel share, ...) are searched on a grid, every point generates the same weeks
(one seed), and the point whose pooled figures come nearest the published ones is chosen. The inputs (grid,
weeks, seed, targets with their sources) and the whole result table live in the repository
(``core/data/synth/calibration_search.json`` and ``calibration_result.json``), so that the search can be re-run
(``scripts/calibrate_synthetic.py``) and checked.

The distance (:func:`loss`) is a sum of squared log ratios of each figure to its target, plus the Category A
share within 8 minutes in units of its tolerance, each weighted as the search file says.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd

from core.errors import ConfigError
from core.records.calibration import pooled_summary, transport_within
from core.records.incidents import Dataset
from core.records.kpis import response_times
from core.simulation.synth.config import SynthConfig

__all__ = [
    "FIGURE_GROUPS",
    "SearchRow",
    "Value",
    "apply_parameters",
    "grid_points",
    "grid_search",
    "loss",
    "pooled_figures",
]

FIGURE_GROUPS = {
    "A": ("red1", "red2"),
    "green1": ("green1",),
    "green2-3": ("green2", "green3"),
    "green3": ("green3",),
    "green4": ("green4",),
}
"""The category groups set beside one published figure each (Category A with C1, green1 with C2, ...; green3
alone with C3 too, so that pooling with green2 cannot hide it)."""

Value = float | Sequence[float]
"""A parameter's value: a number, or one per level for a field that is a tuple (REAP's triggers)."""


def apply_parameters(config: SynthConfig, values: Mapping[str, Value]) -> SynthConfig:
    """``config`` with each dotted parameter set to its value; integers stay integers, tuples tuples.

    Parameters are named by section and field: ``fleet.aeu_units``, ``job_cycle.handover_median_s``,
    ``stack.welfare_cancel_share``, ``job_cycle.call_handling_median_s.green3`` (one category's entry),
    ``reap.stack_calls`` (a list, one value per level).

    Raises
    ------
    ConfigError
        For a parameter the configuration does not have.
    """
    for name, value in values.items():
        section, _, field = name.partition(".")
        current: Any = getattr(config, section, None)
        key, _, sub = field.partition(
            "."
        )  # a field of a per-category table: job_cycle.call_handling_median_s.green3
        if isinstance(current, dict) and sub and isinstance(current.get(key), dict) and sub in current[key]:
            new: Any = {**current, key: {**current[key], sub: value}}
        elif isinstance(current, dict) and field in current:
            new = {**current, field: value}
        elif hasattr(current, "__dataclass_fields__") and field in current.__dataclass_fields__:
            new = dataclasses.replace(current, **{field: _like(getattr(current, field), value, name)})
        else:
            msg = f"calibration parameter {name!r}: the synthetic configuration has no such field"
            raise ConfigError(msg)
        config = dataclasses.replace(config, **{section: new})
    return config


def _like(current: Any, value: Value, name: str) -> Any:
    """``value`` of the kind ``current`` is: an integer, a float, or a tuple of floats."""
    if isinstance(current, tuple) != (not isinstance(value, (int, float))):
        msg = f"calibration parameter {name!r}: {'a list' if isinstance(current, tuple) else 'a number'} expected"
        raise ConfigError(msg)
    if isinstance(value, (int, float)):
        return round(value) if isinstance(current, int) else float(value)
    return tuple(float(x) for x in value)


def grid_points(grid: Mapping[str, Sequence[Value]]) -> list[dict[str, Value]]:
    """Every combination of the grid's values, in the grid's order (the last parameter varying fastest)."""
    names = list(grid)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(grid[n] for n in names))]


def pooled_figures(datasets: Iterable[Dataset]) -> dict[str, float]:
    """Mean, 90th centile and share within target of each :data:`FIGURE_GROUPS` group, pooled over the data sets.

    Keys ``"<group> mean_s"``, ``"<group> p90_s"``, ``"<group> within_target"``, and ``"transport within_19"``
    (Category A reached by an ambulance within 19 minutes, weighted by each data set's Category A calls),
    ``"responses_per_incident"`` and ``"first_unit_nearest_share"`` (the generator's ground truth).
    """
    datasets = list(datasets)
    each = [response_times(ds) for ds in datasets]
    times = pd.concat(each, ignore_index=True)
    incidents = sum(len(ds.incidents) for ds in datasets)
    choices = [int(str(ds.meta.extra.get("first_unit_choices", 0))) for ds in datasets]
    shares = [float(str(ds.meta.extra.get("first_unit_nearest_share", 0))) for ds in datasets]
    nearest = sum(s * n for s, n in zip(shares, choices, strict=True))
    cat_a = [int(ds.incidents["category"].isin(["red1", "red2"]).sum()) for ds in datasets]
    transport = [transport_within(ds, times=t) for ds, t in zip(datasets, each, strict=True)]
    out: dict[str, float] = {
        "transport within_19": sum(x * n for x, n in zip(transport, cat_a, strict=True)) / max(sum(cat_a), 1),
        "responses_per_incident": sum(int(ds.responses["arrival_time"].notna().sum()) for ds in datasets)
        / max(incidents, 1),
        "first_unit_nearest_share": nearest / sum(choices) if sum(choices) else float("nan"),
    }
    for group, cats in FIGURE_GROUPS.items():
        s = pooled_summary(times, cats)
        out |= {
            f"{group} mean_s": s.mean_s,
            f"{group} p90_s": s.p90_s,
            f"{group} within_target": s.within_target,
        }
    return out


def loss(figures: Mapping[str, float], targets: Mapping[str, Mapping[str, Any]]) -> float:
    """The distance of ``figures`` from ``targets`` (module docstring).

    ``targets[key] = {"value": v, "weight": w}`` and, for a share, ``"tolerance": t`` (then the term is
    ``w * ((x - v) / t) ** 2``; else ``w * log(x / v) ** 2``). A missing or non-positive figure costs infinity.
    """
    total = 0.0
    for key, t in targets.items():
        x = figures.get(key, math.nan)
        value, weight = float(t["value"]), float(t.get("weight", 1.0))
        if "tolerance" in t:
            term = ((x - value) / float(t["tolerance"])) ** 2
        else:
            term = math.log(x / value) ** 2 if x > 0 else math.inf
        total += weight * term if math.isfinite(term) else math.inf
    return total


@dataclass(frozen=True)
class SearchRow:
    """One grid point: its parameters, its pooled figures and its distance from the targets."""

    parameters: dict[str, Value]
    figures: dict[str, float]
    loss: float


def grid_search(
    evaluate: Callable[[dict[str, Value]], dict[str, float]],
    grid: Mapping[str, Sequence[Value]],
    targets: Mapping[str, Mapping[str, Any]],
    *,
    mapper: Callable[..., Iterable[dict[str, float]]] = map,
) -> tuple[list[SearchRow], SearchRow]:
    """Evaluate every grid point (``mapper`` may be a process pool's ``map``); all rows and the best one."""
    points = grid_points(grid)
    rows = [SearchRow(p, f, loss(f, targets)) for p, f in zip(points, mapper(evaluate, points), strict=True)]
    return rows, min(rows, key=lambda r: r.loss)
