"""Idle-fleet estimation, the study's method: which vehicles were free at a call, and where.

The data does not say where idle vehicles were. A vehicle is idle at ``t`` when ``t`` lies between one job's clear
and the next job's dispatch (never between a dispatch and its clear). Its position is interpolated along the route
(civilian profile, departing at the clear) from where it cleared to where it was next dispatched, at the share of
the interval elapsed (uniform speed along the route). Before its first job of the data it is taken to be where it
was first dispatched; after its last job, on its way home: along the route from the clear location to its home
station at the route's own speed, then at the station. A vehicle with no job at all is at its station. Where the
vehicles table gives shifts (``07-19``, local hours), only vehicles on shift count.

Each idle interval's route is computed once, on first use, and kept: a year of calls reuses them.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.coords import haversine_m
from core.incidents import Dataset, epoch_ns
from core.profiles import LONDON_TZ
from core.routing import Router, RoutingEngine

__all__ = ["DEFAULT_AREA_KM2", "IdleFleet", "IdlePositions"]

DEFAULT_AREA_KM2 = 20.0
"""The study's neighbourhood of a call: idle vehicles within a circle of this area (radius 2.52 km)."""

DETOUR_BOUND = 2.0
"""Upper bound of route length / straight distance assumed by the neighbourhood prefilter."""

_BEFORE, _BETWEEN, _AFTER, _NEVER = 0, 1, 2, 3
_FAR = 1e12
"""Seconds standing for "before all data" / "after all data" (not inf: interval ends are bucketed by hour)."""


@dataclass(frozen=True)
class IdlePositions:
    """Idle vehicles near a call and where they were estimated to be, nearest first."""

    vehicle_id: list[str]
    vehicle_type: list[str]
    lat: npt.NDArray[np.float64]
    lon: npt.NDArray[np.float64]
    distance_m: npt.NDArray[np.float64]
    """Straight distance to the call."""

    def __len__(self) -> int:
        return len(self.vehicle_id)


