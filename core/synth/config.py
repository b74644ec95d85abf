"""The synthetic year's calibration, read into typed sections.

One JSON file (``core/data/synth/london_2016.json``), every number with its source or marked as an assumption.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from core.io.config import read_config

__all__ = ["Demand", "FleetPlan", "Shift", "SynthConfig", "read_synth_config"]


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


def _drop_notes(section: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in section.items() if not k.endswith("source")}


def read_synth_config(path: Path | None = None) -> SynthConfig:
    """Read the calibration file (default: the bundled London 2016 one).

    Raises
    ------
    ConfigError
        Naming the file and the missing or malformed section.
    """
    path = path or Path(str(resources.files("core") / "data" / "synth" / "london_2016.json"))

    def build(doc: dict[str, Any]) -> SynthConfig:
        d = doc["demand"]
        f = doc["fleet"]
        cats = doc["categories"]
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
            ),
            category_share={k: float(v) for k, v in cats["share"].items()},
            urgent=frozenset(cats["urgent"]),
            chief_complaints={k: dict(v) for k, v in _drop_notes(doc["chief_complaints"]).items()},
            plans={k: dict(v) for k, v in _drop_notes(doc["plans"]).items()},
            job_cycle=_drop_notes(doc["job_cycle"]),
            fleet=FleetPlan(
                aeu_units=int(f["aeu_units"]),
                fru_units=int(f["fru_units"]),
                min_aeu_per_station=int(f["min_aeu_per_station"]),
                shifts=tuple(
                    Shift(int(s["start_hour"]), int(s["hours"]), float(s["share"])) for s in f["shifts"]
                ),
            ),
            source=path,
        )

    return read_config(path, "synthetic-data configuration", build)
