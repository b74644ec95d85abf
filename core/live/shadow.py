"""Live (shadow) mode's domain: a CAD's calls and vehicle statuses, checked, and the recommendation for a call.

A CAD sends calls as they are answered and status updates (AVL) as vehicles move; both arrive as JSON and are
checked here against one JSON Schema each (:data:`CALL_SCHEMA`, :data:`STATUS_SCHEMA`, also served in the API's
OpenAPI description), then for sense: a place in London, a time that is now-ish or inside the served data set, a
vehicle of the fleet. Every refusal is a :class:`LiveInputError` naming the field.

The fleet a live call sees (:func:`live_bidders`) is what the statuses say, as of the call's time; a vehicle that
never reported falls back to the data set's idle estimate (:mod:`core.study.idle`). The auction is the evaluation's own
(:meth:`core.study.evaluation.CallEvaluator.auction`), so a live recommendation and a replayed one are the same code.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from jsonschema import Draft202012Validator
from jsonschema.exceptions import ValidationError

from core.coords import haversine_m, to_wgs84
from core.errors import DataError
from core.records.categories import Category
from core.records.geography import Geography
from core.study.call_detail import CallDetail, explain
from core.study.calls import CallEvaluation
from core.study.evaluation import LONDON_M, CallEvaluator
from core.study.idle import IdlePositions

__all__ = [
    "CALL_SCHEMA",
    "STATUS_SCHEMA",
    "VEHICLE_STATUSES",
    "LiveCall",
    "LiveInputError",
    "Reported",
    "StatusUpdate",
    "TimeWindow",
    "live_bidders",
    "parse_call",
    "parse_status",
    "recommend",
    "recommendation",
]

VEHICLE_STATUSES = ("available", "dispatched", "on_scene", "conveying", "at_hospital", "off_duty")
"""What a CAD may say of a vehicle; only ``available`` bids."""
ID_PATTERN = "^[A-Za-z0-9_.:-]{1,64}$"
"""Incident and vehicle ids: they appear in URLs and Redis keys."""
_COORDS = {
    "lat": {"type": "number", "minimum": 51.25, "maximum": 51.72, "description": "WGS84; London's box"},
    "lon": {"type": "number", "minimum": -0.52, "maximum": 0.35, "description": "WGS84; London's box"},
    "easting": {
        "type": "number",
        "minimum": 500_000,
        "maximum": 565_000,
        "description": "British National Grid, m",
    },
    "northing": {
        "type": "number",
        "minimum": 150_000,
        "maximum": 205_000,
        "description": "British National Grid, m",
    },
}
"""A place: the box around Greater London (a place inside it but outside London's boroughs is a 422)."""
_PAIRS = {"lat": ["lon"], "lon": ["lat"], "easting": ["northing"], "northing": ["easting"]}
_A_PLACE = {"anyOf": [{"required": ["lat", "lon"]}, {"required": ["easting", "northing"]}]}
_TIME = {
    "type": "string",
    "format": "date-time",
    "description": "ISO 8601 with its UTC offset, about now or inside the data set served (else 422)",
    "maxLength": 40,
}
CALL_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "A call answered by the CAD",
    "type": "object",
    "required": ["incident_id", "call_time", "category"],
    "additionalProperties": False,
    "properties": {
        "incident_id": {"type": "string", "pattern": ID_PATTERN},
        "call_time": _TIME,
        **_COORDS,
        "category": {"type": "string", "enum": [c.value for c in Category]},
        "chief_complaint": {"type": ["string", "null"], "maxLength": 200},
    },
    "dependentRequired": _PAIRS,
    **_A_PLACE,
    "description": "The place is lat and lon (WGS84), or easting and northing (British National Grid, metres).",
}
"""The JSON Schema of a call (``POST /api/v1/calls``), served in the API's OpenAPI description."""
STATUS_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "A vehicle's status (AVL) update",
    "type": "object",
    "required": ["time", "status"],
    "additionalProperties": False,
    "properties": {
        "time": _TIME,
        "status": {"type": "string", "enum": list(VEHICLE_STATUSES)},
        **_COORDS,
        "incident_id": {
            "type": "string",
            "pattern": ID_PATTERN,
            "description": "The call the vehicle was sent to, if any: a call named so is allocated (live page)",
        },
    },
    "dependentRequired": _PAIRS,
    "if": {"properties": {"status": {"const": "available"}}, "required": ["status"]},
    "then": _A_PLACE,
    "description": "An available vehicle must say where it is (lat and lon, or easting and northing).",
}
"""The JSON Schema of a status update (``POST /api/v1/vehicles/{id}/status``)."""
_CALL = Draft202012Validator(CALL_SCHEMA)
_STATUS = Draft202012Validator(STATUS_SCHEMA)


