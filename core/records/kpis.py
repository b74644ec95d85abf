"""Response-time KPIs: per-incident response times under the clock-start rule, and their summaries.

Response time = clock start (:func:`core.records.categories.clock_start`, each category by its own rule) to the
first vehicle on scene. An incident no vehicle reached (hear and treat, or every vehicle stood down) has no response
time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.records.categories import (
    CATEGORY_A,
    CATEGORY_A_TARGET_S,
    MOMENTS,
    TARGET_S,
    Category,
    ClockRules,
    clock_start,
)
from core.records.incidents import Dataset, epoch_ns

__all__ = ["ResponseSummary", "calls_waiting", "response_times", "summarise"]


def response_times(ds: Dataset, rules: ClockRules | None = None) -> pd.DataFrame:
    """One row per incident: ``incident_id, category, ccg, call_time, clock_start, first_arrival, response_s``.

    The clock starts by ``rules`` (default: the bundled 2016 rules, :func:`core.records.categories.read_clock_rules`).
    """
    inc = ds.incidents.set_index("incident_id")
    r = ds.responses
    first_arrival = r.groupby("incident_id")["arrival_time"].min().reindex(inc.index)
    moments = {
        "call_time": inc["call_time"],
        "first_dispatch": r.groupby("incident_id")["dispatch_time"].min().reindex(inc.index),
        **{m: pd.to_datetime(inc[m], utc=True) for m in MOMENTS if m in inc and m != "call_time"},
    }
    start = clock_start(inc["category"], moments, rules)
    out = pd.DataFrame(
        {
            "category": inc["category"],
            "ccg": inc["ccg"],
            "call_time": inc["call_time"],
            "clock_start": start,
            "first_arrival": first_arrival,
        }
    )
    out["response_s"] = (out["first_arrival"] - out["clock_start"]).dt.total_seconds()
    return out.reset_index()


@dataclass(frozen=True)
class ResponseSummary:
    """Mean, 90th centile and share within target of a set of response times (seconds)."""

    n: int
    mean_s: float
    p90_s: float
    within_target: float
    target_s: int

    @classmethod
    def of(cls, response_s: pd.Series | np.ndarray, target_s: int) -> ResponseSummary:
        """Summarise the finite values of ``response_s``."""
        values = np.asarray(response_s, dtype=float)
        values = values[np.isfinite(values)]
        if values.size == 0:
            return cls(0, float("nan"), float("nan"), float("nan"), target_s)
        return cls(
            n=int(values.size),
            mean_s=float(values.mean()),
            p90_s=float(np.percentile(values, 90)),
            within_target=float((values <= target_s).mean()),
            target_s=target_s,
        )


def summarise(times: pd.DataFrame) -> dict[str, ResponseSummary]:
    """Summaries for Category A together and for each category present (keys ``"A"``, ``"red1"``, …)."""
    out = {
        "A": ResponseSummary.of(
            times.loc[times["category"].isin(list(CATEGORY_A)), "response_s"], CATEGORY_A_TARGET_S
        )
    }
    for cat in sorted(times["category"].dropna().unique()):
        out[cat] = ResponseSummary.of(
            times.loc[times["category"] == cat, "response_s"], TARGET_S[Category(cat)]
        )
    return out


def calls_waiting(call_time: pd.Series, sent_time: pd.Series, at: pd.DatetimeIndex) -> npt.NDArray[np.int64]:
    """The stack as the record shows it: calls answered but not yet sent a vehicle, at each time of ``at``.

    ``sent_time`` is each call's first dispatch (aligned with ``call_time``). A call never sent a vehicle (hear and
    treat, closed by a welfare callback, or the data ends first) does not count: the record cannot say how long it
    waited.
    """
    sent = sent_time.notna().to_numpy()
    start = np.sort(epoch_ns(call_time[sent]))
    end = np.sort(epoch_ns(sent_time[sent]))
    t = at.as_unit("ns").asi8
    return np.asarray(
        np.searchsorted(start, t, side="right") - np.searchsorted(end, t, side="right"), dtype=np.int64
    )
