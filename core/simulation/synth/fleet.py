"""The synthetic fleet: AEU and FRU units at the stations and their shifts.

Written as a vehicles table and as a simulation :class:`~core.simulation.model.Fleet`.

Units are shared among stations in proportion to the demand nearest each station (straight line), each station
keeping at least ``min_aeu_per_station`` AEUs; each unit has one shift pattern every day (local time), the roster,
but a vehicle-shift is vacant (no crew: vacancies, sickness, a vehicle off the road) with probability
``off_road_share``, and a crew's meal break falls due ``break_after_h`` into its shift. Vacant shifts stay in the
fleet, marked (``Fleet.shift_vacant``), as a CAD keeps a rostered shift no crew logged on to; overtime may fill one
when REAP escalates (:mod:`core.dispatch.reap`).

With ``roster_follows_demand`` the rota is planned to the forecast, as services plan their hours: the unit counts
are those of an average day, the fleet has enough units for the busiest forecast day (``forecast_peak`` times
them), and each day's vehicle-shifts are staffed with probability ``(1 - off_road_share) * forecast / peak``, so
that a January Monday has about 15% more crews on the road than an August Wednesday (the shifts not staffed by the
plan are vacant too). The forecast is the month
and weekday factors only: a day's random effect, a surge or a heat wave still meet the planned fleet.
"""

from __future__ import annotations

from datetime import date, datetime, timedelta

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.spatial import cKDTree

from core.clock import LONDON_TZ
from core.dispatch.policy import VehicleType
from core.records.geography import Geography
from core.simulation.model import Fleet
from core.simulation.synth.config import Demand, FleetPlan

__all__ = ["make_fleet"]


def _apportion(total: int, weights: npt.NDArray[np.float64], minimum: int) -> npt.NDArray[np.int64]:
    """Integers summing to ``total`` in proportion to ``weights`` (largest remainder), each at least ``minimum``."""
    base = np.full(len(weights), minimum, dtype=np.int64)
    rest = total - int(base.sum())
    if rest <= 0:
        return base
    quota = weights / weights.sum() * rest
    out = base + np.floor(quota).astype(np.int64)
    short = total - int(out.sum())
    out[np.argsort(-(quota - np.floor(quota)), kind="stable")[:short]] += 1
    return np.asarray(out, dtype=np.int64)


def make_fleet(
    plan: FleetPlan,
    stations: pd.DataFrame,
    geo: Geography,
    demand_lat: npt.NDArray[np.float64],
    demand_lon: npt.NDArray[np.float64],
    start: date,
    n_days: int,
    epoch: pd.Timestamp,
    rng: np.random.Generator,
    demand: Demand,
) -> tuple[pd.DataFrame, Fleet]:
    """The vehicles table (``vehicle_id, vehicle_type, home_station_id, shift``) and the simulation fleet.

    Shifts run from the day before ``start`` (a night shift still on at midnight) to the last day; times are
    seconds since ``epoch``. ``rng`` draws which vehicle-shifts are off the road; ``demand`` gives the forecast a
    roster follows (module docstring).
    """
    lat0 = float(np.mean(stations["lat"]))
    scale = np.cos(np.radians(lat0))
    tree = cKDTree(np.column_stack([stations["lat"], stations["lon"] * scale]))
    _, nearest = tree.query(np.column_stack([demand_lat, demand_lon * scale]))
    weight = np.bincount(nearest, minlength=len(stations)).astype(float) + 1.0
    peak = demand.forecast_peak if plan.roster_follows_demand else 1.0
    aeus = _apportion(round(plan.aeu_units * peak), weight, plan.min_aeu_per_station)
    frus = _apportion(round(plan.fru_units * peak), weight, 0)
    shares = np.array([s.share for s in plan.shifts])

    rows: list[tuple[str, str, str, str]] = []
    v_type, v_station = [], []
    for s_idx, station_id in enumerate(str(s) for s in stations["station_id"]):
        for vtype, count, tag in ((VehicleType.AEU, aeus[s_idx], "A"), (VehicleType.FRU, frus[s_idx], "F")):
            patterns = np.repeat(np.arange(len(plan.shifts)), _apportion(int(count), shares, 0))
            for k, p in enumerate(patterns):
                sh = plan.shifts[p]
                label = f"{sh.start_hour:02d}-{(sh.start_hour + sh.hours) % 24:02d}"
                kind = "AEU" if vtype == VehicleType.AEU else "FRU"
                rows.append((f"{station_id.upper()}-{tag}{k + 1:02d}", kind, station_id, label))
                v_type.append(vtype)
                v_station.append(s_idx)
    vehicles = pd.DataFrame(rows, columns=["vehicle_id", "vehicle_type", "home_station_id", "shift"])
    pattern_of = [
        next(i for i, s in enumerate(plan.shifts) if f"{s.start_hour:02d}-" == lab[:3])
        for lab in vehicles["shift"]
    ]

    starts, ends, owner, planned = [], [], [], []
    for d in range(-1, n_days):
        day = start + timedelta(days=d)
        share = demand.forecast(day) / peak if plan.roster_follows_demand else 1.0
        for i, sh in enumerate(plan.shifts):
            t0 = pd.Timestamp(datetime(day.year, day.month, day.day, sh.start_hour), tz=LONDON_TZ)
            s0 = (t0.tz_convert("UTC") - epoch).total_seconds()
            s1 = s0 + sh.hours * 3600
            if s1 <= 0:
                continue
            members = [v for v, p in enumerate(pattern_of) if p == i]
            starts += [max(s0, 0.0)] * len(members)
            ends += [s1] * len(members)
            owner += members
            planned += [share] * len(members)
    st = np.asarray(v_station)
    staffed = rng.random(len(starts)) >= 1 - (1 - plan.off_road_share) * np.asarray(planned)
    starts_s, ends_s = np.asarray(starts, dtype=float), np.asarray(ends, dtype=float)
    break_due = (
        starts_s + plan.break_after_h * 3600 if plan.break_minutes > 0 else np.full(len(starts_s), np.nan)
    )
    fleet = Fleet(
        vehicle_id=list(vehicles["vehicle_id"]),
        vtype=np.asarray(v_type, dtype=np.int64),
        station_lat=stations["lat"].to_numpy(float)[st],
        station_lon=stations["lon"].to_numpy(float)[st],
        home_ccg_idx=np.array([geo.ccg_codes.index(c) for c in stations["ccg"]], dtype=np.int64)[st],
        shift_start_s=starts_s,
        shift_end_s=ends_s,
        shift_vehicle=np.asarray(owner, dtype=np.int64),
        break_due_s=np.where(break_due < ends_s, break_due, np.nan),
        break_s=plan.break_minutes * 60.0,
        shift_vacant=~staffed,
    )
    return vehicles, fleet