class LiveInputError(DataError):
    """A live call or status that cannot be taken; ``field`` names what is wrong.

    ``status``: 400 where the body breaks its schema, 422 where it keeps to it but cannot be taken here (a time
    far from now and from the data set, a place outside London's boroughs, a vehicle not in the fleet).
    """

    def __init__(self, field: str, msg: str, *, status: int = 400) -> None:
        super().__init__(f"{field}: {msg}")
        self.field = field
        self.status = status


@dataclass(frozen=True)
class TimeWindow:
    """Which times a live message may carry: about now, or inside the data set served (a replayed day fed in).

    Anything else is a clock or a unit gone wrong (epoch seconds read as milliseconds, a year typed wrong).
    """

    first: pd.Timestamp
    """The served data set's first call."""
    last: pd.Timestamp
    past_s: float = 24 * 3600.0
    """How far before now, or before the data set's first call, a time may be."""
    future_s: float = 300.0
    """How far after now (clocks drift), or after the data set's last call, a time may be."""

    def check(self, when: pd.Timestamp, field: str, now: pd.Timestamp) -> None:
        """Raise :class:`LiveInputError` for a time in the far past or future."""
        near_now = (
            now - pd.Timedelta(seconds=self.past_s) <= when <= now + pd.Timedelta(seconds=self.future_s)
        )
        replayed = self.first - pd.Timedelta(seconds=self.past_s) <= when <= self.last + pd.Timedelta(days=1)
        if not (near_now or replayed):
            msg = (
                f"{when.isoformat()} is neither within {self.past_s / 3600:g} h of now ({now:%Y-%m-%d %H:%M} UTC) "
                f"nor inside the data set served ({self.first:%Y-%m-%d} to {self.last:%Y-%m-%d})"
            )
            raise LiveInputError(field, msg, status=422)


@dataclass(frozen=True)
class LiveCall:
    """A call as the CAD sent it, checked: its time in UTC, its place in WGS84 and its CCG."""

    incident_id: str
    call_time: pd.Timestamp
    lat: float
    lon: float
    category: str
    chief_complaint: str | None
    ccg: str | None

    def to_json(self) -> dict[str, Any]:
        """Plain data (what is stored, and compared for a repeated id)."""
        return {**asdict(self), "call_time": self.call_time.isoformat()}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> LiveCall:
        """Read back what :meth:`to_json` wrote."""
        return cls(**{**data, "call_time": pd.Timestamp(data["call_time"])})


@dataclass(frozen=True)
class StatusUpdate:
    """One vehicle's reported status (position NaN where none was given)."""

    vehicle_id: str
    time: pd.Timestamp
    status: str
    lat: float
    lon: float
    incident_id: str | None = None
    """The call the vehicle was sent to, when the CAD says (a call named so counts as allocated)."""

    def to_json(self) -> dict[str, Any]:
        """Plain data, for the store (no ``incident_id`` key when none was given, as before it existed)."""
        out = {
            **asdict(self),
            "time": self.time.isoformat(),
            "lat": _finite(self.lat),
            "lon": _finite(self.lon),
        }
        if self.incident_id is None:
            del out["incident_id"]
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StatusUpdate:
        """Read back what :meth:`to_json` wrote."""
        return cls(
            data["vehicle_id"],
            pd.Timestamp(data["time"]),
            data["status"],
            _nan(data["lat"]),
            _nan(data["lon"]),
            data.get("incident_id"),
        )


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _nan(x: float | None) -> float:
    return float("nan") if x is None else float(x)


def _field_of(err: ValidationError) -> str:
    """The field a schema error is about: its path, or the property a ``required`` / ``additional`` rule names."""
    path = ".".join(str(p) for p in err.absolute_path)
    if path:
        return path
    if err.validator == "required" and isinstance(err.instance, dict):
        missing = [k for k in err.validator_value if k not in err.instance]
        return str(missing[0]) if missing else "body"
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
        return str(extra[0]) if extra else "body"
    if err.validator == "dependentRequired" and isinstance(err.instance, dict):
        missing = [
            d
            for k, ds in err.validator_value.items()
            if k in err.instance
            for d in ds
            if d not in err.instance
        ]
        return str(missing[0]) if missing else "body"
    if err.validator == "anyOf":  # the place rule, the only anyOf
        return "lat"
    return "body"


