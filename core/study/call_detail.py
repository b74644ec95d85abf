"""One call explained for a reviewer: both vehicles with their routes, every bidder and its bid breakdown.

:func:`explain` turns a :class:`core.study.evaluation.CallEvaluator`'s verdict into plain data (JSON-ready dicts, lists,
floats and strings), because it travels from a worker through Redis to the dashboard. Routes are polylines of
``[lat, lon]`` pairs rounded to 5 decimals (about 1 m), with repeated points dropped: a day's details then stay a
few megabytes. Travel times are seconds, distances metres; an unreachable time is ``None`` (JSON has no inf).
"""

from __future__ import annotations

import json
import math
from typing import NotRequired, TypedDict, cast

import numpy as np
import pandas as pd

from core.arrays import FloatArray
from core.coords import haversine_m
from core.records.categories import target_of
from core.routing.network import Snapped
from core.study.calls import CallEvaluation
from core.study.evaluation import CallEvaluator

__all__ = [
    "NEAR_PLACE_M",
    "Bidder",
    "CallDetail",
    "Journey",
    "describe_place",
    "explain",
    "how_sure",
    "parse_detail",
    "vehicle_of",
]

NEAR_PLACE_M = 300.0
"""A vehicle this close to a station or hospital is said to be *at* it, metres."""


class Journey(TypedDict):
    """A vehicle's drive to the call: where from, how long, the route (``[lat, lon]`` pairs)."""

    vehicle_id: str
    vehicle_type: str
    travel_s: float | None
    distance_m: float | None
    origin: str
    lat: float
    lon: float
    route: list[list[float]]
    dispatch_time: NotRequired[str]
    """The historical vehicle's only: when it was sent (ISO 8601)."""
    observed_s: NotRequired[float | None]
    """The historical vehicle's only: its recorded arrival - dispatch."""
    travel_p10_s: NotRequired[float | None]
    """With a profile that carries a spread (:mod:`core.routing.spread`): the drive's 10% quantile."""
    travel_p90_s: NotRequired[float | None]
    """... its 90% quantile."""
    p_within_target: NotRequired[float | None]
    """... the chance it takes at most the category's target (:data:`core.records.categories.TARGET_S`)."""


class Bidder(TypedDict):
    """One idle vehicle's bid: its factor values and weighted contributions, in the detail's factor order."""

    vehicle_id: str
    vehicle_type: str
    lat: float
    lon: float
    values: list[float | None]
    contributions: list[float | None]
    bid: float | None
    travel_p90_s: NotRequired[float | None]
    """As :class:`Journey`'s, of the drive its travel-time factor times."""
    p_within_target: NotRequired[float | None]


class CallDetail(TypedDict):
    """One call explained (:func:`explain`): what a worker stores in Redis and the dashboard reads back."""

    incident_id: str
    call_time: str
    category: str
    ccg: str | None
    lat: float
    lon: float
    mechanism: str
    factors: list[str]
    weights: list[float]
    historical: Journey | None
    winner: Journey | None
    bidders: list[Bidder]
    different: bool
    estimator: NotRequired[str]
    """:data:`core.study.evaluation.ESTIMATORS`: who the historical vehicle is and when the auction was held."""
    auction_time: NotRequired[str]
    """When the auction was held (ISO 8601): the call time, or (corrected) the historical vehicle's dispatch."""


def vehicle_of(journey: Journey | None) -> str | None:
    """The vehicle of a journey, or None when there is none (no historical vehicle, no winner)."""
    return None if journey is None else journey["vehicle_id"]


def parse_detail(raw: str | bytes) -> CallDetail:
    """A stored :class:`CallDetail` read back (written by this code: its shape is trusted, its JSON parsed)."""
    return cast(CallDetail, json.loads(raw))


def _num(x: float) -> float | None:
    return round(float(x), 1) if math.isfinite(x) else None


def _polyline(lat: np.ndarray, lon: np.ndarray) -> list[list[float]]:
    pts = np.round(np.column_stack([lat, lon]), 5)
    if len(pts) > 1:
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
        pts = pts[keep]
    return [[float(a), float(b)] for a, b in pts]


def describe_place(ev: CallEvaluator, lat: float, lon: float) -> str:
    """Where a vehicle was: at a named station or hospital, or "on the road"."""
    for table in (ev.ds.stations, ev.ds.hospitals):
        if len(table):
            d = haversine_m(lat, lon, table["lat"].to_numpy(float), table["lon"].to_numpy(float))
            k = int(np.argmin(d))
            if d[k] <= NEAR_PLACE_M:
                return f"at {table['name'].iloc[k]}"
    return "on the road"


