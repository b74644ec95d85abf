"""Decision epochs in the simulation: the whole stack auctioned among the idle ambulances at once.

With :class:`core.dispatch.batch.BatchRules`, every waiting ambulance request joins the stack and, every
``every_s``, :func:`auction_stack` routes each call's nearest idle ambulances, adds the weighted factors of
:func:`epoch_factors` and lets :func:`core.dispatch.batch.assign` pair them. Functions of the running
simulation (``core.simulation.events._Simulation``), kept apart because only batch mode uses them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from core.arrays import FloatArray, IntArray
from core.coords import haversine_m
from core.dispatch.batch import assign
from core.dispatch.bids import late_risk_of
from core.dispatch.coverage import coverage_loss_per_hour
from core.dispatch.policy import VehicleType
from core.dispatch.stack import stack_order
from core.records.categories import CATEGORY_A_TARGET_S
from core.simulation.model import DecidedBy

if TYPE_CHECKING:
    from core.simulation.events import _Simulation

__all__ = ["auction_stack", "epoch_factors"]


def auction_stack(sim: _Simulation, t: float) -> None:
    """A decision epoch (:mod:`core.dispatch.batch`): every waiting AEU request auctioned among idle AEUs."""
    rules, st, c = sim.batch, sim.state, sim.calls
    if rules is None or not sim.queue:
        return
    idle = (st.on_shift & ~st.busy & sim.of_type[VehicleType.AEU]).nonzero()[0]
    if idle.size == 0:
        return
    order = stack_order([q[0] for q in sim.queue], [q[1] for q in sim.queue])
    tasks = [sim.queue[i] for i in order]
    calls = np.array([q[2] for q in tasks], dtype=np.int64)
    lat, lon, home = st.positions(idle, t)
    where = sim.located(idle, lat, lon, home)
    crow = haversine_m(lat[:, None], lon[:, None], c.lat[calls][None, :], c.lon[calls][None, :])
    k = min(rules.candidates, idle.size)
    routed = np.zeros(crow.shape, dtype=bool)  # each call's k nearest idle ambulances
    if idle.size > k:
        np.put_along_axis(routed, np.argpartition(crow, k - 1, axis=0)[:k], True, axis=0)
    else:
        routed[:] = True
    travel = np.full(crow.shape, np.inf)
    hour = sim.hour(t)
    if idle.size < len(calls):  # fewer vehicles than calls (a surge): one sweep per vehicle
        targets = sim.call_pts[calls]
        for i in range(idle.size):
            cols = routed[i].nonzero()[0]
            if cols.size:
                travel[i, cols] = sim.blue.one_to_many(where[i], targets[cols], depart=hour)
    else:  # one sweep per call, from its candidates (the same times: shortest paths either way)
        for j, call in enumerate(calls.tolist()):
            rows = routed[:, j].nonzero()[0]
            travel[rows, j] = sim.blue.many_to_one(where[rows], sim.call_pt(call), depart=hour)
    priority = np.array([q[0] for q in tasks], dtype=np.int64)
    bid = np.isfinite(travel)
    n_bids = bid.sum(axis=0)  # per call: the ambulances routed to it
    factors = epoch_factors(sim, idle, calls, lat, lon, t)
    if rules.bid_weights.get("late_risk", 0.0) > 0:
        factors["late_risk"] = _late_risk(sim, travel, calls)
    cost = np.zeros(travel.shape)
    for name, w in rules.bid_weights.items():
        values = travel if name == "travel_time" else factors.get(name)
        if w > 0 and values is not None:
            cost = cost + w * values
    cost[~bid] = np.inf
    pairs = assign(cost, priority, crow, rules)
    epoch = sim.batches
    sim.batches += 1
    sim.batches_several += len(tasks) > 1
    sim.epoch_bids += int(n_bids.sum())
    sim.epoch_sums["travel_time"] += float(travel[bid].sum())
    sim.epoch_sums["stack_priority"] += float((n_bids * priority).sum())
    for name, values in factors.items():
        sim.epoch_sums[name] = sim.epoch_sums.get(name, 0.0) + float(
            np.broadcast_to(values, travel.shape)[bid].sum()
        )
    if not pairs:
        return
    taken = {int(order[j]) for _, j in pairs}
    sim.queue = [q for i, q in enumerate(sim.queue) if i not in taken]
    sim.stack_arrays = None
    for i, j in pairs:  # ``where`` is already the station's own point for a vehicle at its station
        sim.dispatch(
            int(idle[i]),
            int(calls[j]),
            t,
            where[i],
            at_station=bool(home[i] & st.at_home[idle[i]]),
            decided_by=DecidedBy.EPOCH,
            batch=epoch,
            bid=float(cost[i, j] + rules.priority_s * priority[j]),
            bids=int(n_bids[j]),
        )


def _late_risk(sim: _Simulation, travel: FloatArray, calls: IntArray) -> FloatArray:
    """Per (ambulance, call) pair, the chance of missing Category A's 8 minutes (``late_risk``).

    0 for the other calls, whose targets the closed loop does not weigh (as in
    :class:`core.dispatch.policies.AuctionPolicy`).
    """
    out = np.zeros(travel.shape)
    for j in np.flatnonzero(sim.calls.category_a[calls]):
        out[:, j] = late_risk_of(travel[:, j], CATEGORY_A_TARGET_S, sim.blue)
    return out


def epoch_factors(
    sim: _Simulation, idle: IntArray, calls: IntArray, lat: FloatArray, lon: FloatArray, t: float
) -> dict[str, FloatArray]:
    """The weighted bid factors beyond travel time of an epoch's (ambulance, call) pairs, in their own units.

    Only those with a weight are computed: coverage loss (per ambulance: calls per hour only it reaches among
    the idle ambulances), jobs on shift, and 1 for a call outside the ambulance's home CCG.
    """
    rules = sim.batch
    w = {} if rules is None else rules.bid_weights
    out: dict[str, FloatArray] = {}
    if w.get("coverage_loss", 0.0) > 0 and sim.demand is not None:
        snap = sim.demand.snapshot_at(sim.epoch + pd.Timedelta(seconds=t))
        out["coverage_loss"] = coverage_loss_per_hour(snap, lat, lon, [], [])[:, None]
    if w.get("workload", 0.0) > 0:
        out["workload"] = sim.jobs_on_shift[idle].astype(float)[:, None]
    if w.get("leaving_home_ccg", 0.0) > 0:
        home = sim.fleet.home_ccg_idx[idle][:, None]
        out["leaving_home_ccg"] = (home != sim.calls.ccg_idx[calls][None, :]).astype(float)
    return out