class IdleFleet:
    """Idle intervals of every vehicle of a data set, queried by time and place (module docstring)."""

    def __init__(self, ds: Dataset, engine: RoutingEngine, *, profile: str = "civilian") -> None:
        self.engine = engine
        self.router: Router = engine.router(profile)
        veh = ds.vehicles.reset_index(drop=True)
        self.vehicle_id = veh["vehicle_id"].astype(str).tolist()
        self.vehicle_type = veh["vehicle_type"].astype(str).tolist()
        stations = ds.stations.set_index("station_id")
        self.home_lat = veh["home_station_id"].map(stations["lat"]).to_numpy(float)
        self.home_lon = veh["home_station_id"].map(stations["lon"]).to_numpy(float)
        self._shift = _shift_hours(veh)
        self._build(ds.responses, {v: i for i, v in enumerate(self.vehicle_id)})
        self._routes: dict[
            int, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], float]
        ] = {}

    def _build(self, responses: pd.DataFrame, index: dict[str, int]) -> None:
        r = responses.assign(v=responses["vehicle_id"].map(index)).sort_values(
            ["v", "dispatch_time"], kind="stable"
        )
        v = r["v"].to_numpy(np.int64)
        disp = epoch_ns(r["dispatch_time"]) / 1e9
        clear = epoch_ns(r["clear_time"]) / 1e9
        change = v[1:] != v[:-1]
        first = np.r_[True, change] if len(v) else np.zeros(0, dtype=bool)
        last = np.r_[change, True] if len(v) else np.zeros(0, dtype=bool)
        nxt = np.flatnonzero(~last)  # a job followed by another of the same vehicle
        parts = {
            "vehicle": [v[first], v[nxt], v[last]],
            "start": [np.full(first.sum(), -_FAR), clear[nxt], clear[last]],
            "end": [disp[first], disp[nxt + 1], np.full(last.sum(), _FAR)],
            "kind": [np.full(first.sum(), _BEFORE), np.full(len(nxt), _BETWEEN), np.full(last.sum(), _AFTER)],
            "from_lat": [r["dispatch_lat"].to_numpy(float)[first], r["clear_lat"].to_numpy(float)[nxt],
                         r["clear_lat"].to_numpy(float)[last]],
            "from_lon": [r["dispatch_lon"].to_numpy(float)[first], r["clear_lon"].to_numpy(float)[nxt],
                         r["clear_lon"].to_numpy(float)[last]],
            "to_lat": [r["dispatch_lat"].to_numpy(float)[first], r["dispatch_lat"].to_numpy(float)[nxt + 1],
                       self.home_lat[v[last]]],
            "to_lon": [r["dispatch_lon"].to_numpy(float)[first], r["dispatch_lon"].to_numpy(float)[nxt + 1],
                       self.home_lon[v[last]]],
        }  # fmt: skip
        idle = {k: np.concatenate(p) for k, p in parts.items()}
        never = np.setdiff1d(np.arange(len(self.vehicle_id)), v)
        idle["vehicle"] = np.concatenate([idle["vehicle"], never])
        idle["start"] = np.concatenate([idle["start"], np.full(len(never), -_FAR)])
        idle["end"] = np.concatenate([idle["end"], np.full(len(never), _FAR)])
        idle["kind"] = np.concatenate([idle["kind"], np.full(len(never), _NEVER)])
        for a, b in (
            ("from_lat", self.home_lat),
            ("from_lon", self.home_lon),
            ("to_lat", self.home_lat),
            ("to_lon", self.home_lon),
        ):
            idle[a] = np.concatenate([idle[a], b[never]])
        keep = idle["end"] > idle["start"]
        self.iv = {k: a[keep] for k, a in idle.items()}
        # each interval's bounding box: its point where it has no route, else filled when its route is computed
        routed = np.isin(self.iv["kind"], (_BETWEEN, _AFTER))
        for key, src in (
            ("bb_lat0", "to_lat"),
            ("bb_lat1", "to_lat"),
            ("bb_lon0", "to_lon"),
            ("bb_lon1", "to_lon"),
        ):
            self.iv[key] = np.where(routed, np.nan, self.iv[src])
        # bucket intervals by hour for fast lookup; open-ended ones are checked on every query
        t_lo = float(np.min(disp)) if len(disp) else 0.0
        t_hi = float(np.max(clear)) if len(clear) else 0.0
        self._t0 = t_lo
        n_hours = int((t_hi - t_lo) // 3600) + 2
        s_h = np.clip(((self.iv["start"] - t_lo) // 3600).astype(np.int64), 0, n_hours - 1)
        e_h = np.clip(((self.iv["end"] - t_lo) // 3600).astype(np.int64), 0, n_hours - 1)
        spans = e_h - s_h + 1
        ids = np.repeat(np.arange(len(s_h)), spans)
        hours = np.repeat(s_h, spans) + (np.arange(spans.sum()) - np.repeat(np.cumsum(spans) - spans, spans))
        order = np.argsort(hours, kind="stable")
        self._bucket_ids = ids[order]
        self._bucket_ptr = np.searchsorted(hours[order], np.arange(n_hours + 1))

    def prepare(self, start: datetime | pd.Timestamp, end: datetime | pd.Timestamp) -> int:
        """Route now every interval that overlaps ``[start, end)`` and needs a route; return how many were routed.

        Queries route lazily, so the first query of each hour pays for its routes; a view that is about to play a
        day (the dashboard) prepares it in the background instead.
        """
        t0, t1 = pd.Timestamp(start).timestamp(), pd.Timestamp(end).timestamp()
        iv = self.iv
        need = (iv["start"] < t1) & (iv["end"] > t0) & np.isin(iv["kind"], (_BETWEEN, _AFTER))
        todo = [int(i) for i in np.flatnonzero(need) if int(i) not in self._routes]
        for i in todo:
            self._route(i)
        return len(todo)

    def _candidates(self, t: float) -> npt.NDArray[np.int64]:
        h = int(np.clip((t - self._t0) // 3600, 0, len(self._bucket_ptr) - 2))
        ids = self._bucket_ids[self._bucket_ptr[h] : self._bucket_ptr[h + 1]]
        iv = self.iv
        return ids[(iv["start"][ids] <= t) & (t < iv["end"][ids])]

    def _route(
        self, i: int
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
        cached = self._routes.get(i)
        if cached is None:
            iv = self.iv
            pts = self.engine.snap([iv["from_lat"][i], iv["to_lat"][i]], [iv["from_lon"][i], iv["to_lon"][i]])
            depart = datetime.fromtimestamp(max(float(iv["start"][i]), 0.0), tz=LONDON_TZ)
            route = self.router.route(pts[0], pts[1], depart=depart)
            step = haversine_m(route.lat[:-1], route.lon[:-1], route.lat[1:], route.lon[1:])
            cum = np.concatenate([[0.0], np.cumsum(step)])
            cached = self._routes[i] = (route.lat, route.lon, cum, route.travel_time_s)
            iv["bb_lat0"][i], iv["bb_lat1"][i] = route.lat.min(), route.lat.max()
            iv["bb_lon0"][i], iv["bb_lon1"][i] = route.lon.min(), route.lon.max()
        return cached

    def _position(self, i: int, t: float) -> tuple[float, float]:
        iv = self.iv
        kind = int(iv["kind"][i])
        if kind in (_BEFORE, _NEVER):
            return float(iv["to_lat"][i]), float(iv["to_lon"][i])
        lat, lon, cum, duration = self._route(i)
        if cum[-1] <= 0:
            return float(lat[-1]), float(lon[-1])
        elapsed = t - float(iv["start"][i])
        span = float(iv["end"][i] - iv["start"][i]) if kind == _BETWEEN else max(duration, 1e-9)
        frac = min(max(elapsed / span, 0.0), 1.0)
        d = frac * cum[-1]
        return float(np.interp(d, cum, lat)), float(np.interp(d, cum, lon))

    def _may_be_within(
        self, ids: npt.NDArray[np.int64], lat: float, lon: float, radius_m: float
    ) -> npt.NDArray[np.bool_]:
        """Whether each interval's vehicle can be within ``radius_m`` of the point.

        A point on a route of length ``L`` is within ``L`` of both its ends, so an interval whose nearer end is
        farther than ``radius + L`` is out.
        ``L`` is bounded by :data:`DETOUR_BOUND` x the straight distance + 1 km (routes longer than that are
        not expected on a connected city network).
        """
        iv = self.iv
        d_from = haversine_m(lat, lon, iv["from_lat"][ids], iv["from_lon"][ids])
        d_to = haversine_m(lat, lon, iv["to_lat"][ids], iv["to_lon"][ids])
        crow = haversine_m(iv["from_lat"][ids], iv["from_lon"][ids], iv["to_lat"][ids], iv["to_lon"][ids])
        return np.asarray(np.minimum(d_from, d_to) <= radius_m + DETOUR_BOUND * crow + 1000.0)

    def _box_within(
        self, ids: npt.NDArray[np.int64], lat: float, lon: float, radius_m: float
    ) -> npt.NDArray[np.bool_]:
        """Whether each interval's route (its bounding box) comes within ``radius_m`` of the point."""
        iv = self.iv
        near_lat = np.clip(lat, iv["bb_lat0"][ids], iv["bb_lat1"][ids])
        near_lon = np.clip(lon, iv["bb_lon0"][ids], iv["bb_lon1"][ids])
        return np.asarray(haversine_m(lat, lon, near_lat, near_lon) <= radius_m)

    def at(
        self, when: datetime | pd.Timestamp, lat: float, lon: float, *, area_km2: float = DEFAULT_AREA_KM2
    ) -> IdlePositions:
        """The idle vehicles within ``area_km2`` (a circle) of (``lat``, ``lon``) at ``when``, nearest first."""
        t = pd.Timestamp(when).timestamp()
        ids = self._candidates(t)
        if self._shift is not None:
            local_h = (
                pd.Timestamp(when).tz_convert(LONDON_TZ).hour
                if pd.Timestamp(when).tzinfo
                else pd.Timestamp(when).hour
            )
            ids = ids[self._shift[self.iv["vehicle"][ids], local_h]]
        radius = np.sqrt(area_km2 / np.pi) * 1000
        ids = ids[self._may_be_within(ids, lat, lon, radius)]
        for i in ids[np.isnan(self.iv["bb_lat0"][ids])]:
            self._route(int(i))  # once per interval, ever: fills its bounding box
        ids = ids[self._box_within(ids, lat, lon, radius)]
        pos = np.array([self._position(int(i), t) for i in ids]).reshape(-1, 2)
        dist = haversine_m(lat, lon, pos[:, 0], pos[:, 1]) if len(ids) else np.zeros(0)
        inside = np.flatnonzero(dist <= radius)
        inside = inside[np.argsort(dist[inside], kind="stable")]
        veh = self.iv["vehicle"][ids[inside]]
        return IdlePositions(
            vehicle_id=[self.vehicle_id[k] for k in veh],
            vehicle_type=[self.vehicle_type[k] for k in veh],
            lat=pos[inside, 0],
            lon=pos[inside, 1],
            distance_m=dist[inside],
        )


def _shift_hours(vehicles: pd.DataFrame) -> npt.NDArray[np.bool_] | None:
    """(vehicle, local hour) -> on shift, from ``shift`` values like ``07-19``; None if the table has none."""
    if "shift" not in vehicles or vehicles["shift"].isna().all():
        return None
    table = np.ones((len(vehicles), 24), dtype=bool)
    for k, text in enumerate(vehicles["shift"]):
        if not isinstance(text, str) or "-" not in text:
            continue
        a, b = (int(x) for x in text.split("-"))
        hours = (np.arange(24) - a) % 24
        table[k] = hours < ((b - a) % 24 or 24)
    return table
