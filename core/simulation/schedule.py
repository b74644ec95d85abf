"""The events of a simulation known before it runs: shifts (their starts, vacancies, ends and breaks due) and calls.

They were pushed on the event heap one by one: a year's 1.2 million entries made every later push and pop climb a
deep heap. Sorted once here instead, they are merged with the heap of the events the run makes
(``core.simulation.events._Simulation.run``), and each keeps the sequence number those pushes gave it (shift by
shift its start or vacancy, end and break due; then call by call), so the order at equal times is the heap's.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from core.simulation.model import Calls, Event, Fleet

__all__ = ["FixedEvents", "fixed_events"]


@dataclass(frozen=True)
class FixedEvents:
    """The known events, made as they are consumed, and how many there are (the sequence numbers they take)."""

    rows: Iterator[tuple[float, int, int, int]]
    """(time, kind, sequence number, argument), in the heap's order."""
    count: int


def fixed_events(f: Fleet, c: Calls, *, first_seq: int) -> FixedEvents:
    """The run's known events, numbered from ``first_seq`` in the order they used to be pushed."""
    n_shift = len(f.shift_start_s)
    staffed = np.ones(n_shift, dtype=bool) if f.shift_vacant is None else ~f.shift_vacant
    due = np.zeros(n_shift, dtype=bool) if f.break_due_s is None else staffed & np.isfinite(f.break_due_s)
    slots = np.where(staffed, 2, 1) + due  # events each shift pushed
    first = first_seq + np.concatenate(([0], np.cumsum(slots)[:-1])).astype(np.int64)
    calls = np.arange(len(c), dtype=np.int64)
    vehicle = f.shift_vehicle.astype(np.int64)
    t = np.concatenate(
        (
            f.shift_start_s.astype(float),
            f.shift_end_s[staffed].astype(float),
            np.zeros(0) if f.break_due_s is None else f.break_due_s[due].astype(float),
            (c.t_s + c.ready_s).astype(float),
        )
    )
    kind = np.concatenate(
        (
            np.where(staffed, int(Event.SHIFT_START), int(Event.VACANCY)),
            np.full(int(staffed.sum()), int(Event.SHIFT_END)),
            np.full(int(due.sum()), int(Event.BREAK)),
            np.full(len(c), int(Event.CALL)),
        )
    )
    seq = np.concatenate((first, first[staffed] + 1, first[due] + 2, first_seq + int(slots.sum()) + calls))
    arg = np.concatenate(
        (np.where(staffed, vehicle, np.arange(n_shift)), vehicle[staffed], vehicle[due], calls)
    )
    order = np.lexsort((seq, kind, t))
    return FixedEvents(_rows(t[order], kind[order], seq[order], arg[order]), len(t))


def _rows(*columns: npt.NDArray[Any], chunk: int = 65_536) -> Iterator[tuple[Any, ...]]:
    """The arrays' rows as tuples of Python values, a chunk at a time.

    A year's 1.2 million events made tuples at once would hold about 180 MB until the end of the run.
    """
    for start in range(0, len(columns[0]), chunk):
        yield from zip(*(c[start : start + chunk].tolist() for c in columns), strict=True)
