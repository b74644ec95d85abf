"""REAP in the simulation: the level's review, and its actions on new calls, the stack and vacant shifts.

The rules are :mod:`core.dispatch.reap`'s; these functions apply them to the running simulation
(``core.simulation.events._Simulation``), as :mod:`core.simulation.waiting` applies the stack's.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from core.dispatch.policy import VehicleType
from core.simulation.model import Event

if TYPE_CHECKING:
    from core.simulation.events import _Simulation

__all__ = ["closed_by_telephone", "held", "on_review", "on_vacancy"]


def on_review(sim: _Simulation, t: float) -> None:
    """Set the level from the calls waiting for a first vehicle (rule 1); release held calls when it drops.

    When holds are capped, calls past the cap are released at each review too (rule 3: at most one review late).

    Calls of a priority the plan may hold count only once past the longest hold: holding them would keep the
    level up (on a generated year, with no cap, the stack of held green4 calls kept London at level 3 for good,
    and green4 was never attended); a call past its cap waits as any other does.
    """
    r = sim.reap
    held_since = t - r.hold_max_s  # a call ready before this is past the longest hold
    waiting = {
        q[2]: q for q in sim.queue if not sim.first_sent[q[2]] and (q[0] < r.hold_from or q[1] <= held_since)
    }
    urgent = [q[1] for q in waiting.values() if q[0] <= r.oldest_up_to]
    level = r.level(len(waiting), t - min(urgent) if urgent else 0.0)
    before = sim.reap_level
    if level != before or not sim.reap_log:
        sim.reap_log.append((t, level))
    sim.reap_level = level
    past_longest_hold = math.isfinite(r.hold_max_s) and level >= r.hold_at_level
    if r.holds(level) > r.holds(before) or past_longest_hold:
        release(sim, t)
    if t < sim.horizon_s:
        sim.push(t + sim.reap.review_s, Event.REAP, -1)


def release(sim: _Simulation, t: float) -> None:
    """Offer every idle ambulance the stack again: calls held until now may be taken."""
    st = sim.state
    idle = (st.on_shift & ~st.busy & sim.of_type[VehicleType.AEU]).nonzero()[0]
    if idle.size == 0:
        return
    lat, lon, arrived = st.positions(idle, t)
    where = sim.located(idle, lat, lon, arrived)
    for k, v in enumerate(idle):
        if sim.queue and not st.busy[v]:
            at_station = bool(arrived[k] and st.at_home[v])
            sim.offer_stack(int(v), t, sim.station_pt[v] if at_station else where[k], at_station=at_station)


def held(sim: _Simulation, priority: int) -> bool:
    """Whether calls of ``priority`` are held at the current level (rule 3)."""
    return priority >= sim.reap.holds(sim.reap_level)


def closed_by_telephone(sim: _Simulation, call: int) -> bool:
    """Whether a new call is closed with telephone advice at the current level (rule 2); counted if so."""
    share = sim.reap.hear_and_treat(sim.reap_level, int(sim.priority[call]))
    if share > 0 and sim.rng.random() < share:
        sim.hear_and_treat += 1
        return True
    return False


def on_vacancy(sim: _Simulation, shift: int, t: float) -> None:
    """A vacant shift starts: from ``overtime_at_level`` on, overtime fills it with its share (rule 4)."""
    r, f = sim.reap, sim.fleet
    if sim.reap_level < r.overtime_at_level or not sim.rng.random() < r.overtime_fill_share:
        return
    v = int(f.shift_vehicle[shift])
    if sim.state.on_shift[v]:
        return
    sim.filled.append(shift)
    sim.push(float(f.shift_end_s[shift]), Event.SHIFT_END, v)
    if f.break_due_s is not None and np.isfinite(f.break_due_s[shift]):
        sim.push(float(f.break_due_s[shift]), Event.BREAK, v)
    sim.on_shift_start(v, t)
