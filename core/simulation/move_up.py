"""Move-up in the simulation: idle ambulances sent to wait where the next calls are likely.

Relocation decisions are booked when the idle fleet changes (:func:`book_relocation`, at most one per
``every_s``) and made by :func:`relocate` with the rules of :mod:`core.dispatch.relocation`: the compliance table,
or a sequential single-item auction of posts. Functions of the running
simulation (``core.simulation.events._Simulation``), kept apart because only move-up uses them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from core.coords import haversine_m
from core.dispatch.policy import VehicleType
from core.dispatch.relocation import compliance_ranking, compliance_targets, move_values
from core.simulation.model import Event

if TYPE_CHECKING:
    from core.simulation.events import _Simulation

__all__ = ["POST_RADIUS_M", "book_relocation", "move_up", "relocate"]

POST_RADIUS_M = 300.0
"""An ambulance waiting this close to a post is at it (the compliance table sends it nowhere)."""


def book_relocation(sim: _Simulation, t: float) -> None:
    """The idle fleet changed (a dispatch, a clear): book a relocation decision, at most one per ``every_s``."""
    r = sim.relocation
    if not r.moves or sim.relocation_booked:
        return
    sim.relocation_booked = True
    sim.push(max(t, sim.last_relocation + r.every_s), Event.RELOCATE, -1)


def relocate(sim: _Simulation, t: float) -> None:
    """A relocation decision: idle ambulances moved to posts (:mod:`core.dispatch.relocation`), none over its cap."""
    sim.relocation_booked, sim.last_relocation = False, t
    st, r = sim.state, sim.relocation
    idle = (st.on_shift & ~st.busy & sim.of_type[VehicleType.AEU]).nonzero()[0]
    free = (sim.move_times[idle] < t - 3600.0).any(axis=1)  # a move left under the hourly cap
    if not free.any() or sim.demand is None:
        return
    snap = sim.demand.snapshot_at(sim.epoch + pd.Timedelta(seconds=t))
    if not snap.rate.any():  # no history to say where calls come from: nobody is moved on no evidence
        return
    post_cells = snap.cells_of(sim.post_lat, sim.post_lon)
    lat, lon, arrived = st.positions(idle, t)
    hour = sim.hour(t)
    if r.mode == "compliance":
        ranking = sim.compliance_rankings.get(id(snap))
        if ranking is None:
            ranking = sim.compliance_rankings[id(snap)] = compliance_ranking(snap, post_cells)
        targets = compliance_targets(
            ranking, sim.post_lat, sim.post_lon, st.dest_lat[idle], st.dest_lon[idle]
        )
        gone = haversine_m(st.dest_lat[idle], st.dest_lon[idle], sim.post_lat[targets], sim.post_lon[targets])
        for i in ((targets >= 0) & free & (gone > POST_RADIUS_M)).nonzero()[0]:
            where = sim.located(idle[i : i + 1], lat[i : i + 1], lon[i : i + 1], arrived[i : i + 1])
            trip = sim.civilian.one_to_one(where, sim.post_pts[int(targets[i])], depart=hour)
            if np.isfinite(trip):
                move_up(sim, int(idle[i]), int(targets[i]), t, float(lat[i]), float(lon[i]), trip)
        return
    for _ in range(r.rounds):  # a sequential single-item auction: one post a round
        values = r.value_s * move_values(
            snap, snap.cells_of(st.dest_lat[idle], st.dest_lon[idle]), post_cells
        )
        values[~free] = -np.inf
        best_value = values.max(axis=0)
        best = (0.0, -1, -1, 0.0)  # (value less cost, ambulance, post, drive)
        for p in np.argsort(-best_value, kind="stable")[:3].tolist():
            if best_value[p] <= r.move_penalty_s:  # no drive makes it worth moving
                break
            cand = (values[:, p] > r.move_penalty_s).nonzero()[0]
            crow = haversine_m(lat[cand], lon[cand], sim.post_lat[p], sim.post_lon[p])
            cand = cand[np.argsort(crow, kind="stable")[: r.candidates]]
            where = sim.located(idle[cand], lat[cand], lon[cand], arrived[cand])
            trips = sim.civilian.many_to_one(where, sim.post_pts[p], depart=hour)
            score = values[cand, p] - trips - r.move_penalty_s
            j = int(np.argmax(score))
            if score[j] > best[0]:
                best = (float(score[j]), int(cand[j]), p, float(trips[j]))
        _, i, p, trip = best
        if i < 0:
            return
        move_up(sim, int(idle[i]), p, t, float(lat[i]), float(lon[i]), trip)
        free[i] = False


def move_up(sim: _Simulation, v: int, post: int, t: float, lat: float, lon: float, trip: float) -> None:
    """Send idle ambulance ``v`` (now at lat, lon) to wait at ``post``; count it against its hourly cap."""
    st = sim.state
    home = haversine_m(sim.post_lat[post], sim.post_lon[post], st.station_lat[v], st.station_lon[v]) < 50.0
    sim.drive_to(v, t, lat, lon, sim.post_pts[post], home=bool(home), trip=trip, relocated=True)
    sim.move_times[v, int(np.argmin(sim.move_times[v]))] = t
