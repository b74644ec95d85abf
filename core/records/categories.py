"""Call categories, their response-time targets, and when the response clock starts.

Two schemes are understood:

- pre-2017 (the study's data): ``red1`` and ``red2`` make up Category A, target 8 minutes; Category C is
  ``green1`` (20 min), ``green2`` (30 min), ``green3`` (1 h) and ``green4`` (4 h).
- the Ambulance Response Programme (ARP, from 2017): ``C1`` (mean 7 min, 90th centile 15), ``C2`` (mean 18,
  90th centile 40), ``C3`` (90th centile 120 min), ``C4`` (90th centile 180 min).

Mapping between them (for comparing a 2016 replay with today's standards; ARP re-triaged calls, so this is a
correspondence of urgency, not a one-to-one identity): red1 → C1, red2 → C2, green1 → C2, green2 → C3,
green3 → C3, green4 → C4; and back, C1 → red1, C2 → red2, C3 → green2, C4 → green4.

Clock start: Category A (and C1) from the call being answered; every other category from the earliest of the first
vehicle dispatched, the category being determined, or 240 s after the call was answered.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
import pandas as pd

__all__ = [
    "ARP_FROM_PRE2017",
    "CATEGORY_A",
    "CATEGORY_A_TARGET_S",
    "PRE2017_FROM_ARP",
    "TARGET_S",
    "Category",
    "clock_start",
]


class Category(StrEnum):
    """Every category a data set may use."""

    RED1 = "red1"
    RED2 = "red2"
    GREEN1 = "green1"
    GREEN2 = "green2"
    GREEN3 = "green3"
    GREEN4 = "green4"
    C1 = "C1"
    C2 = "C2"
    C3 = "C3"
    C4 = "C4"


CATEGORY_A = frozenset({Category.RED1, Category.RED2})
"""Category A: the calls the study replayed."""

TARGET_S: dict[Category, int] = {
    Category.RED1: 8 * 60,
    Category.RED2: 8 * 60,
    Category.GREEN1: 20 * 60,
    Category.GREEN2: 30 * 60,
    Category.GREEN3: 60 * 60,
    Category.GREEN4: 4 * 3600,
    Category.C1: 7 * 60,
    Category.C2: 18 * 60,
    Category.C3: 120 * 60,
    Category.C4: 180 * 60,
}
"""The headline target of each category in seconds (a mean for C1 and C2, a 90th centile for C3 and C4, the time
to reach a share of calls for the pre-2017 scheme)."""

CATEGORY_A_TARGET_S = TARGET_S[Category.RED1]
"""Category A's target: 8 minutes (480 s), the "within 8 minutes" of every Category A summary."""

ARP_FROM_PRE2017: dict[Category, Category] = {
    Category.RED1: Category.C1,
    Category.RED2: Category.C2,
    Category.GREEN1: Category.C2,
    Category.GREEN2: Category.C3,
    Category.GREEN3: Category.C3,
    Category.GREEN4: Category.C4,
}
"""Pre-2017 category to its ARP counterpart (module docstring)."""

PRE2017_FROM_ARP: dict[Category, Category] = {
    Category.C1: Category.RED1,
    Category.C2: Category.RED2,
    Category.C3: Category.GREEN2,
    Category.C4: Category.GREEN4,
}
"""ARP category to its pre-2017 counterpart (module docstring)."""

CLOCK_FROM_ANSWER = frozenset({Category.RED1, Category.RED2, Category.C1})
"""Categories whose clock starts when the call is answered."""

LATEST_CLOCK_START_S = 240
"""For the other categories the clock starts at the latest this long after the call is answered."""


def clock_start(
    category: pd.Series, call_time: pd.Series, first_dispatch: pd.Series, category_time: pd.Series
) -> pd.Series:
    """The response clock start of each incident (all series aligned, times tz-aware; NaT where unknown).

    >>> t = pd.Series(pd.to_datetime(["2016-01-04 08:00", "2016-01-04 08:00"], utc=True))
    >>> later = t + pd.Timedelta(minutes=10)
    >>> clock_start(pd.Series(["red2", "green2"]), t, later, later).dt.strftime("%H:%M:%S").tolist()
    ['08:00:00', '08:04:00']
    """
    latest = call_time + pd.Timedelta(seconds=LATEST_CLOCK_START_S)
    earliest = pd.concat([first_dispatch, category_time, latest], axis=1).min(axis=1)
    from_answer = category.isin([c.value for c in CLOCK_FROM_ANSWER]).to_numpy()
    return pd.Series(np.where(from_answer, call_time, earliest), index=call_time.index).astype(
        call_time.dtype
    )
