"""The worlds an experiment's default controls read, made ahead of it (``generate`` makes them beside the data set).

``experiment`` on Bluelight's synthetic data runs two controls by default: the negative control on the very calls
(:func:`core.study.negative_control.bias_for`: the data set's calls, the truly fastest vehicle sent) and the cheap
positive control (:func:`core.study.positive_control.cheap_of`: the first day, an error built in). Their worlds
depend only on the span the data set was generated from (:func:`core.simulation.synth.generate.span_of`) and on
Bluelight's code, and simulating them costs more than the evaluation itself (a generated month: about 35 s
against 15 s). They are kept (:mod:`core.simulation.synth.kept`), so only the first experiment on a data set paid
for them; made while the data set itself is simulated, on another core, the first experiment reads them back too.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from core.routing.engine import RoutingEngine
from core.study.negative_control import span_control
from core.study.positive_control import cheap_of, positive_worlds

__all__ = ["make_control_worlds"]


def make_control_worlds(
    engine: RoutingEngine, span: Mapping[str, Any], keep: Path, *, positive: bool = True
) -> None:
    """Simulate, unless kept already, and keep in ``keep`` the control worlds of the data set made from ``span``.

    ``positive`` False: the negative control's alone (an experiment makes the positive control's day itself
    while it waits for this one).
    """
    if positive:
        positive_worlds(engine, **cheap_of(span), keep=keep)
    span_control(engine, span, keep=keep)
