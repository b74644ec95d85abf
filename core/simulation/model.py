"""The fleet simulation's inputs and outputs: calls, fleet, hospitals, the job cycle, and what a run returns.

Every array is one row per call, vehicle, shift or hospital; times are seconds since the simulation's epoch
(UTC). The event loop that consumes them is :mod:`core.simulation.events`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple

import pandas as pd

from core.arrays import BoolArray, FloatArray, IntArray
from core.routing.spread import ResidualModel

__all__ = [
    "DECIDED_BY",
    "Break",
    "Calls",
    "DecidedBy",
    "Dispatched",
    "Event",
    "Fleet",
    "Hospitals",
    "JobCycle",
    "Moved",
    "SimulationResult",
]


class DecidedBy(IntEnum):
    """How a dispatch was decided: the ``decided_by`` codes of :attr:`SimulationResult.responses`."""

    POLICY = 0
    """The policy choosing among the candidates."""
    STACK = 1
    """A freed vehicle taking the stack's next call (:func:`core.dispatch.stack.stack_pick`)."""
    EPOCH = 2
    """A decision epoch's auction (:mod:`core.dispatch.batch`)."""
    DIVERSION = 3
    """A diverted ambulance taking the call it was diverted for."""


class Event(IntEnum):
    """Event kinds, in the order they are handled at equal times.

    Freed vehicles come before new calls, and a timed decision epoch last, so that it sees them all.
    """

    SHIFT_START = 0
    CLEAR = 1
    BREAK_END = 2
    CALL = 3
    WELFARE = 4
    BREAK = 5
    SHIFT_END = 6
    EPOCH = 7
    RELOCATE = 8
    VACANCY = 9
    """A vacant shift's start: overtime may fill it."""
    REAP = 10
    """The escalation plan's review."""


DECIDED_BY = tuple(d.name.lower() for d in DecidedBy)
"""The names of the :class:`DecidedBy` codes, by code: ``("policy", "stack", "epoch", "diversion")``."""


@dataclass(frozen=True, eq=False)
class Calls:
    """The calls to simulate, sorted by ``t_s``; every random quantity of a call is drawn beforehand."""

    incident_id: Sequence[str]
    t_s: FloatArray
    """Call answered, seconds since the epoch."""
    ready_s: FloatArray
    """Seconds after ``t_s`` before the call can be dispatched (call handling)."""
    lat: FloatArray
    lon: FloatArray
    ccg_idx: IntArray
    priority: IntArray
    """Queue order: lower first (category rank)."""
    urgent: BoolArray
    """Driven under blue lights."""
    want_fru: BoolArray
    n_aeu: IntArray
    """AEUs the plan asks for (0, 1 or 2)."""
    scene_aeu_s: FloatArray
    scene_fru_s: FloatArray
    convey: BoolArray
    handover_s: FloatArray
    second_hospital: BoolArray
    """Convey to the second-nearest hospital (specialty, capacity) rather than the nearest."""
    category_a: BoolArray
    """A Category A call (red1, red2): with ``first_unit_any_type`` its first unit is the nearest of either type."""
    second_unit: BoolArray | None = None
    """A second resource wanted where one is free (Red 1 in 2016): once the first unit sent was an ambulance,
    the nearest idle vehicle of either type goes too (never waits on the stack)."""

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True, eq=False)
class Fleet:
    """Vehicles, their home stations and their on-shift intervals (seconds since the epoch)."""

    vehicle_id: Sequence[str]
    vtype: IntArray
    """Each vehicle's :class:`~core.dispatch.policy.VehicleType` (AEU or FRU)."""
    station_lat: FloatArray
    station_lon: FloatArray
    home_ccg_idx: IntArray
    shift_start_s: FloatArray
    """One row per shift: when it starts (many shifts per vehicle)."""
    shift_end_s: FloatArray
    shift_vehicle: IntArray
    """The vehicle of each shift."""
    break_due_s: FloatArray | None = None
    """Per shift: when its crew's meal break falls due (NaN: none); None: no breaks."""
    break_s: float = 0.0
    """Length of a meal break."""
    shift_vacant: BoolArray | None = None
    """Per shift: rostered but with no crew (a vacancy); such a shift is worked only if REAP's overtime fills it
    (:mod:`core.dispatch.reap`). None: every shift is staffed."""

    def __len__(self) -> int:
        return len(self.vtype)


@dataclass(frozen=True, eq=False)
class Hospitals:
    """Where conveyed patients go."""

    hospital_id: Sequence[str]
    lat: FloatArray
    lon: FloatArray
    handover_factor: FloatArray | None = None
    """Per hospital: its handovers take this many times the call's drawn handover time (None: 1)."""


