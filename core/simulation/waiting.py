"""Calls waiting on the stack in the simulation: diversion (rule 3) and welfare callbacks (rule 4).

The rules themselves are :mod:`core.dispatch.stack`'s; these are the events that apply them, functions of the
running simulation (``core.simulation.events._Simulation``). Offering a freed vehicle the stack (rule 2) stays
with the loop, which does it at every clear, with the stack as arrays made here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

import numpy as np
import numpy.typing as npt

from core.arrays import FloatArray, IntArray
from core.coords import haversine_m
from core.dispatch.policy import VehicleType
from core.simulation.model import Calls, DecidedBy, Event
from core.simulation.state import progress_home

if TYPE_CHECKING:
    from core.simulation.events import _Simulation

__all__ = ["StackArrays", "divert_for", "on_welfare", "stack_arrays", "stand_down", "with_row", "without_row"]

_T = TypeVar("_T", bound=np.generic)


def on_welfare(sim: _Simulation, call: int, t: float) -> None:
    """A welfare callback to a call still on the stack (:mod:`core.dispatch.stack`, rule 4)."""
    if t != sim.welfare_at[call] or not any(q[2] == call for q in sim.queue):
        return
    r = sim.rules
    u = float(sim.rng.random())
    if u < r.welfare_cancel_share:
        sim.queue = [q for q in sim.queue if q[2] != call]
        sim.stack_arrays = None
        sim.cancelled += 1
        return
    if u < r.welfare_cancel_share + r.welfare_upgrade_share and sim.priority[call] > 0:
        sim.priority[call] -= 1
        sim.upgraded += 1
        sim.queue = [(int(sim.priority[call]), q[1], q[2]) if q[2] == call else q for q in sim.queue]
        sim.stack_arrays = None
    sim.welfare_at[call] = t + r.welfare_every_s
    sim.push(t + r.welfare_every_s, Event.WELFARE, call)


def divert_for(sim: _Simulation, call: int, t: float) -> bool:
    """Stand down the nearest ambulance on its way to a less urgent call, for ``call`` (rule 3); whether done."""
    r, st, c = sim.rules, sim.state, sim.calls
    prio = int(sim.priority[call])
    if prio > r.divert_up_to:
        return False
    busy = (
        st.busy & st.on_shift & sim.of_type[VehicleType.AEU] & (sim.job_arrival > t) & (sim.job_seq >= 0)
    ).nonzero()[0]
    busy = busy[r.may_divert(prio, sim.priority[sim.job_call[busy]])]
    if busy.size == 0:
        return False
    heading = sim.job_call[busy]  # straight-line progress to the scene, as idle vehicles' progress home
    lat, lon, _ = progress_home(
        sim.job_from[busy, 0],
        sim.job_from[busy, 1],
        c.lat[heading],
        c.lon[heading],
        sim.job_depart[busy],
        sim.job_arrival[busy],
        t,
    )
    d = haversine_m(c.lat[call], c.lon[call], lat, lon)
    j = int(d.argmin())
    if d[j] > r.reach_m[prio]:
        return False
    v = int(busy[j])
    where = sim.engine.net.on_road(lat[j : j + 1], lon[j : j + 1])  # on a road, no off-road leg
    stand_down(sim, v, t, float(where.lat[0]), float(where.lon[0]))
    sim.clear_pt[v] = where
    sim.clear_hospital[v] = -1
    if sim.batch is not None:  # the diverted ambulance takes the call it was diverted for
        k = next(i for i, q in enumerate(sim.queue) if q[2] == call)
        sim.queue.pop(k)
        sim.stack_arrays = None
        sim.dispatch(v, call, t, where, at_station=False, decided_by=DecidedBy.DIVERSION)
    elif not sim.offer_stack(v, t, where, at_station=False):  # cannot happen: ``call`` is on the stack
        sim.go_home(v, t)
    return True


def stand_down(sim: _Simulation, v: int, t: float, lat: float, lon: float) -> None:
    """Cancel vehicle ``v``'s job at ``t``, at (lat, lon): no arrival in the record; its call waits again."""
    st = sim.state
    row = sim.rows[sim.job_row[v]]
    call = row.call
    if row.conveyed:
        sim.conveyed[call] = False
    # still the first sent, if it was (the record's first_responder)
    sim.rows[sim.job_row[v]] = row._replace(
        arrival_s=float("nan"), clear_s=t, clear_lat=lat, clear_lon=lon, conveyed=False, hospital=-1
    )
    sim.driving_s -= sim.job_arrival[v] - max(t, sim.job_depart[v])  # the rest of the way, not driven
    sim.job_seq[v] = -1
    st.busy[v] = False
    st.from_lat[v], st.from_lon[v] = lat, lon
    st.t0[v] = st.t1[v] = t
    sim.diverted += 1
    sim.wait(call, t)


StackArrays = tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray]
"""The stack as arrays, a row per entry of the queue in its order: calls, priority, ready time, lat, lon.

Made again from the queue only when it changed otherwise than by a row added or taken (a year's stack changes at
almost every offer, and making the arrays anew each time cost a tenth of the simulation)."""


def stack_arrays(queue: list[tuple[int, float, int]], c: Calls) -> StackArrays:
    """The queue's (priority, ready time, call) entries as ``StackArrays``."""
    priority, ready, ids = zip(*queue, strict=True)
    calls = np.array(ids, dtype=np.int64)
    return calls, np.array(priority, dtype=np.int64), np.array(ready, dtype=float), c.lat[calls], c.lon[calls]


def with_row(stack: StackArrays, row: tuple[int, int, float, float, float]) -> StackArrays:
    """The stack's arrays with a row more at the end."""
    calls, priority, ready, lat, lon = stack
    c, p, r, y, x = row
    return _put(calls, c), _put(priority, p), _put(ready, r), _put(lat, y), _put(lon, x)


def without_row(stack: StackArrays, k: int) -> StackArrays:
    """The stack's arrays without row ``k``."""
    calls, priority, ready, lat, lon = stack
    return _cut(calls, k), _cut(priority, k), _cut(ready, k), _cut(lat, k), _cut(lon, k)


def _cut(a: npt.NDArray[_T], k: int) -> npt.NDArray[_T]:
    return np.concatenate((a[:k], a[k + 1 :]))


def _put(a: npt.NDArray[_T], x: float) -> npt.NDArray[_T]:
    """``a`` with ``x`` after its end (a third of ``np.append``'s cost, which the stack paid at every wait)."""
    out = np.empty(len(a) + 1, dtype=a.dtype)
    out[:-1] = a
    out[-1] = x
    return out
