"""Allocation mechanisms: who gets which call, given what each vehicle would bid. One interface, chosen by name.

The cost model (:class:`TaskCosts`) is what MRTeAm's mechanisms need: ``start[v, t]``, vehicle ``v``'s bid for
task ``t`` from where it is now (its bid with an empty agenda: for Bluelight the weighted bid of
:mod:`core.dispatch.bids`), and ``leg[a, b]``, the cost of going on from task ``a`` to task ``b``. A vehicle's
*agenda* is the list of tasks it has won; its agenda tour visits them in nearest-neighbour order from its start.
``capacity`` caps the tasks one vehicle may win (1 for ambulance dispatch: one call at a time; None: MRTeAm's
unlimited agendas).

- ``ssi`` sequential single-item (default): every round, each vehicle bids its agenda tour plus the leg to its
  cheapest unallocated task; the single lowest (vehicle, task) pair is awarded; repeat until all are allocated.
- ``osi`` ordered single-item: tasks are auctioned one at a time in the given order; each vehicle bids its agenda
  tour plus the leg to that task; the lowest wins.
- ``psi`` parallel single-item: every task goes to its lowest bidder by ``start`` in one round, ignoring agendas
  (a vehicle may win several, whatever ``capacity``).
- ``rr`` round robin: no bids; tasks go to vehicles in a fixed cycle.
- ``closest`` baseline: each task to the vehicle nearest in a straight line (``crow_m``), in task order.
- ``historical`` baseline: the vehicle recorded in the data (``historical``), where it is among the bidders.

For one task and empty agendas SSI, OSI and PSI all award the lowest bid; they differ with several tasks.
A task no vehicle may take (every vehicle full) stays unallocated (None).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from core.arrays import FloatArray
from core.errors import ConfigError

__all__ = [
    "LOWEST_BID_WINS",
    "MECHANISMS",
    "ONE_CALL_MECHANISMS",
    "ONE_CALL_NOTE",
    "Allocation",
    "Mechanism",
    "TaskCosts",
    "allocate",
    "lowest_bid",
    "lowest_bids",
]


class Mechanism(StrEnum):
    """Allocation mechanisms by name (module docstring)."""

    SSI = "ssi"
    OSI = "osi"
    PSI = "psi"
    RR = "rr"
    CLOSEST = "closest"
    HISTORICAL = "historical"


ONE_CALL_MECHANISMS: tuple[str, ...] = (
    Mechanism.SSI.value,
    Mechanism.CLOSEST.value,
    Mechanism.HISTORICAL.value,
)
"""The mechanisms that can differ when every auction sells one call (the study's experiments, today's closed loop)."""

ONE_CALL_NOTE = (
    "Each auction here sells one call, so SSI, OSI and PSI all award the lowest bid, and RR gives the call to the "
    "first bidder, who is the nearest by straight line (as closest does): only ssi, closest and historical can "
    "differ, and only they are offered."
)
"""Said wherever a mechanism is chosen for one-call auctions."""


@dataclass(frozen=True)
class TaskCosts:
    """What a mechanism may look at (module docstring).

    Shapes: ``start`` (vehicles, tasks), ``leg`` (tasks, tasks); ``crow_m`` (vehicles, tasks) for ``closest``;
    ``historical`` (tasks,) vehicle index or -1.
    """

    start: FloatArray
    leg: FloatArray | None = None
    crow_m: FloatArray | None = None
    historical: Sequence[int] | None = None

    @property
    def n_vehicles(self) -> int:
        """Bidders."""
        return int(self.start.shape[0])

    @property
    def n_tasks(self) -> int:
        """Tasks (calls)."""
        return int(self.start.shape[1])

    def leg_cost(self, a: int, b: int) -> float:
        """Cost of going on from task ``a`` to task ``b`` (required once agendas hold more than one task)."""
        if self.leg is None:
            msg = "this allocation needs task-to-task costs (TaskCosts.leg) because an agenda holds several tasks"
            raise ConfigError(msg)
        return float(self.leg[a, b])


@dataclass(frozen=True)
class Allocation:
    """The result: ``winner[t]`` (vehicle index or None), each vehicle's agenda, and the winning bids."""

    winner: list[int | None]
    agendas: list[list[int]]
    winning_bid: list[float | None]


