"""The synthetic year's calibration, read into typed sections.

One JSON file (``core/data/synth/london_2016.json``), every number with its source or marked as an assumption.
Reading it checks every number: none negative, every share and probability within [0, 1], and the handover
distribution with support (a positive median and hour factors), each failure naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

from core.bundled import bundled_path
from core.config import read_config
from core.dispatch.reap import ReapRules
from core.dispatch.stack import PRIORITY, StackRules
from core.errors import ConfigError

__all__ = [
    "PLANS",
    "Demand",
    "DispatchRules",
    "FleetPlan",
    "Scenario",
    "Shift",
    "SynthConfig",
    "read_synth_config",
]


PLANS = {
    "fru+aeu": (True, 1),
    "fru+2aeu": (True, 2),
    "aeu": (False, 1),
    "fru": (True, 0),
    "none": (False, 0),
}
"""Plan name -> (send an FRU, AEUs to send). With ``dispatch.first_unit_any_type`` a Category A call's first unit
is the nearest of either type whatever its plan says (an AEU sent first stands for one of the plan's AEUs)."""


@dataclass(frozen=True)
class DispatchRules:
    """The 2016 dispatch rules the simulation follows for Category A (``dispatch`` in the file)."""

    first_unit_any_type: bool = True
    """Category A's first unit is the nearest available resource of either type."""
    second_unit: frozenset[str] = frozenset()
    """Categories that get a second resource where one is free (Red 1)."""


@dataclass(frozen=True)
class Demand:
    """How many calls, when, and where."""

    incidents_per_day: float
    month_factor: tuple[float, ...]
    weekday_factor: tuple[float, ...]
    hour_share_weekday: tuple[float, ...]
    hour_share_weekend: tuple[float, ...]
    overdispersion: float
    spatial_fire_share: float
    jitter_m: float
    grid_m: float
    surge_days: dict[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)
    """``MM-DD`` -> 24 multipliers of that day's demand by London hour of day (New Year's night)."""
    factor: float = 1.0
    """Every day's demand times this (a scenario's)."""

    def forecast(self, day: date) -> float:
        """The day's planned-for demand relative to an average day: month times weekday factor.

        What a roster can follow: not the day's random effect, a surge or a scenario.
        """
        return self.month_factor[day.month - 1] * self.weekday_factor[day.weekday()]

    @property
    def forecast_peak(self) -> float:
        """The largest :meth:`forecast` of any day of any year."""
        return max(self.month_factor) * max(self.weekday_factor)


@dataclass(frozen=True)
class Scenario:
    """A documented what-if on top of the calibration: demand and handovers times a factor."""

    demand_factor: float
    handover_factor: float


@dataclass(frozen=True)
class Shift:
    """A shift pattern: local start hour, length, and the share of units working it."""

    start_hour: int
    hours: int
    share: float


@dataclass(frozen=True)
class FleetPlan:
    """How many units of each type, and their shifts."""

    aeu_units: int
    fru_units: int
    min_aeu_per_station: int
    shifts: tuple[Shift, ...]
    break_after_h: float = 0.0
    """A crew's meal break falls due this long into its shift (0: no breaks)."""
    break_minutes: float = 0.0
    off_road_share: float = 0.0
    """Each vehicle-shift is not staffed with this probability."""
    roster_follows_demand: bool = False
    """Staff each day's shifts in proportion to the day's forecast demand (:meth:`Demand.forecast`); the unit
    counts are then those of an average day."""


@dataclass(frozen=True)
class SynthConfig:
    """The whole calibration (sections as in the file)."""

    name: str
    description: str
    demand: Demand
    category_share: dict[str, float]
    urgent: frozenset[str]
    chief_complaints: dict[str, dict[str, float]]
    plans: dict[str, dict[str, float]]
    job_cycle: dict[str, Any]
    fleet: FleetPlan
    source: Path
    stack: StackRules = dataclasses.field(default_factory=StackRules)
    stack_rank: dict[str, int] = dataclasses.field(default_factory=lambda: dict(PRIORITY))
    """Each category's place on the stack (``stack.rank``; categories may share one)."""
    scenarios: dict[str, Scenario] = dataclasses.field(default_factory=dict)
    dispatch: DispatchRules = dataclasses.field(default_factory=DispatchRules)
    reap: ReapRules = dataclasses.field(default_factory=ReapRules)

    def with_scenario(self, name: str | None) -> SynthConfig:
        """The calibration under scenario ``name`` (None: as it is).

        Raises
        ------
        ConfigError
            For a scenario the file does not define.
        """
        if name is None:
            return self
        if name not in self.scenarios:
            msg = f"{self.source.name}: no scenario {name!r} (it has {', '.join(sorted(self.scenarios)) or 'none'})"
            raise ConfigError(msg)
        s = self.scenarios[name]
        cycle = {
            **self.job_cycle,
            "handover_median_s": self.job_cycle["handover_median_s"] * s.handover_factor,
        }
        return dataclasses.replace(
            self,
            demand=dataclasses.replace(self.demand, factor=self.demand.factor * s.demand_factor),
            job_cycle=cycle,
        )


def _drop_notes(section: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in section.items() if not k.endswith("source")}


def _is_share(name: str) -> bool:
    return any(w in name for w in ("share", "probability")) or name.startswith(
        ("plans.", "chief_complaints.")
    )


def _check_numbers(doc: Any, path: Path, name: str = "") -> None:
    """Refuse negative numbers anywhere, and shares or probabilities outside [0, 1] (module docstring).

    Raises
    ------
    ConfigError
        Naming the file and the dotted field.
    """
    if isinstance(doc, dict):
        for k, v in dict.items(doc):
            _check_numbers(v, path, f"{name}.{k}" if name else str(k))
    elif isinstance(doc, list):
        for k, v in enumerate(doc):
            _check_numbers(v, path, f"{name}[{k}]")
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        problem = None
        if not math.isfinite(doc):
            problem = "not a finite number"
        elif doc < 0:
            problem = "negative"
        elif _is_share(name) and doc > 1:
            problem = "a share or probability, so at most 1"
        if problem:
            msg = f"{path.name}, field {name!r}: {problem} ({doc})"
            raise ConfigError(msg)


def _flag(doc: dict[str, Any], key: str, path: Path, section: str) -> bool:
    """A true/false setting (absent: false); anything else is refused, as ``"false"`` would read as true."""
    value = doc.get(key, False)
    if not isinstance(value, bool):
        msg = f"{path.name}, field '{section}.{key}': true or false, not {value!r}"
        raise ConfigError(msg)
    return value


def _stack_rank(doc: dict[str, Any], path: Path) -> dict[str, int]:
    """``stack.rank``: each category's place on the stack (0 first, at most one place per category)."""
    ranks = {c: int(doc.get("rank", PRIORITY)[c]) for c in PRIORITY}
    if any(not 0 <= r < len(PRIORITY) for r in ranks.values()):
        msg = f"{path.name}, field 'stack.rank': places run from 0 to {len(PRIORITY) - 1}"
        raise ConfigError(msg)
    return ranks


def _rank_of(value: Any, ranks: dict[str, int], path: Path, field: str) -> int:
    """The stack place of the category named ``value`` (a message naming the file and the field if it is none)."""
    if value not in PRIORITY:
        msg = f"{path.name}, field {field!r}: {value!r} is not a category ({', '.join(PRIORITY)})"
        raise ConfigError(msg)
    return ranks[value]


def _stack_rules(doc: dict[str, Any], path: Path, ranks: dict[str, int]) -> StackRules:
    """The ``stack`` section (categories at their ``ranks``); a rule switched off by ``null``."""

    def rank(key: str, off: int) -> int:
        return off if doc.get(key) is None else _rank_of(doc[key], ranks, path, f"stack.{key}")

    reach_km = doc["reach_km"]
    reach = [math.inf] * len(PRIORITY)
    for c in PRIORITY:  # categories sharing a place share the shortest reach
        reach[ranks[c]] = min(reach[ranks[c]], float(reach_km[c]) * 1000.0)
    settings: dict[str, Any] = {
        "reach_m": tuple(reach),
        "fru_up_to": rank("fru_up_to", -1),
        "divert_up_to": rank("divert_up_to", -1),
        "divert_from": rank("divert_from", len(PRIORITY)),
        "welfare_from": rank("welfare_from", len(PRIORITY)),
        "welfare_after_s": float(doc["welfare_after_minutes"]) * 60.0,
        "welfare_every_s": float(doc["welfare_every_minutes"]) * 60.0,
        "welfare_cancel_share": float(doc["welfare_cancel_share"]),
        "welfare_upgrade_share": float(doc["welfare_upgrade_share"]),
        "cars_lower_if_no_category_a": _flag(doc, "cars_lower_if_no_category_a", path, "stack"),
    }
    try:
        return StackRules(**settings)
    except ConfigError as err:
        msg = f"{path.name}, field 'stack': {err}"
        raise ConfigError(msg) from err


def _shares_add_up(table: dict[str, Any], path: Path, field: str) -> dict[str, float]:
    """A table of shares (``{"aeu": 0.8, "none": 0.2}``) that add up to 1, each named in the message if not."""
    shares = {str(k): float(v) for k, v in table.items()}
    if abs(sum(shares.values()) - 1.0) > 1e-6:
        msg = f"{path.name}, field {field!r}: the shares add up to {sum(shares.values()):g}, not 1"
        raise ConfigError(msg)
    return shares


def _plans(doc: dict[str, Any], path: Path, categories: dict[str, float]) -> dict[str, dict[str, float]]:
    """``plans``: for each category, shares of the known plan types (:data:`PLANS`) that add up to 1."""
    plans = {}
    for cat in _drop_notes(doc):
        for kind in doc[cat]:
            if kind not in PLANS:
                msg = (
                    f"{path.name}, field 'plans.{cat}.{kind}': unknown plan type (one of {', '.join(PLANS)})"
                )
                raise ConfigError(msg)
        plans[cat] = _shares_add_up(doc[cat], path, f"plans.{cat}")
    missing = sorted(set(categories) - set(plans))
    if missing:
        msg = f"{path.name}, field 'plans': no plan for {', '.join(missing)}"
        raise ConfigError(msg)
    return plans


def _shifts(doc: list[dict[str, Any]], path: Path) -> tuple[Shift, ...]:
    """``fleet.shifts``: start hours in 0-23, lengths of 1-24 hours, shares of the units that add up to 1."""
    for k, sh in enumerate(doc):
        if not 0 <= int(sh["start_hour"]) <= 23 or not 1 <= int(sh["hours"]) <= 24:
            msg = f"{path.name}, field 'fleet.shifts[{k}]': a start hour 0-23 and 1-24 hours, not {dict(sh)}"
            raise ConfigError(msg)
    _shares_add_up({str(k): sh["share"] for k, sh in enumerate(doc)}, path, "fleet.shifts[].share")
    return tuple(Shift(int(sh["start_hour"]), int(sh["hours"]), float(sh["share"])) for sh in doc)


def _dispatch_rules(doc: dict[str, Any], path: Path) -> DispatchRules:
    second = [str(c) for c in doc.get("second_unit", [])]
    unknown = sorted(set(second) - set(PRIORITY))
    if unknown:
        msg = f"{path.name}, field 'dispatch.second_unit': {', '.join(unknown)} is not a category"
        raise ConfigError(msg)
    return DispatchRules(_flag(doc, "first_unit_any_type", path, "dispatch"), frozenset(second))


def _reap_rules(doc: dict[str, Any], path: Path, ranks: dict[str, int]) -> ReapRules:
    """The ``reap`` section: triggers per level above 1, actions by level (:mod:`core.dispatch.reap`)."""
    levels = doc["levels"]
    for k, lv in enumerate(levels):
        if int(lv["level"]) != k + 1:
            msg = f"{path.name}, field 'reap.levels[{k}].level': levels run 1, 2, ... in order, not {lv['level']!r}"
            raise ConfigError(msg)
    above = levels[1:]

    def rank(key: str) -> int:
        return _rank_of(doc[key], ranks, path, f"reap.{key}")

    settings: dict[str, Any] = {
        "review_s": float(doc["review_minutes"]) * 60.0,
        "stack_calls": tuple(float(lv["stack_calls"]) for lv in above),
        "oldest_wait_s": tuple(float(lv["oldest_wait_minutes"]) * 60.0 for lv in above),
        "oldest_up_to": rank("oldest_wait_up_to"),
        "hear_and_treat_share": tuple(float(lv["hear_and_treat_share"]) for lv in levels),
        "hear_and_treat_from": rank("hear_and_treat_from"),
        "hold_at_level": int(doc["hold_at_level"]),
        "hold_from": rank("hold_from"),
        "hold_max_s": float(doc.get("hold_max_minutes", math.inf)) * 60.0,
        "overtime_at_level": int(doc["overtime_at_level"]),
        "overtime_fill_share": float(doc["overtime_fill_share"]),
    }
    try:
        return ReapRules(**settings)
    except ConfigError as err:  # the rules' own checks: named by section
        msg = f"{path.name}, field 'reap': {err}"
        raise ConfigError(msg) from err


def _check_handover(jc: dict[str, Any], path: Path) -> None:
    hours = [float(x) for x in jc["handover_by_hour"]]
    problem = None
    if not float(jc["handover_median_s"]) > 0:
        problem, key = "must be positive: the handover distribution needs support", "handover_median_s"
    elif len(hours) != 24 or not all(h > 0 for h in hours):
        problem, key = "24 positive factors, one per hour of day", "handover_by_hour"
    if problem:
        msg = f"{path.name}, field 'job_cycle.{key}': {problem}"
        raise ConfigError(msg)


PER_CATEGORY = ("call_handling_median_s", "call_handling_sigma", "convey_probability")
"""The job-cycle fields given per category; ``call_handling_sigma`` may also be one number for every category."""


def _per_category(jc: dict[str, Any], categories: list[str], path: Path) -> dict[str, Any]:
    """``jc`` with each :data:`PER_CATEGORY` field a table of every category (a number spread to all)."""
    out = dict(jc)
    for key in PER_CATEGORY:
        value = jc.get(key)
        if isinstance(value, (int, float)) and key == "call_handling_sigma":
            value = dict.fromkeys(categories, value)
        missing = [c for c in categories if not isinstance(value, dict) or c not in value]
        if missing or not isinstance(value, dict):
            msg = (
                f"{path.name}, field 'job_cycle.{key}': one value per category, missing {', '.join(missing)}"
            )
            raise ConfigError(msg)
        out[key] = {c: float(value[c]) for c in categories}
    return out


def read_synth_config(path: Path | None = None) -> SynthConfig:
    """Read the calibration file (default: the bundled London 2016 one).

    Raises
    ------
    ConfigError
        Naming the file and the missing or malformed section.
    """
    path = path or bundled_path("synth", "london_2016.json")

    def build(doc: dict[str, Any]) -> SynthConfig:
        _check_numbers(doc, path)
        d = doc["demand"]
        f = doc["fleet"]
        cats = doc["categories"]
        _check_handover(doc["job_cycle"], path)
        surge = {
            str(day): tuple(float(x) for x in hours) for day, hours in dict.items(d.get("surge_days", {}))
        }
        if any(len(h) != 24 for h in surge.values()):
            msg = f"{path.name}, field 'demand.surge_days': 24 factors a day, one per hour"
            raise ConfigError(msg)
        brk = f.get("meal_break") or {"after_hours": 0, "minutes": 0}
        ranks = _stack_rank(doc["stack"], path) if "stack" in doc else dict(PRIORITY)
        return SynthConfig(
            name=str(doc["name"]),
            description=str(doc.get("description", "")),
            demand=Demand(
                incidents_per_day=float(d["incidents_per_day"]),
                month_factor=tuple(float(x) for x in d["month_factor"]),
                weekday_factor=tuple(float(x) for x in d["weekday_factor"]),
                hour_share_weekday=tuple(float(x) for x in d["hour_share_weekday"]),
                hour_share_weekend=tuple(float(x) for x in d["hour_share_weekend"]),
                overdispersion=float(d["overdispersion"]),
                spatial_fire_share=float(d["spatial_fire_share"]),
                jitter_m=float(d["jitter_m"]),
                grid_m=float(d["grid_m"]),
                surge_days=surge,
            ),
            category_share={k: float(v) for k, v in cats["share"].items()},
            urgent=frozenset(cats["urgent"]),
            chief_complaints={k: dict(v) for k, v in _drop_notes(doc["chief_complaints"]).items()},
            plans=_plans(doc["plans"], path, cats["share"]),
            job_cycle=_per_category(_drop_notes(doc["job_cycle"]), list(cats["share"]), path),
            fleet=FleetPlan(
                aeu_units=int(f["aeu_units"]),
                fru_units=int(f["fru_units"]),
                min_aeu_per_station=int(f["min_aeu_per_station"]),
                shifts=_shifts(f["shifts"], path),
                break_after_h=float(brk["after_hours"]),
                break_minutes=float(brk["minutes"]),
                off_road_share=float(f.get("off_road_share", 0.0)),
                roster_follows_demand=_flag(f, "roster_follows_demand", path, "fleet"),
            ),
            source=path,
            stack=_stack_rules(doc["stack"], path, ranks) if "stack" in doc else StackRules(),
            stack_rank=ranks,
            scenarios={
                str(k): Scenario(float(v["demand_factor"]), float(v["handover_factor"]))
                for k, v in dict.items(d.get("scenarios", {}))
            },
            dispatch=_dispatch_rules(doc["dispatch"], path) if "dispatch" in doc else DispatchRules(False),
            reap=_reap_rules(doc["reap"], path, ranks) if "reap" in doc else ReapRules(),
        )

    return read_config(path, "synthetic-data configuration", build)
