"""Call categories, their response-time targets, and when the response clock starts.

Two schemes are understood:

- pre-2017 (the study's data): ``red1`` and ``red2`` make up Category A, target 8 minutes; Category C is
  ``green1`` (20 min), ``green2`` (30 min), ``green3`` (1 h) and ``green4`` (4 h).
- the Ambulance Response Programme (ARP, from 2017): ``C1`` (mean 7 min, 90th centile 15), ``C2`` (mean 18,
  90th centile 40), ``C3`` (90th centile 120 min), ``C4`` (90th centile 180 min).

Mapping between them (for comparing a 2016 replay with today's standards; ARP re-triaged calls, so this is a
correspondence of urgency, not a one-to-one identity): red1 → C1, red2 → C2, green1 → C2, green2 → C3,
green3 → C3, green4 → C4; and back, C1 → red1, C2 → red2, C3 → green2, C4 → green4.

Clock start (:class:`ClockRules`, from ``core/data/clocks_2016.json``): Red 1 (and C1) from the call being
connected; Red 2 from the earliest of the chief complaint identified, the disposition (the category) reached, or
60 s after connect (Dispatch on Disposition, 2016); every other category from the earliest of the first vehicle
dispatched, the category being determined, or 240 s after the call was answered.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import pandas as pd

from core.bundled import bundled_path
from core.config import read_config
from core.errors import ConfigError

__all__ = [
    "ARP_FROM_PRE2017",
    "CATEGORY_A",
    "CATEGORY_A_TARGET_S",
    "MOMENTS",
    "PRE2017_FROM_ARP",
    "TARGET_S",
    "Category",
    "ClockMoment",
    "ClockRules",
    "clock_rules_from",
    "clock_start",
    "read_clock_rules",
    "target_of",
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


def target_of(category: str) -> int | None:
    """``category``'s target in seconds (:data:`TARGET_S`), or None for a category the schemes do not name.

    >>> target_of("red2"), target_of("green4"), target_of("amber")
    (480, 14400, None)
    """
    return TARGET_S.get(Category(category)) if category in Category.__members__.values() else None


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

MOMENTS = ("call_time", "chief_complaint_time", "category_time", "first_dispatch")
"""The moments a clock may start from: the call answered (connected), the chief complaint identified, the category
(the disposition) determined, the first vehicle dispatched. Each but the first may be unknown for a call."""


@dataclass(frozen=True)
class ClockMoment:
    """One candidate start of a category's clock: a moment of the call, ``after_s`` later."""

    moment: str
    after_s: float = 0.0


@dataclass(frozen=True)
class ClockRules:
    """When each category's response clock starts: the earliest of its moments that are known.

    Data, not code (``core/data/clocks_2016.json``, :func:`read_clock_rules`): the rules changed over the years
    (Dispatch on Disposition moved Red 2's start in 2016), and a service's own rules may differ.
    """

    earliest_of: dict[str, tuple[ClockMoment, ...]]
    source: dict[str, str]

    def start(self, category: pd.Series, moments: dict[str, pd.Series]) -> pd.Series:
        """Each incident's clock start (series aligned, times tz-aware); an absent moment counts as unknown."""
        call_time = moments["call_time"]
        out = pd.Series(call_time.to_numpy(), index=call_time.index)
        for cat, rule in self.earliest_of.items():
            rows = (category == cat).to_numpy()
            if not rows.any():
                continue
            candidates = [
                moments[m.moment][rows] + pd.Timedelta(seconds=m.after_s) for m in rule if m.moment in moments
            ]
            earliest = pd.concat(candidates, axis=1).min(axis=1) if candidates else call_time[rows]
            out[rows] = earliest.fillna(call_time[rows]).to_numpy()
        return out.astype(call_time.dtype)


def clock_rules_from(doc: dict[str, Any], name: str) -> ClockRules:
    """The rules of a parsed clock-rules document (``{"categories": {cat: {"earliest_of": [...], "source"}}}``).

    Raises
    ------
    ConfigError
        Naming ``name`` and the field: a category or moment Bluelight does not know, a negative delay, a rule with
        no moment, a category left without a rule.
    """
    rules: dict[str, tuple[ClockMoment, ...]] = {}
    sources: dict[str, str] = {}
    known = {c.value for c in Category}
    table = doc["categories"]
    for cat in table:
        spec = table[cat]  # indexed, not .items(): a missing field is then named with its whole path
        where = f"{name}, field 'categories.{cat}"
        if cat not in known:
            msg = f"{where}': unknown category (one of {', '.join(sorted(known))})"
            raise ConfigError(msg)
        moments = []
        for k, m in enumerate(spec["earliest_of"]):
            moment, after = str(m["moment"]), float(m.get("after_s", 0.0))
            if moment not in MOMENTS:
                msg = f"{where}.earliest_of[{k}].moment': unknown moment {moment!r} (one of {', '.join(MOMENTS)})"
                raise ConfigError(msg)
            if not after >= 0:
                msg = f"{where}.earliest_of[{k}].after_s': {after:g} is negative (a clock never starts early)"
                raise ConfigError(msg)
            moments.append(ClockMoment(moment, after))
        if not moments:
            msg = f"{where}.earliest_of': no moment to start the clock from"
            raise ConfigError(msg)
        rules[cat], sources[cat] = tuple(moments), str(spec["source"])
    missing = sorted(known - set(rules))
    if missing:
        msg = f"{name}, field 'categories': no clock rule for {', '.join(missing)}"
        raise ConfigError(msg)
    return ClockRules(rules, sources)


def read_clock_rules(path: Path | None = None) -> ClockRules:
    """The clock rules in ``path`` (default: the bundled 2016 rules, read once)."""
    if path is None:
        return _bundled_clock_rules()
    return read_config(path, "clock-rules file", lambda doc: clock_rules_from(doc, path.name))


@functools.cache
def _bundled_clock_rules() -> ClockRules:
    return read_clock_rules(bundled_path("clocks_2016.json"))


def clock_start(
    category: pd.Series, moments: dict[str, pd.Series], rules: ClockRules | None = None
) -> pd.Series:
    """The response clock start of each incident under ``rules`` (default: the bundled 2016 rules).

    ``moments`` maps :data:`MOMENTS` to series aligned with ``category`` (tz-aware, NaT where unknown); only
    ``call_time`` is required.

    >>> t = pd.Series(pd.to_datetime(["2016-01-04 08:00", "2016-01-04 08:00"], utc=True))
    >>> later = t + pd.Timedelta(minutes=10)
    >>> moments = {"call_time": t, "first_dispatch": later, "category_time": later}
    >>> clock_start(pd.Series(["red2", "green2"]), moments).dt.strftime("%H:%M:%S").tolist()
    ['08:01:00', '08:04:00']
    """
    return (rules or read_clock_rules()).start(category, moments)
