"""Reading travel-time profiles from their JSON files (format: ``docs/data/profiles.md``)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from core.bundled import bundled_path
from core.clock import HOURS_PER_WEEK
from core.errors import ConfigError
from core.routing.network import ROAD_CLASSES
from core.routing.profiles import PROFILE_NAMES, NetworkProfile, Profile, StraightLineProfile
from core.routing.spread import ResidualModel

__all__ = ["bundled_profile_path", "profile_document", "read_profile", "write_profile"]


def bundled_profile_path(name: str) -> Path:
    """The JSON file of a bundled profile (``blue-light``, ``civilian`` or ``straight-line``)."""
    return bundled_path("profiles", f"{name}.json")


def _number(path: Path, doc: dict[str, Any], key: str, *, positive: bool = True) -> float:
    value = doc.get(key)
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or (positive and value <= 0)
    ):
        msg = f"{path.name}, field '{key}': {value!r} is not a {'positive ' if positive else ''}number"
        raise ConfigError(msg)
    return float(value)


def _per_class(path: Path, doc: dict[str, Any], key: str) -> dict[str, Any]:
    table = doc.get(key)
    if not isinstance(table, dict) or set(table) != set(ROAD_CLASSES):
        msg = f"{path.name}, field '{key}': needs exactly the road classes {', '.join(ROAD_CLASSES)}"
        raise ConfigError(msg)
    return table


def read_profile(name_or_path: str | Path) -> Profile:
    """A bundled profile by name, or a profile JSON file by path.

    Raises
    ------
    ConfigError
        Naming the file and the field at fault.
    """
    path = (
        bundled_profile_path(str(name_or_path)) if str(name_or_path) in PROFILE_NAMES else Path(name_or_path)
    )
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError as err:
        msg = f"{path}: no such profile (bundled ones: {', '.join(PROFILE_NAMES)})"
        raise ConfigError(msg) from err
    except json.JSONDecodeError as err:
        msg = f"{path.name}: not valid JSON: {err}"
        raise ConfigError(msg) from err
    if not isinstance(doc, dict):
        msg = f"{path.name}: a profile is a JSON object, not {type(doc).__name__}"
        raise ConfigError(msg)
    name = str(doc.get("name", path.stem))
    description = str(doc.get("description", ""))
    sources = tuple(str(s) for s in doc.get("sources", ()))
    kind = doc.get("kind")
    if kind == "straight-line":
        return StraightLineProfile(
            speed_kph=_number(path, doc, "speed_kph"),
            detour_factor=_number(path, doc, "detour_factor"),
            name=name,
            description=description,
            sources=sources,
        )
    if kind != "network":
        msg = f"{path.name}, field 'kind': {kind!r} is not 'network' or 'straight-line'"
        raise ConfigError(msg)
    factors = _per_class(path, doc, "hour_of_week_factor")
    hour_factor = np.empty((len(ROAD_CLASSES), HOURS_PER_WEEK))
    for i, cls in enumerate(ROAD_CLASSES):
        try:
            week = np.asarray(factors[cls], dtype=float)
        except (TypeError, ValueError) as err:
            msg = f"{path.name}, field 'hour_of_week_factor.{cls}': not a table of numbers"
            raise ConfigError(msg) from err
        if week.shape not in {(7, 24), (HOURS_PER_WEEK,)} or not (week > 0).all():
            msg = (
                f"{path.name}, field 'hour_of_week_factor.{cls}': needs 7 rows of 24 positive numbers "
                f"(Monday first), got shape {week.shape}"
            )
            raise ConfigError(msg)
        hour_factor[i] = week.reshape(HOURS_PER_WEEK)
    if ("speed_fraction_of_limit" in doc) == ("speed_kph" in doc):
        msg = f"{path.name}: give exactly one of 'speed_fraction_of_limit' and 'speed_kph'"
        raise ConfigError(msg)
    base_key = "speed_kph" if "speed_kph" in doc else "speed_fraction_of_limit"
    base = _per_class(path, doc, base_key)
    values = [base[c] for c in ROAD_CLASSES]
    if any(isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < float("inf") for v in values):
        msg = f"{path.name}, field '{base_key}': every value must be a positive number"
        raise ConfigError(msg)
    per_class = np.array(values, dtype=float)
    return NetworkProfile(
        speed_fraction_of_limit=per_class if base_key == "speed_fraction_of_limit" else None,
        speed_kph=per_class if base_key == "speed_kph" else None,
        limit_factor=None if doc.get("limit_factor", 0) is None else _number(path, doc, "limit_factor"),
        junction_delay_s=_number(path, doc, "junction_delay_s", positive=False)
        if "junction_delay_s" in doc
        else 0.0,
        hour_factor=hour_factor,
        offroad_speed_kph=_number(path, doc, "offroad_speed_kph"),
        name=name,
        description=description,
        sources=sources,
        fitted_to=_fitted_to(doc),
        spread=ResidualModel.from_dict(doc["spread"], f"{path.name}, field 'spread'")
        if "spread" in doc
        else None,
    )


def _fitted_to(doc: dict[str, Any]) -> str | None:
    provenance = doc.get("provenance")
    value = provenance.get("journeys_fingerprint") if isinstance(provenance, dict) else None
    return str(value) if value is not None else None


def profile_document(profile: NetworkProfile, **extra: Any) -> dict[str, Any]:
    """A network profile as the JSON object :func:`read_profile` reads back (``extra`` keys appended).

    Hour factors are written as 7 rows of 24 (Monday first), rounded to 4 decimals, speeds to 0.01 km/h.
    """
    base_key, base = (
        ("speed_kph", profile.speed_kph)
        if profile.speed_kph is not None
        else ("speed_fraction_of_limit", profile.speed_fraction_of_limit)
    )
    assert base is not None
    doc: dict[str, Any] = {
        "name": profile.name,
        "kind": "network",
        "description": profile.description,
        base_key: {c: round(float(v), 4) for c, v in zip(ROAD_CLASSES, base, strict=True)},
        "limit_factor": profile.limit_factor,
        "junction_delay_s": round(profile.junction_delay_s, 3),
        "offroad_speed_kph": round(profile.offroad_speed_kph, 3),
        "hour_of_week_factor": {
            c: np.round(profile.hour_factor[i].reshape(7, 24), 4).tolist() for i, c in enumerate(ROAD_CLASSES)
        },
        "sources": list(profile.sources),
    }
    if profile.spread is not None:
        doc["spread"] = profile.spread.to_dict()
    doc.update(extra)
    return doc


def write_profile(profile: NetworkProfile, path: Path, **extra: Any) -> None:
    """Write a network profile (and ``extra`` keys such as its provenance) as JSON, one week row per line."""
    text = json.dumps(profile_document(profile, **extra), indent=2)
    text = re.sub(r"\[\s+([^\[\]]*?)\s+\]", lambda m: "[" + re.sub(r"\s+", " ", m.group(1)) + "]", text)
    path.write_text(text + "\n")
