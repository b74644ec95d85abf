"""Pure builders of the map's data: the day's calls, the fleet, bidders, stations and hospitals (no Dash here).

Every layer is one FeatureCollection drawn by one dash-leaflet ``GeoJSON`` component; the marker for each point
comes from ``window.bluelight`` (``assets/bluelight.js``), which reads the ``colour``, ``ready`` and ``status``
properties set here. The day's calls travel as columns (:func:`day_calls`) and become points in the browser as
the clock passes them. Coordinates are ``[lon, lat]`` (GeoJSON order); times are seconds since the epoch (UTC).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import pandas as pd

from core.clock import LONDON_TZ
from core.live.shadow import LiveCall, StatusUpdate
from core.records.incidents import epoch_ns
from core.study.call_detail import CallDetail, vehicle_of

__all__ = [
    "CATEGORY_COLOUR",
    "bidders_collection",
    "day_calls",
    "fleet_collection",
    "live_fleet_collection",
    "places_collection",
    "ready_flags",
    "waiting_collection",
]

CATEGORY_COLOUR = {
    "red1": "#7f0000",
    "red2": "#d7301f",
    "green1": "#fc8d59",
    "green2": "#fdbb84",
    "green3": "#74a9cf",
    "green4": "#2b8cbe",
    "C1": "#7f0000",
    "C2": "#d7301f",
    "C3": "#fc8d59",
    "C4": "#2b8cbe",
}
"""Marker colour by category: dark red for the most urgent, blues for the least."""
VEHICLE_COLOUR = {"idle": "#2ca02c", "busy": "#7f7f7f"}

Feature = dict[str, Any]


def _collection(features: list[Feature]) -> dict[str, Any]:
    return {"type": "FeatureCollection", "features": features}


def _point(lat: float, lon: float, **props: Any) -> Feature:
    return {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [round(lon, 5), round(lat, 5)]},
        "properties": props,
    }


def day_calls(calls: pd.DataFrame, sent: pd.Series) -> dict[str, Any]:
    """A day's calls in call order as columns (the browser makes the map's points from them: a third of the bytes).

    ``t`` is seconds since the epoch, ``sent`` when the record first sent a vehicle (None: never), so the browser
    can mark the calls waiting on the stack at its clock; ``local`` is the London clock time for tooltips,
    ``colour`` the category colours.
    """
    sent_s = epoch_ns(sent.fillna(pd.Timestamp(0, tz="UTC"))) // 10**9
    return {
        "id": calls["incident_id"].astype(str).tolist(),
        "lat": calls["lat"].round(5).tolist(),
        "lon": calls["lon"].round(5).tolist(),
        "t": (epoch_ns(calls["call_time"]) // 10**9).tolist(),
        "sent": [int(s) if ok else None for s, ok in zip(sent_s, sent.notna(), strict=True)],
        "cat": calls["category"].astype(str).tolist(),
        "local": calls["call_time"].dt.tz_convert(LONDON_TZ).dt.strftime("%H:%M:%S").tolist(),
        "colour": CATEGORY_COLOUR,
    }


def ready_flags(incident_ids: list[str], ready: Iterable[str]) -> list[int]:
    """1 for each call whose evaluation is stored, 0 for the pending ones (in the order of ``incident_ids``)."""
    done = set(ready)
    return [int(i in done) for i in incident_ids]


def fleet_collection(fleet: pd.DataFrame) -> dict[str, Any]:
    """Vehicles at one moment (:meth:`core.closed_loop.fleet_status.FleetStatus.at`), idle green, busy grey."""
    return _collection(
        [
            _point(
                float(la),
                float(lo),
                id=str(v),
                status=str(s),
                colour=VEHICLE_COLOUR[str(s)],
                tooltip=f"{v} ({t}) · {s}" + (f" on {j}" if s == "busy" else ""),
            )
            for v, t, s, la, lo, j in zip(
                fleet["vehicle_id"],
                fleet["vehicle_type"],
                fleet["status"],
                fleet["lat"],
                fleet["lon"],
                fleet["incident_id"],
                strict=True,
            )
        ]
    )


LIVE_STATUS_COLOUR = {
    "available": "#2ca02c",
    "dispatched": "#ff7f0e",
    "on_scene": "#d62728",
    "conveying": "#9467bd",
    "at_hospital": "#8c564b",
    "off_duty": "#c7c7c7",
}
"""The live fleet by reported status: available green, going orange, on scene red, conveying and at hospital
purple and brown, off duty light grey."""


def live_fleet_collection(statuses: Iterable[StatusUpdate]) -> dict[str, Any]:
    """Each reported vehicle at its latest reported place (those that gave none are left off), coloured by status."""
    return _collection(
        [
            _point(
                u.lat,
                u.lon,
                id=u.vehicle_id,
                status=u.status,
                colour=LIVE_STATUS_COLOUR[u.status],
                tooltip=f"{u.vehicle_id} · {u.status.replace('_', ' ')} since {u.time.tz_convert(LONDON_TZ):%H:%M:%S}",
            )
            for u in statuses
            if math.isfinite(u.lat)
        ]
    )


ROLE_COLOUR = {"winner": "#2ca02c", "chosen": "#6a1b9a", "bidder": "#9e9ac8"}
"""Bidders on the map: the auction's winner green, the trainee's pick dark purple, the others light purple."""


SPREAD_DEG = 0.00035
"""How far apart (degrees, about 25-40 m) vehicles at one place are drawn when ``labelled``: each stays clickable."""


def bidders_collection(
    detail: CallDetail, *, reveal: bool = True, chosen: str | None = None, labelled: bool = False
) -> dict[str, Any]:
    """The idle vehicles that bid for a call.

    ``reveal=False`` (a training question) leaves the bids and the winner out; ``chosen`` marks a trainee's pick.
    ``labelled`` (training) names each marker on the map and draws vehicles at one place (three at a station, say)
    around it, so each can be told apart and picked.
    """
    winner = vehicle_of(detail["winner"])
    features = []
    at_place: dict[tuple[float, float], int] = {}
    for b in detail["bidders"]:
        where = (round(b["lat"], 5), round(b["lon"], 5))
        at_place[where] = at_place.get(where, 0) + 1
    nth: dict[tuple[float, float], int] = {}
    for b in detail["bidders"]:
        lat, lon = b["lat"], b["lon"]
        where = (round(lat, 5), round(lon, 5))
        if labelled and at_place[where] > 1:
            k = nth[where] = nth.get(where, -1) + 1
            angle = 2 * math.pi * k / at_place[where]
            lat, lon = lat + SPREAD_DEG * math.sin(angle), lon + SPREAD_DEG * 1.6 * math.cos(angle)
        tip = f"{b['vehicle_id']} ({b['vehicle_type']})"
        role = (
            "winner"
            if reveal and b["vehicle_id"] == winner
            else "chosen"
            if b["vehicle_id"] == chosen
            else "bidder"
        )
        if reveal:
            tip += f" · bid {b['bid']:.0f}" if b["bid"] is not None else " · cannot reach"
        props: dict[str, Any] = {
            "id": b["vehicle_id"],
            "status": role,
            "tooltip": tip,
            "colour": ROLE_COLOUR[role],
        }
        if labelled:
            props["label"] = b["vehicle_id"]
        features.append(_point(lat, lon, **props))
    return _collection(features)


def places_collection(table: pd.DataFrame, kind: str) -> dict[str, Any]:
    """Stations (``kind="station"``) or hospitals (``"hospital"``) with their names as tooltips."""
    return _collection(
        [
            _point(float(la), float(lo), kind=kind, tooltip=str(n))
            for n, la, lo in zip(table["name"], table["lat"], table["lon"], strict=True)
        ]
    )


def waiting_collection(calls: Iterable[LiveCall]) -> dict[str, Any]:
    """Live calls still waiting for a vehicle, drawn as the replay draws its stack (``waiting``: a pulsing ring)."""
    return _collection(
        [
            _point(
                c.lat,
                c.lon,
                id=c.incident_id,
                waiting=True,
                ready=True,
                colour=CATEGORY_COLOUR.get(c.category, "#555"),
                tooltip=f"{c.incident_id} · {c.category} · called {c.call_time.tz_convert(LONDON_TZ):%H:%M:%S} · "
                "waiting for a vehicle",
            )
            for c in calls
            if math.isfinite(c.lat)
        ]
    )