def _message_of(err: ValidationError) -> str:
    """The schema error in the words of the rule it broke (a place's two halves, a place at all)."""
    if err.validator == "dependentRequired":
        field = _field_of(err)
        other = next((k for k, ds in _PAIRS.items() if field in ds and k in err.instance), "")
        return f"give both {other} and {field}"
    if err.validator == "anyOf":
        return "no place: give lat and lon, or easting and northing"
    return str(err.message)


def _check_schema(validator: Draft202012Validator, payload: object) -> dict[str, Any]:
    errors = sorted(validator.iter_errors(payload), key=lambda e: (str(list(e.absolute_path)), e.message))
    if errors:
        raise LiveInputError(_field_of(errors[0]), _message_of(errors[0]))
    assert isinstance(payload, dict)  # the schema says "object"
    return payload


def _time(text: str, field: str, window: TimeWindow, now: pd.Timestamp) -> pd.Timestamp:
    try:
        when = pd.Timestamp(text)
    except (ValueError, TypeError, OverflowError) as err:
        raise LiveInputError(field, f"{text!r} is not an ISO 8601 time ({err})", status=422) from err
    if pd.isna(when):
        raise LiveInputError(field, f"{text!r} is not a time", status=422)
    if when.tzinfo is None:
        msg = f"{text!r} has no UTC offset (write 2016-01-04T09:30:00Z or +00:00)"
        raise LiveInputError(field, msg, status=422)
    when = when.tz_convert("UTC")
    window.check(when, field, now)
    return when


def _place(
    payload: Mapping[str, Any], geography: Geography, *, required: bool
) -> tuple[float, float, str | None]:
    """(lat, lon, CCG) from lat/lon or easting/northing; NaN and None when absent and not required."""
    if "lat" in payload or "lon" in payload:
        for f in ("lat", "lon"):
            if f not in payload:
                raise LiveInputError(f, "give both lat and lon")
        lat, lon, named = float(payload["lat"]), float(payload["lon"]), "lat"
    elif "easting" in payload or "northing" in payload:
        for f in ("easting", "northing"):
            if f not in payload:
                raise LiveInputError(f, "give both easting and northing")
        la, lo = to_wgs84([payload["easting"]], [payload["northing"]])
        lat, lon, named = float(la[0]), float(lo[0]), "easting"
    elif required:
        raise LiveInputError("lat", "no place: give lat and lon, or easting and northing")
    else:
        return float("nan"), float("nan"), None
    ccg = geography.ccg_of([lat], [lon])[0]
    if ccg is None:
        raise LiveInputError(named, f"({lat:.5f}, {lon:.5f}) is outside London", status=422)
    return lat, lon, ccg


def parse_call(payload: object, *, geography: Geography, window: TimeWindow, now: pd.Timestamp) -> LiveCall:
    """A CAD's call checked (module docstring).

    Raises
    ------
    LiveInputError
        Naming the first field that is missing, of the wrong type, unknown, outside London or out of time.
    """
    body = _check_schema(_CALL, payload)
    when = _time(body["call_time"], "call_time", window, now)
    lat, lon, ccg = _place(body, geography, required=True)
    return LiveCall(body["incident_id"], when, lat, lon, body["category"], body.get("chief_complaint"), ccg)


def parse_status(
    vehicle_id: str,
    payload: object,
    *,
    fleet: Collection[str],
    geography: Geography,
    window: TimeWindow,
    now: pd.Timestamp,
) -> StatusUpdate:
    """A vehicle's status checked: a vehicle of ``fleet``, a known status, a place in London when available.

    Raises
    ------
    LiveInputError
        As :func:`parse_call`; ``vehicle_id`` for a vehicle not in the fleet.
    """
    if vehicle_id not in fleet:
        raise LiveInputError("vehicle_id", f"{vehicle_id!r} is not a vehicle of the fleet served", status=422)
    body = _check_schema(_STATUS, payload)
    when = _time(body["time"], "time", window, now)
    lat, lon, _ = _place(body, geography, required=body["status"] == "available")
    return StatusUpdate(vehicle_id, when, body["status"], lat, lon, body.get("incident_id"))


@dataclass(frozen=True)
class Reported:
    """A vehicle as the statuses tell it at a call's time: its latest status, and jobs it was sent to on shift."""

    latest: StatusUpdate
    jobs_done: int


