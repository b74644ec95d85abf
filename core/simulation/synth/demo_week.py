"""The bundled demo week, chosen by a rule that looks at call volume, never at waits.

The year generated with the seed has a Category A volume in each of its weeks (Monday to Sunday, wholly in the
year); the demo week is the one whose volume, as the generator makes that week alone with the same seed, is closest
to the median of the year's weeks (the earlier of two equally close). A week generated alone draws the seed's first
seven day effects whatever its dates (seed 2016's are busy: 4-10 January came out 4.5% above its forecast and missed
two calibration bands, issue 13), so the rule compares each candidate with the year, not with the other
candidates, which share those draws. A week chosen for its waits would make the demo a showcase.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, timedelta

import numpy as np

from core.simulation.synth.config import SynthConfig, read_synth_config
from core.simulation.synth.demand import category_a_by_day

__all__ = ["WeekChoice", "median_week"]


@dataclass(frozen=True)
class WeekChoice:
    """The chosen week and what it was chosen from."""

    start: date
    category_a: int
    """Its Category A calls, generated alone."""
    median: float
    """The median Category A calls of the year's weeks."""
    year_weeks: dict[date, int]
    """Each week of the generated year (by its Monday) and its Category A calls."""
    candidates: dict[date, int]
    """Each candidate week, generated alone, and its Category A calls."""


def _mondays(year: int) -> list[date]:
    first = date(year, 1, 1) + timedelta(days=(7 - date(year, 1, 1).weekday()) % 7)
    out = []
    while first + timedelta(days=6) < date(year + 1, 1, 1):
        out.append(first)
        first += timedelta(days=7)
    return out


def median_week(year: int, seed: int, config: SynthConfig | None = None) -> WeekChoice:
    """The week of ``year`` that, generated alone with ``seed``, is closest to the year's median (module docstring)."""
    config = config or read_synth_config()
    jan1 = date(year, 1, 1)
    by_day = category_a_by_day(config, jan1, (date(year + 1, 1, 1) - jan1).days, seed)
    mondays = _mondays(year)
    year_weeks = {m: int(by_day[(m - jan1).days : (m - jan1).days + 7].sum()) for m in mondays}
    median = float(np.median(list(year_weeks.values())))
    candidates = {m: int(category_a_by_day(config, m, 7, seed).sum()) for m in mondays}
    start = min(candidates, key=lambda d: (abs(candidates[d] - median), d))
    return WeekChoice(start, candidates[start], median, year_weeks, candidates)
