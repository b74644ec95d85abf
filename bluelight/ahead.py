"""The control worlds of a synthetic data set, made beside a command (:mod:`core.study.ahead` says why).

``generate`` makes them while it simulates the data set; ``experiment`` while it evaluates, when no earlier run
kept them. Either way on a second core, in a process of its own (:mod:`bluelight.beside`).
"""

from __future__ import annotations

from collections.abc import Mapping
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from bluelight.beside import Beside, beside, free_memory_mb, spare_core

__all__ = ["make_control_worlds", "not_made", "world_mb", "worlds_beside"]


def world_mb(days: int) -> float:
    """About the most memory a process simulating ``days`` days holds, MB: 420 plus 5.3 a day.

    Fitted to what was measured: 575 MB for a month and 2.36 GB for the year (the peak of ``generate`` and of the
    process beside it, 25 Dec 2026).
    """
    return 420 + 5.3 * days


def worlds_beside(
    stack: ExitStack, span: Mapping[str, Any], keep: Path | None, *, positive: bool = True
) -> tuple[Beside | None, str]:
    """Start making ``span``'s control worlds in ``keep``, stopped with ``stack``; else None and what became of them.

    Not when there is nowhere to keep them, no second core, or they are kept already (the negative control's
    world, that is: the positive control's day costs little), nor when the command and they would not fit in the
    memory free at once. ``positive``: the positive control's too (:func:`core.study.ahead.make_control_worlds`).
    """
    from core.simulation.synth.kept import is_kept
    from core.study.negative_control import control_key

    if keep is None:
        return None, not_made("BLUELIGHT_WORLDS=off")
    if not spare_core():
        return None, not_made("one core only")
    if is_kept(keep, control_key(span)):
        return None, f"kept already in {keep}"
    need, free = 2 * world_mb(int(span["days"])), free_memory_mb()
    if free is not None and free < need:  # both processes at once, not one after the other: swapping is worse
        return None, not_made(
            f"{free / 1024:.1f} GB of memory free, and both at once need about {need / 1024:.1f} GB"
        )
    return stack.enter_context(beside(make_control_worlds, dict(span), keep, positive)), ""


def not_made(why: str) -> str:
    """What became of control worlds that were not made ahead."""
    return f"not made ({why}); the first experiment with its controls on this data set simulates them"


def make_control_worlds(span: dict[str, Any], keep: Path, positive: bool) -> None:
    """The control worlds of the data set made from ``span``, in ``keep`` (the process beside's work)."""
    from core.io import open_engine
    from core.study.ahead import make_control_worlds as make

    make(open_engine(), span, keep, positive=positive)
