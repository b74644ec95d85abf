"""Where a conveying ambulance takes its patient in the simulation: the nearest hospital by blue-light time.

A function of the running simulation (``core.simulation.events._Simulation``), with the shortlist it routes to.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from core.arrays import IntArray
from core.coords import haversine_m
from core.simulation.model import Calls, Hospitals

if TYPE_CHECKING:
    from core.simulation.events import _Simulation

__all__ = ["HOSPITAL_SHORTLIST", "hospital_for", "nearest_hospitals"]

HOSPITAL_SHORTLIST = 4
"""Hospitals routed to when choosing where to convey: the nearest by straight line (the fastest is among them)."""


def hospital_for(sim: _Simulation, call: int, hour: int) -> tuple[int, float]:
    """The nearest hospital by blue-light time, or the second nearest as drawn for the call; the time there.

    Only the :data:`HOSPITAL_SHORTLIST` nearest by straight line are routed to. The time comes with the choice
    because the choice already routed it (a second query for the same trip cost 3% of a year).
    """
    if sim.choose_hospital is not None:
        h = sim.choose_hospital(call, sim.call_pt(call), hour)
        return h, sim.blue.one_to_one(sim.call_pt(call), sim.hosp_pt[h], depart=hour)
    if sim._shortlist is None:
        sim._shortlist = nearest_hospitals(sim.calls, sim.hospitals)
    short = sim._shortlist[call]
    times = sim.blue.one_to_many(sim.call_pt(call), sim.hosp_pts[short], depart=hour)
    order = times.argsort()
    k = int(order[1] if sim.calls.second_hospital[call] and len(order) > 1 else order[0])
    return int(short[k]), float(times[k])


def nearest_hospitals(c: Calls, h: Hospitals, chunk: int = 20_000) -> IntArray:
    """Every call's :data:`HOSPITAL_SHORTLIST` nearest hospitals by straight line, nearest first.

    Computed in one vectorised pass: call by call it cost more than the routing.
    """
    out = np.empty((len(c), min(HOSPITAL_SHORTLIST, len(h.lat))), dtype=np.int64)
    for s in range(0, len(c), chunk):
        crow = haversine_m(c.lat[s : s + chunk, None], c.lon[s : s + chunk, None], h.lat[None], h.lon[None])
        out[s : s + chunk] = np.argsort(crow, axis=1)[:, : out.shape[1]]
    return out