def _tour(costs: TaskCosts, v: int, agenda: list[int]) -> tuple[float, int | None]:
    """Cost of vehicle ``v``'s agenda tour in nearest-neighbour order from its start, and the task it ends at."""
    if not agenda:
        return 0.0, None
    left = list(agenda)
    here = min(left, key=lambda t: (costs.start[v, t], t))
    total = float(costs.start[v, here])
    left.remove(here)
    while left:
        nxt = min(left, key=lambda t: (costs.leg_cost(here, t), t))
        total += costs.leg_cost(here, nxt)
        left.remove(nxt)
        here = nxt
    return total, here


def _agenda_bid(costs: TaskCosts, v: int, agenda: list[int], t: int) -> float:
    """MRTeAm's bid: the agenda tour plus the leg from where it ends to ``t``."""
    tour, end = _tour(costs, v, agenda)
    return tour + (float(costs.start[v, t]) if end is None else costs.leg_cost(end, t))


class _Award:
    """An allocation being built: agendas, winners and winning bids, awarded one task at a time."""

    def __init__(self, costs: TaskCosts, capacity: int | None) -> None:
        self.costs, self.capacity = costs, capacity
        self.agendas: list[list[int]] = [[] for _ in range(costs.n_vehicles)]
        self.winner: list[int | None] = [None] * costs.n_tasks
        self.bid: list[float | None] = [None] * costs.n_tasks

    def open(self) -> list[int]:
        """Vehicles that may still win a task."""
        return [v for v, a in enumerate(self.agendas) if self.capacity is None or len(a) < self.capacity]

    def give(self, v: int, t: int, bid: float) -> None:
        self.agendas[v].append(t)
        self.winner[t], self.bid[t] = v, bid

    def result(self) -> Allocation:
        return Allocation(self.winner, self.agendas, self.bid)


def _ssi(costs: TaskCosts, capacity: int | None) -> Allocation:
    a = _Award(costs, capacity)
    todo = set(range(costs.n_tasks))
    while todo:
        offers = [(_agenda_bid(costs, v, a.agendas[v], t), v, t) for v in a.open() for t in todo]
        finite = [o for o in offers if np.isfinite(o[0])]
        if not finite:
            break
        bid, v, t = min(finite)  # ties: lower vehicle, then lower task index
        a.give(v, t, bid)
        todo.remove(t)
    return a.result()


def _osi(costs: TaskCosts, capacity: int | None) -> Allocation:
    a = _Award(costs, capacity)
    for t in range(costs.n_tasks):
        offers = [(_agenda_bid(costs, v, a.agendas[v], t), v) for v in a.open()]
        finite = [o for o in offers if np.isfinite(o[0])]
        if finite:
            bid, v = min(finite)
            a.give(v, t, bid)
    return a.result()


def _psi(costs: TaskCosts, _capacity: int | None) -> Allocation:
    a = _Award(costs, None)  # PSI ignores agendas, so capacity too
    for t in range(costs.n_tasks):
        col = costs.start[:, t]
        if costs.n_vehicles and np.isfinite(col).any():
            v = int(np.argmin(np.where(np.isfinite(col), col, np.inf)))  # a NaN bid is no bid
            a.give(v, t, float(col[v]))
    return a.result()


def _rr(costs: TaskCosts, capacity: int | None) -> Allocation:
    a = _Award(costs, capacity)
    nxt = 0  # the cycle: vehicles 0, 1, 2, ... skipping any that are full
    for t in range(costs.n_tasks):
        free = set(a.open())
        if not free:
            break
        v = next(
            k % costs.n_vehicles for k in range(nxt, nxt + costs.n_vehicles) if k % costs.n_vehicles in free
        )
        nxt = v + 1
        a.give(v, t, float(costs.start[v, t]))
    return a.result()


def _by_choice(
    costs: TaskCosts, capacity: int | None, pick: Callable[[int, list[int]], int | None]
) -> Allocation:
    a = _Award(costs, capacity)
    for t in range(costs.n_tasks):
        v = pick(t, a.open())
        if v is not None:
            a.give(v, t, float(costs.start[v, t]))
    return a.result()


