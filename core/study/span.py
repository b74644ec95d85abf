"""Evaluating a span of calls from the record around it alone: what lets a worker read a month, not the year.

With the idle model ``home-then-wait`` (the default), and neither the live coverage factor nor the capability
factor weighed, a call's evaluation (:class:`core.study.evaluation.CallEvaluator`) reads the record only within a
margin of the call's time:

- its own responses, sent at most the record's longest dispatch lag after the call (never before it: checked);
- where each vehicle was: the jobs of the shift under way, no longer than the margin; a vehicle whose last job
  ended before the margin is at its station whether the record says so or the read begins after it (no route
  home takes a day), and vehicles tied for a call are taken in the vehicles table's order either way;
- workload: the jobs of the shift so far.

So the record's longest shift (at least :data:`MIN_MARGIN`) before a span, and that or its longest dispatch lag
after it (:func:`margins_of`), give every call in the span the whole record's evaluation
(``tests/core/study/test_span.py`` checks it call by call). The capability factor weighs each category's share of
patients conveyed over the whole record, live coverage the days of demand before a call, and the study's
``interpolate`` model routes towards a vehicle's next job however late: those evaluations read the whole record
(:func:`is_local`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from core.io.dataset import read_dataset
from core.io.stamp import folder_state, read_stamp, write_stamp
from core.records.incidents import Dataset, as_text, epoch_ns, first_row_of
from core.study.idle import DEFAULT_IDLE_MODEL

__all__ = ["MIN_MARGIN", "Known", "is_local", "known", "margins_of", "read_span"]

MIN_MARGIN = pd.Timedelta(hours=24)
"""The least record read on each side of a span: a shift written ``07-19`` in the vehicles table is at most a day."""

_GLOBAL_FACTORS = ("coverage_loss", "capability")
"""Bid factors that read beyond the margin: live coverage (days of demand), capability (the record's conveyances)."""


@dataclass(frozen=True)
class Known:
    """What reading a data set folder whole tells a worker that will read only spans of it."""

    fingerprint: str
    before_s: float
    """The record to read before a span, seconds (:func:`margins_of`)."""
    after_s: float
    """And after it."""
    label: str


def margins_of(ds: Dataset) -> tuple[pd.Timedelta, pd.Timedelta]:
    """How much record before and after a span gives its calls their whole-record evaluation (module docstring).

    Before, the longest shift (at least :data:`MIN_MARGIN`); after, that or the longest dispatch lag.
    """
    shift = MIN_MARGIN
    if ds.shifts is not None and len(ds.shifts):
        shift = max(shift, pd.Timedelta((ds.shifts["end_time"] - ds.shifts["start_time"]).max()))
    r, inc = ds.responses, ds.incidents
    lag = pd.Timedelta(0)
    if len(r):
        row = first_row_of(as_text(r["incident_id"]), as_text(inc["incident_id"]))
        found = row >= 0
        lag_ns = epoch_ns(r["dispatch_time"])[found] - epoch_ns(inc["call_time"])[row[found]]
        lag = pd.Timedelta(int(np.max(lag_ns, initial=0)), "ns")
    return shift, max(shift, lag)


def known(folder: Path, ds: Dataset | None = None) -> tuple[Known, Dataset | None]:
    """The folder's :class:`Known`, from its stamp (:mod:`core.io.stamp`) where its files are unchanged since.

    Otherwise the folder is read whole (``ds``: already read, just now) and stamped; the data set read is returned
    too (None where the stamp was read).
    """
    facts = read_stamp(folder)
    if facts is not None:
        try:
            return Known(
                str(facts["fingerprint"]),
                float(facts["before_s"]),
                float(facts["after_s"]),
                str(facts["label"]),
            ), None
        except (KeyError, TypeError, ValueError):
            pass  # a stamp of another version: made again below
    state = folder_state(folder)
    ds = ds if ds is not None else read_dataset(folder)
    before, after = margins_of(ds)
    made = Known(ds.fingerprint(), before.total_seconds(), after.total_seconds(), ds.meta.label)
    write_stamp(folder, state, asdict(made))
    return made, ds


def is_local(weights: dict[str, float], *, coverage: bool, idle_model: str = DEFAULT_IDLE_MODEL) -> bool:
    """Whether an evaluation with these options reads the record only within the margin (module docstring)."""
    return (
        idle_model == "home-then-wait"
        and not coverage
        and all(weights.get(f, 0.0) <= 0 for f in _GLOBAL_FACTORS)
    )


def read_span(
    folder: Path, lo: pd.Timestamp, hi: pd.Timestamp, known: Known, calls: list[str] | None = None
) -> Dataset:
    """The record that calls from ``lo`` to ``hi`` need: the margins more on each side (:mod:`core.io.span`).

    ``calls``: of the incidents, only these (the calls to evaluate): less to read and to set up, the same
    evaluation (the idle fleet is made of the responses, all of which are read).
    """
    before, after = pd.Timedelta(seconds=known.before_s), pd.Timedelta(seconds=known.after_s)
    return read_dataset(folder, span=(lo - before, hi + after), calls=calls)
