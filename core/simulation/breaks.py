"""Meal breaks in the simulation: a crew's break falls due, is taken at the station, and ends.

Functions of the running simulation (``core.simulation.events._Simulation``), as :mod:`core.simulation.waiting`
and :mod:`core.simulation.escalation` are: the break is protected (taken at once if idle, else at the next clear)
and booked as a CAD books it (:attr:`~core.simulation.model.SimulationResult.breaks`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from core.simulation.model import Break, Event

if TYPE_CHECKING:
    from core.simulation.events import _Simulation

__all__ = ["on_break_due", "on_break_end", "start_break"]


def on_break_due(sim: _Simulation, v: int, t: float) -> None:
    """A crew's break falls due: taken now if idle (at the station, driving back first), else at next clear."""
    st = sim.state
    if not st.on_shift[v]:
        return
    if st.busy[v]:
        st.break_due[v] = True
        return
    if not st.at_home[v]:  # waiting elsewhere (relocated, or where it cleared): back to the station first
        lat, lon, _ = st.positions(np.array([v]), t)
        where = sim.engine.net.on_road(lat, lon)
        sim.drive_to(
            v,
            t,
            float(lat[0]),
            float(lon[0]),
            sim.station_pt[v],
            home=True,
            trip=sim.civilian.one_to_one(where, sim.station_pt[v], depart=sim.hour(t)),
            relocated=False,
        )
    start_break(sim, v, t, max(t, st.t1[v]))


def start_break(sim: _Simulation, v: int, now: float, at: float) -> None:
    """Vehicle ``v`` (idle or just clear, heading home) is unavailable from ``now`` until ``at`` + the break."""
    st = sim.state
    st.busy[v] = True
    st.break_due[v] = False
    sim.breaks.append(Break(v, now, at + sim.fleet.break_s))
    sim.push(at + sim.fleet.break_s, Event.BREAK_END, v)


def on_break_end(sim: _Simulation, v: int, t: float) -> None:
    """The break is over: the crew, at its station, is offered the stack (or goes off duty if its shift ended)."""
    st = sim.state
    st.busy[v] = False
    sim.clear_pt[v] = sim.station_pt[v]
    sim.clear_hospital[v] = -1
    if sim.off_if_shift_ended(v):
        return
    sim.offer_stack(v, t, sim.station_pt[v], at_station=True)