@dataclass(frozen=True)
class JobCycle:
    """The job-cycle quantities the simulation draws itself (the rest come with the calls)."""

    mobilise_station_s: float
    """Median time from dispatch to moving off, at a station (lognormal)."""
    mobilise_road_s: float
    """The same for a vehicle already on the road."""
    mobilise_sigma: float
    travel_sigma: float
    """Lognormal sigma of observed / routed travel time (mean-preserving)."""
    candidates_k: int
    """Nearest idle vehicles (straight line) offered to the policy per request."""
    avl_lag_s: float
    """Age of the positions the CAD shows for vehicles on the move."""
    handover_by_hour: tuple[float, ...] = (1.0,) * 24
    """Per London hour of day at arrival: handovers take this many times the drawn time (A&E crowding)."""
    travel_error: ResidualModel | None = None
    """With it, a blue-light drive's time is drawn from this spread around the engine's time (real journeys'
    errors: :mod:`core.routing.spread`) instead of the lognormal ``travel_sigma``; civilian drives keep that."""


@dataclass(frozen=True)
class SimulationResult:
    """One row per vehicle sent (the responses table before ids are joined in) and what was left undone."""

    responses: pd.DataFrame
    """Besides the vehicle and the times: ``decided_by`` (an index of :data:`DECIDED_BY`), and for an epoch's
    dispatch its ``batch`` (the epoch's number, from 0; -1 otherwise), the winning ``bid`` and ``n_bids``."""
    unserved_calls: int
    """Calls still waiting for an AEU when the simulation ended."""
    moves: pd.DataFrame
    """Every idle vehicle's way to where it waits: ``vehicle, start_s, end_s, from_lat, from_lon, to_lat, to_lon``
    (from there at ``start_s``, straight towards (to_lat, to_lon), its station unless relocated, there at ``end_s``
    and waiting; a shift start is a move of zero length at the station), and ``relocated`` for a move-up's. Before
    its first move a vehicle is at its station."""
    breaks: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(Break._fields)))
    """Every meal break (:class:`Break`'s columns): the window the crew was unavailable, as a CAD logs it."""
    diverted: int = 0
    """Ambulances stood down on the way to one call to take a more urgent one (:mod:`core.dispatch.stack`, rule 3)."""
    welfare_cancelled: int = 0
    """Calls a welfare callback took off the stack (rule 4)."""
    welfare_upgraded: int = 0
    batches: int = 0
    """Decision epochs that auctioned at least one waiting call among at least one idle ambulance (batch mode)."""
    batches_several: int = 0
    """Of those, the epochs with several calls to allocate at once."""
    driving_s: float = 0.0
    """Every vehicle's driving as simulated: to scenes, to hospitals and home (the parts not driven, when a
    vehicle was stood down or sent on from its way home, taken off), seconds."""
    epoch_bids: int = 0
    """The (ambulance, call) bids the epochs routed."""
    epoch_factor_sums: dict[str, float] = field(default_factory=dict)
    """Over those bids, the sum of each factor: ``travel_time`` (s), ``stack_priority`` (steps) and each weighted
    factor of :func:`core.simulation.epochs.epoch_factors`, in its unit."""
    relocations: int = 0
    """Idle ambulances sent to wait somewhere new by move-up (:mod:`core.dispatch.relocation`)."""
    reap_levels: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=["t_s", "level"]))
    """Every REAP level declared (``t_s``, ``level``), from the first review on; empty when the plan is off."""
    filled_shifts: tuple[int, ...] = ()
    """The vacant shifts (indices into the fleet's shifts) that overtime filled."""
    hear_and_treat: int = 0
    """Calls REAP closed by telephone advice, no vehicle sent."""
    first_unit_choices: int = 0
    """Category A calls whose first unit the policy chose from idle vehicles of either type on the call's arrival
    (with ``first_unit_any_type``; a call that found none was served from the stack instead)."""
    first_unit_nearest: int = 0
    """Of those, the choices of the nearest: the candidate with the shortest blue-light time from where it truly
    was (the engine's expected time, before the drive's noise): the ground truth behind
    ``first_unit_nearest_share``."""


class Dispatched(NamedTuple):
    """One vehicle sent: a row of :attr:`SimulationResult.responses` (its columns, in order)."""

    call: int
    vehicle: int
    vtype: int
    """:class:`~core.dispatch.policy.VehicleType`."""
    dispatch_s: float
    dispatch_lat: float
    dispatch_lon: float
    """Where it really was when sent."""
    arrival_s: float
    """On scene (NaN: stood down before it arrived)."""
    clear_s: float
    clear_lat: float
    clear_lon: float
    conveyed: bool
    hospital: int
    """The hospital it conveyed to (-1: none; an index into :class:`Hospitals`)."""
    first_responder: bool
    decided_by: int
    """:class:`DecidedBy`."""
    batch: int
    """The decision epoch that sent it, from 0 (-1: none)."""
    bid: float
    n_bids: int


class Break(NamedTuple):
    """One crew's meal break: a row of :attr:`SimulationResult.breaks` (its columns, in order)."""

    vehicle: int
    start_s: float
    """When it became unavailable (its break due while idle, or its job cleared once due)."""
    end_s: float
    """When it was available again, at its station."""


class Moved(NamedTuple):
    """One idle vehicle's way to where it waits: a row of :attr:`SimulationResult.moves` (its columns, in order)."""

    vehicle: int
    start_s: float
    end_s: float
    from_lat: float
    from_lon: float
    to_lat: float
    to_lon: float
    relocated: bool
