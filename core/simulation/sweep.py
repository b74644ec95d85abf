"""Sweeps: many independent simulations, each a pure function of plain data, run here or by workers.

A sweep is a *kind* (a name in :data:`KINDS`) and a list of *items*, each a dict of plain JSON data that says
everything its simulation needs, its seed included. An item's result is plain JSON data too and depends on the
item alone, so a sweep gives the same results in whatever order and on whichever machine its items run. That is
what lets one command run its seeds and configurations in this process (:func:`in_process`) or as one RQ job per
item on any number of workers (:func:`workers.sweeps.through_workers`), and compare the two.

A worker runs only the kinds named here: a job names a kind and carries data, never code or a path.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Sequence
from typing import Any, TypeAlias

from core.errors import ConfigError
from core.routing.engine import RoutingEngine

__all__ = ["KINDS", "Item", "Mapper", "Result", "check_kind", "in_process", "run_item"]

Item: TypeAlias = dict[str, Any]
"""One simulation's inputs, plain JSON data; its ``label`` says what it is (in a progress bar, say)."""
Result: TypeAlias = dict[str, Any]
"""One simulation's outputs, plain JSON data."""
Mapper: TypeAlias = Callable[[str, Sequence[Item]], list[Result]]
"""Runs a sweep: ``(kind, items) -> results``, one per item and in the items' order."""

KINDS = {
    "closed-loop": "core.closed_loop.comparison:simulate_unit",
    "sensitivity": "core.study.sensitivity:simulate_settings",
    "experiment": "core.study.seeds:simulate_experiment",
    "negative-control": "core.study.seeds:simulate_negative_control",
    "positive-control": "core.study.seeds:simulate_positive_control",
}
"""Each kind's function ``(engine, item) -> result``, as ``module:name``; imported when first run."""


def check_kind(kind: str) -> None:
    """Refuse a kind that is not in :data:`KINDS` (a ConfigError listing them)."""
    if kind not in KINDS:
        msg = f"unknown sweep {kind!r} (sweeps: {', '.join(KINDS)})"
        raise ConfigError(msg)


def run_item(engine: RoutingEngine, kind: str, item: Item) -> Result:
    """One item's result, computed in this process."""
    check_kind(kind)
    module, _, name = KINDS[kind].partition(":")
    function: Callable[[RoutingEngine, Item], Result] = getattr(importlib.import_module(module), name)
    return function(engine, item)


def in_process(engine: RoutingEngine, progress: Callable[[Item], None] | None = None) -> Mapper:
    """The :data:`Mapper` that runs every item here, one after another; ``progress`` is told of each as it ends.

    Each result is passed through JSON as a worker's is (tuples become lists), so that both give the same data.
    """

    def run(kind: str, items: Sequence[Item]) -> list[Result]:
        results = []
        for item in items:
            results.append(json.loads(json.dumps(run_item(engine, kind, item))))
            if progress is not None:
                progress(item)
        return results

    return run