def live_bidders(
    estimate: IdlePositions,
    reported: Mapping[str, Reported],
    vehicle_type: Mapping[str, str],
    lat: float,
    lon: float,
    radius_m: float,
) -> tuple[IdlePositions, list[str]]:
    """The idle vehicles within ``radius_m`` of a call, nearest first, and where each one's state came from.

    A vehicle that reported is where its latest status puts it, and bids only when that status is ``available``;
    one that never reported keeps the data set's ``estimate``. The second list says ``"reported"`` or
    ``"estimated"`` for each bidder.
    """
    ids: list[str] = []
    lats: list[float] = []
    lons: list[float] = []
    source: list[str] = []
    for k, v in enumerate(estimate.vehicle_id):
        if v not in reported:
            ids.append(v)
            lats.append(float(estimate.lat[k]))
            lons.append(float(estimate.lon[k]))
            source.append("estimated")
    for v, r in reported.items():
        if r.latest.status == "available" and math.isfinite(r.latest.lat):
            ids.append(v)
            lats.append(r.latest.lat)
            lons.append(r.latest.lon)
            source.append("reported")
    la, lo = np.array(lats, dtype=float), np.array(lons, dtype=float)
    dist = haversine_m(lat, lon, la, lo) if len(ids) else np.zeros(0)
    keep = np.flatnonzero(dist <= radius_m)
    keep = keep[np.argsort(dist[keep], kind="stable")]
    idle = IdlePositions(
        vehicle_id=[ids[k] for k in keep],
        vehicle_type=[vehicle_type.get(ids[k], "?") for k in keep],
        lat=la[keep],
        lon=lo[keep],
        distance_m=np.asarray(dist[keep], dtype=float),
    )
    return idle, [source[k] for k in keep]


def recommend(ev: CallEvaluator, call: LiveCall, reported: Mapping[str, Reported]) -> CallDetail:
    """The auction's recommendation for a live call, explained as the replay explains a call (no historical).

    Bidders are the :func:`live_bidders` anywhere in London that could beat the nearest one (as the crow flies):
    no farther than the engine's top speed times its time (:meth:`~core.study.evaluation.CallEvaluator.reach_m`),
    so the best vehicle in London is always among them, however far. The record's workload stands in for vehicles
    that never reported.
    """
    estimate = ev.idle.at(call.call_time, call.lat, call.lon, radius_m=LONDON_M)
    everyone, _ = live_bidders(estimate, reported, ev.vehicle_type, call.lat, call.lon, LONDON_M)
    target = ev.engine.snap([call.lat], [call.lon])
    idle = everyone
    if len(everyone):  # nearest first: no one farther than it can reach in its time can win
        idle = everyone.within(
            ev.reach_beyond(float(everyone.lat[0]), float(everyone.lon[0]), target, call.call_time)
        )
    table, pick = None, None
    if len(idle):
        jobs: npt.NDArray[np.int64] = np.array(
            [
                reported[v].jobs_done if v in reported else ev.jobs_done(v, call.call_time)
                for v in idle.vehicle_id
            ],
            dtype=np.int64,
        )
        table, pick = ev.auction(
            call.incident_id, call.call_time, target, call.category, call.ccg, idle, jobs_done=jobs
        )
    travel = float("inf")
    if table is not None and pick is not None:
        travel = float(table.values[pick, table.factors.index("travel_time")])
    e = CallEvaluation(
        incident_id=call.incident_id,
        call_time=call.call_time,
        category=call.category,
        ccg=call.ccg,
        historical_vehicle=None,
        historical_travel_s=float("nan"),
        historical_observed_s=float("nan"),
        winner_vehicle=None if pick is None else idle.vehicle_id[pick],
        winner_travel_s=travel,
        n_bidders=len(idle),
        bids=table,
        idle=idle if len(idle) else None,
        winner_type=None if pick is None else idle.vehicle_type[pick],
    )
    return explain(ev, e, point=(call.lat, call.lon))


def recommendation(detail: CallDetail, computed_at: pd.Timestamp) -> dict[str, Any] | None:
    """The API's ``recommendation`` of a call explained by :func:`recommend`; None when no vehicle could bid."""
    winner = detail["winner"]
    if winner is None:
        return None
    factors, weights = detail["factors"], detail["weights"]
    bids = [
        {
            "vehicle_id": b["vehicle_id"],
            "vehicle_type": b["vehicle_type"],
            "bid": b["bid"],
            "eta_p90_s": b.get("travel_p90_s"),
            "p_within_target": b.get("p_within_target"),
            "factors": {
                f: {"value": v, "weight": w, "contribution": c}
                for f, w, v, c in zip(factors, weights, b["values"], b["contributions"], strict=True)
            },
        }
        for b in detail["bidders"]
    ]
    return {
        "vehicle_id": winner["vehicle_id"],
        "eta_s": winner["travel_s"],
        "eta_p90_s": winner.get("travel_p90_s"),
        "p_within_target": winner.get("p_within_target"),
        "distance_m": winner["distance_m"],
        "bids": bids,
        "mechanism": detail["mechanism"],
        "computed_at": computed_at.isoformat(),
    }