def _closest(costs: TaskCosts, capacity: int | None) -> Allocation:
    if costs.crow_m is None:
        msg = "the 'closest' baseline needs straight-line distances (TaskCosts.crow_m)"
        raise ConfigError(msg)
    crow = costs.crow_m
    return _by_choice(
        costs, capacity, lambda t, free: min(free, key=lambda v: (crow[v, t], v)) if free else None
    )


def _historical(costs: TaskCosts, capacity: int | None) -> Allocation:
    if costs.historical is None:
        msg = "the 'historical' baseline needs the recorded vehicles (TaskCosts.historical)"
        raise ConfigError(msg)
    hist = costs.historical
    return _by_choice(costs, capacity, lambda t, free: hist[t] if hist[t] in free else None)


MECHANISMS: dict[Mechanism, Callable[[TaskCosts, int | None], Allocation]] = {
    Mechanism.SSI: _ssi,
    Mechanism.OSI: _osi,
    Mechanism.PSI: _psi,
    Mechanism.RR: _rr,
    Mechanism.CLOSEST: _closest,
    Mechanism.HISTORICAL: _historical,
}
"""Every mechanism by name."""


def allocate(mechanism: Mechanism | str, costs: TaskCosts, *, capacity: int | None = 1) -> Allocation:
    """Allocate the tasks of ``costs`` with the named mechanism (module docstring).

    >>> costs = TaskCosts(start=np.array([[100.0, 110.0], [300.0, 120.0]]))
    >>> allocate("ssi", costs).winner, allocate("psi", costs).winner
    ([0, 1], [0, 0])

    Raises
    ------
    ConfigError
        For an unknown mechanism, or a baseline without the data it needs.
    """
    try:
        mech = Mechanism(mechanism)
    except ValueError as err:
        msg = f"unknown mechanism {mechanism!r} (known: {', '.join(m.value for m in Mechanism)})"
        raise ConfigError(msg) from err
    if costs.n_tasks == 1 and mech in LOWEST_BID_WINS and (capacity is None or capacity >= 1):
        return _one_task(costs)
    return MECHANISMS[mech](costs, capacity)


LOWEST_BID_WINS = (Mechanism.SSI, Mechanism.OSI, Mechanism.PSI)
"""The mechanisms that award one task to its lowest finite bid (ties: the lower vehicle), agendas being empty."""


def _one_task(costs: TaskCosts) -> Allocation:
    """One task to its lowest finite bid: what SSI, OSI and PSI all do with it, without their rounds.

    The evaluation of a year auctions 440,000 single calls, and the rounds' Python cost more than the bids.
    """
    bids = costs.start[:, 0]
    v = lowest_bid(bids)
    agendas: list[list[int]] = [[] for _ in range(costs.n_vehicles)]
    if v is None:
        return Allocation([None], agendas, [None])
    agendas[v].append(0)
    return Allocation([v], agendas, [float(bids[v])])


def lowest_bid(bids: FloatArray) -> int | None:
    """The bidder with the lowest finite bid (ties: the first), or None: who wins one call under SSI, OSI or PSI."""
    low = np.where(np.isfinite(bids), bids, np.inf)  # a NaN bid is no bid
    v = int(np.argmin(low)) if len(low) else -1
    return None if v < 0 or low[v] == np.inf else v


def lowest_bids(bids: FloatArray, ptr: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """:func:`lowest_bid` of each call's bids ``bids[ptr[c]:ptr[c + 1]]`` at once: its index there, -1 for None.

    A batch of the study's auctions (:meth:`core.study.evaluation.CallEvaluator.evaluate_batch`) without a
    call at a time.
    """
    low = np.where(np.isfinite(bids), bids, np.inf)
    n = np.diff(ptr)
    some = np.flatnonzero(n > 0)
    least = np.full(len(n), np.inf)
    if len(some):  # (reduceat over the non-empty calls only: each then runs to the next one's first bid)
        least[some] = np.minimum.reduceat(low, ptr[some])
    call = np.repeat(np.arange(len(n)), n)
    at = np.flatnonzero((low == least[call]) & (low < np.inf))
    first_call, first_at = np.unique(call[at], return_index=True)  # the first of ties (``at`` is sorted)
    pick = np.full(len(n), -1, dtype=np.int64)
    pick[first_call] = at[first_at] - ptr[first_call]
    return pick