def how_sure(ev: CallEvaluator, travel_s: FloatArray, category: str) -> list[dict[str, float | None]]:
    """Each drive's 10% and 90% quantiles and its chance of meeting ``category``'s target, from the profile's spread.

    One pass for all the drives (a call's bidders); a drive's entry is empty when the profile carries no spread
    (it answers points only) or the drive is unreachable.
    """
    t = np.asarray(travel_s, dtype=float)
    spread = ev.router.profile.spread
    ok = np.isfinite(t)
    if spread is None or not ok.any():
        return [{} for _ in t]
    q = np.full((len(t), 2), np.nan)
    q[ok] = spread.travel_quantiles(t[ok], [0.1, 0.9])
    target = target_of(category)
    chance = np.full(len(t), np.nan)
    if target is not None:
        chance[ok] = spread.within(t[ok], target)
    return [
        {
            "travel_p10_s": _num(q[k, 0]),
            "travel_p90_s": _num(q[k, 1]),
            "p_within_target": round(float(chance[k]), 3) if np.isfinite(chance[k]) else None,
        }
        if ok[k]
        else {}
        for k in range(len(t))
    ]


def _journey(
    ev: CallEvaluator,
    start: Snapped,
    target: Snapped,
    depart: pd.Timestamp,
    vehicle_id: str,
    lat: float,
    lon: float,
    category: str,
) -> Journey:
    route = ev.router.route(start, target, depart=depart.to_pydatetime())
    journey: Journey = {
        "vehicle_id": vehicle_id,
        "vehicle_type": str(ev.vehicle_type.get(vehicle_id, "?")),
        "travel_s": _num(route.travel_time_s),
        "distance_m": _num(route.distance_m),
        "origin": describe_place(ev, lat, lon),
        "lat": round(lat, 5),
        "lon": round(lon, 5),
        "route": _polyline(route.lat, route.lon),
    }
    journey.update(how_sure(ev, np.array([route.travel_time_s]), category)[0])  # type: ignore[typeddict-item]
    return journey


def explain(ev: CallEvaluator, e: CallEvaluation, *, point: tuple[float, float] | None = None) -> CallDetail:
    """The evaluated call ``e``, its historical vehicle, the winner and every bidder, as plain data.

    ``historical`` is the evaluator's historical vehicle (the first sent, or the corrected estimator's first
    arrival), routed from its recorded dispatch point at its dispatch time (plus ``observed_s``, its recorded
    arrival - dispatch); ``winner`` is routed from its position when the auction was held (the call time, or the
    historical vehicle's dispatch). Either is ``None`` when there is none (no response recorded; no idle vehicle
    in the neighbourhood). ``bidders`` are in bid order, each with its factor values and weighted contributions.
    ``point`` is the call's place (lat, lon) for a call that is not in the data set (a live one).
    """
    incident_id, when = e.incident_id, e.auction_time if e.auction_time is not None else e.call_time
    lat, lon = point if point is not None else ev.call(incident_id)[1:3]
    target = ev.engine.snap([lat], [lon])
    historical = None
    if e.historical_vehicle is not None:
        h = ev.first.loc[incident_id]
        hlat, hlon = cast(float, h["dispatch_lat"]), cast(float, h["dispatch_lon"])
        dispatched = cast(pd.Timestamp, h["dispatch_time"])
        start = ev.engine.net.on_road(np.array([hlat]), np.array([hlon]))
        historical = _journey(ev, start, target, dispatched, e.historical_vehicle, hlat, hlon, e.category)
        historical["dispatch_time"] = dispatched.isoformat()
        historical["origin"] += " (recorded at dispatch)"
        historical["observed_s"] = _num(e.historical_observed_s)
    winner: Journey | None = None
    bidders: list[Bidder] = []
    if e.bids is not None and e.idle is not None:
        t, idle = e.bids, e.idle
        order = np.argsort(t.bids, kind="stable")
        sure = (
            how_sure(ev, t.values[order, t.factors.index("travel_time")], e.category)
            if "travel_time" in t.factors
            else [{} for _ in order]
        )
        for k, drive in zip(order, sure, strict=True):
            bidder: Bidder = {
                "vehicle_id": t.vehicle_id[k],
                "vehicle_type": idle.vehicle_type[k],
                "lat": round(float(idle.lat[k]), 5),
                "lon": round(float(idle.lon[k]), 5),
                "values": [_num(v) for v in t.values[k]],
                "contributions": [_num(v) for v in t.contributions[k]],
                "bid": _num(t.bids[k]),
            }
            drive.pop("travel_p10_s", None)  # a bid carries the 90% quantile and the chance only
            bidder.update(drive)  # type: ignore[typeddict-item]
            bidders.append(bidder)
        if e.winner_vehicle is not None:
            k = idle.vehicle_id.index(e.winner_vehicle)
            start = ev.engine.net.on_road(idle.lat[k : k + 1], idle.lon[k : k + 1])
            winner = _journey(
                ev, start, target, when, e.winner_vehicle, float(idle.lat[k]), float(idle.lon[k]), e.category
            )
    return {
        "incident_id": incident_id,
        "call_time": e.call_time.isoformat(),
        "auction_time": when.isoformat(),
        "estimator": ev.estimator,
        "category": e.category,
        "ccg": e.ccg,
        "lat": lat,
        "lon": lon,
        "mechanism": ev.mechanism,
        "factors": [] if e.bids is None else list(e.bids.factors),
        "weights": [] if e.bids is None else [float(w) for w in e.bids.weights],
        "historical": historical,
        "winner": winner,
        "bidders": bidders,
        "different": e.different,
    }
