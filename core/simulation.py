"""The fleet simulation: one discrete-event engine, with a pluggable dispatch policy, for a day or a year.

The generator runs it with the historical-dispatcher model (:mod:`core.dispatchers`) to write a synthetic year;
an auction plugs in as another :class:`DispatchPolicy` to replay the same calls closed-loop. There is one
simulation, not one per use.

Model
-----
- Time is seconds since the simulation's start (``epoch``, UTC). Vehicles work shifts (on-shift intervals); a
  vehicle whose shift ends during a job finishes the job first.
- A call becomes ready for dispatch ``ready_s`` after it was answered. Its plan asks for an FRU, an AEU, both
  (FRU first) or neither; with ``first_unit_any_type`` the first unit is offered from idle vehicles of both types
  (an AEU sent first stands for one of the plan's units). For each unit the simulation offers the policy the
  ``candidates_k`` nearest idle on-shift vehicles of that type (straight-line distance from where they really
  are); the policy picks one or none. An AEU request that cannot be met waits on the stack, served by the
  documented rules of :mod:`core.stack` (order, offer to freed vehicles, diversion, welfare callbacks); an FRU
  request that cannot be met is dropped, or turned into an AEU request if the plan has no AEU. With ``batch``
  every AEU request joins the stack and decision epochs allocate the whole stack at once instead
  (:mod:`core.batch_dispatch`); diversion and welfare callbacks still apply.
- Crews take a meal break when it falls due (``Fleet.break_due_s``): at once if idle, else when they next clear;
  the break is protected (taken at the station, unavailable for ``Fleet.break_s``).
- A dispatched vehicle mobilises (longer from a station than on the road), drives (the blue-light engine for
  urgent calls, civilian otherwise, times multiplied by lognormal noise so that "observed" times differ from any
  estimate), spends its scene time, and an AEU that conveys drives to a hospital (the nearest, or the second
  nearest with a set probability) and hands over: the call's drawn handover time times the hospital's factor and
  the hour's (``Hospitals.handover_factor``, ``JobCycle.handover_by_hour``). Then it is clear: it is offered the
  stack, or drives back to its station at civilian speed. Only the stack's diversion rule stands a vehicle down.
- Where an idle ambulance waits is ``relocation``'s (:mod:`core.relocation`): its station by default, where it
  cleared with ``none``, or a post that move-up sends it to (never while on a job, at most so often an hour). A
  crew waiting anywhere but its own station mobilises as on the road.
- Idle vehicles on the way are at the straight-line interpolation between where they left and where they will wait,
  on the road nearest to it (:func:`progress_home`). What the CAD shows (``reported`` positions) lags
  ``avl_lag_s`` behind. Every such move is recorded (``SimulationResult.moves``): the ground truth of where idle
  vehicles were, which the study's method has to estimate.
"""

from __future__ import annotations

import functools
import heapq
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.batch_dispatch import BatchRules, assign
from core.coords import haversine_m
from core.coverage import DemandSurface, coverage_loss_per_hour
from core.errors import ConfigError, SimulationError
from core.network import Snapped
from core.profiles import HOURS_PER_WEEK, hours_of_week
from core.relocation import RelocationRules, compliance_ranking, compliance_targets, move_values
from core.routing import Router, RoutingEngine
from core.stack import StackRules, stack_order, stack_pick

__all__ = [
    "AEU",
    "ANY",
    "DECIDED_BY",
    "FRU",
    "Calls",
    "Candidates",
    "DispatchPolicy",
    "Fleet",
    "Hospitals",
    "JobCycle",
    "Request",
    "SimulationResult",
    "progress_home",
    "simulate",
]

logger = logging.getLogger(__name__)

AEU, FRU, ANY = 0, 1, -1
"""Vehicle type codes in the simulation's arrays; ANY in a request offers both types."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

POST_RADIUS_M = 300.0
"""An ambulance waiting this close to a post is at it (the compliance table sends it nowhere)."""
HOSPITAL_SHORTLIST = 4
"""Hospitals routed to when choosing where to convey: the nearest by straight line (the fastest is among them)."""

_SHIFT_START, _CLEAR, _BREAK_END, _CALL, _WELFARE, _BREAK, _SHIFT_END, _EPOCH, _RELOCATE = range(9)
"""Event kinds, in the order they are handled at equal times (freed vehicles before new calls; a timed decision
epoch last, so that it sees them all)."""
DECIDED_BY = ("policy", "stack", "epoch", "diversion")
"""How each dispatch was decided (the ``decided_by`` codes of :attr:`SimulationResult.responses`): the policy
choosing among candidates, a freed vehicle taking the stack's next call (:func:`core.stack.stack_pick`), a decision
epoch's auction (:mod:`core.batch_dispatch`), or a diverted ambulance taking the call it was diverted for."""
_POLICY, _STACK, _EPOCH_AUCTION, _DIVERSION = range(len(DECIDED_BY))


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

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True, eq=False)
class Fleet:
    """Vehicles, their home stations and their on-shift intervals (seconds since the epoch)."""

    vehicle_id: Sequence[str]
    vtype: IntArray
    """:data:`AEU` or :data:`FRU`."""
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


@dataclass(frozen=True)
class Request:
    """One unit wanted for one call: what a policy decides on."""

    call: int
    t_s: float
    hour: int
    """Hour of week (London time) at ``t_s``: the routing band."""
    vtype: int
    """:data:`AEU`, :data:`FRU` or :data:`ANY`."""
    target: Snapped
    ccg_idx: int
    urgent: bool


@dataclass(frozen=True)
class Candidates:
    """The idle vehicles offered for a request, nearest first, with true and CAD-reported positions."""

    vehicle: IntArray
    vtype: IntArray
    true: Snapped
    reported: Snapped
    home_ccg_idx: IntArray
    at_station: BoolArray
    jobs_on_shift: IntArray
    """Jobs each candidate was sent to on its current shift (the workload bid factor)."""
    idle_lat: FloatArray
    """Every idle vehicle of the requested type, wherever it is (the coverage bid factor); the candidates are at
    ``idle_pos`` in it."""
    idle_lon: FloatArray
    idle_pos: IntArray


class DispatchPolicy(Protocol):
    """Chooses which of the candidates to send: the dispatcher model, an auction, a baseline."""

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """Position in ``candidates`` of the vehicle to send, or None to send none (the request waits)."""
        ...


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
    diverted: int = 0
    """Ambulances stood down on the way to one call to take a more urgent one (:mod:`core.stack`, rule 3)."""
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
    factor of :meth:`_Simulation.epoch_factors`, in its unit."""
    relocations: int = 0
    """Idle ambulances sent to wait somewhere new by move-up (:mod:`core.relocation`)."""


def progress_home(
    from_lat: FloatArray,
    from_lon: FloatArray,
    station_lat: FloatArray,
    station_lon: FloatArray,
    t0: FloatArray,
    t1: FloatArray,
    t: float,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Where vehicles that left (from) at ``t0`` for their station, reached at ``t1``, are at ``t``; at home yet.

    The simulation's model of an idle vehicle: straight-line progress at the route's pace, then waiting.
    """
    # np.clip's arithmetic without its Python wrapper: this runs for every request
    frac = np.minimum(np.maximum((t - t0) / np.maximum(t1 - t0, 1e-9), 0.0), 1.0)
    lat = from_lat + frac * (station_lat - from_lat)
    lon = from_lon + frac * (station_lon - from_lon)
    return lat, lon, t >= t1  # not ``frac >= 1``: at its shift's first instant (t0 = t1 = t) it is home too


class _State:
    """Mutable vehicle state as arrays, so candidate search is vectorised over the fleet."""

    def __init__(self, fleet: Fleet) -> None:
        n = len(fleet)
        self.on_shift = np.zeros(n, dtype=bool)
        self.busy = np.zeros(n, dtype=bool)
        """On a job or on a break: not to be sent."""
        self.off_after_job = np.zeros(n, dtype=bool)
        self.break_due = np.zeros(n, dtype=bool)
        """The crew's meal break has fallen due and is not yet taken."""
        self.from_lat = fleet.station_lat.copy()
        self.from_lon = fleet.station_lon.copy()
        self.t0 = np.zeros(n)
        self.t1 = np.zeros(n)
        """Moving from (from_lat, from_lon) at t0 to where it waits (dest_lat, dest_lon) at t1; there from t1 on."""
        self.station_lat = fleet.station_lat
        self.station_lon = fleet.station_lon
        self.dest_lat = fleet.station_lat.copy()
        self.dest_lon = fleet.station_lon.copy()
        """Where each idle vehicle waits: its station, unless relocation sent it elsewhere (:mod:`core.relocation`)."""
        self.at_home = np.ones(n, dtype=bool)
        """Whether that is its own station (where a crew needs the longer station mobilisation)."""

    def positions(self, idx: IntArray, t: float) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Where vehicles ``idx`` are at ``t`` (straight-line progress), and whether they are where they wait."""
        return progress_home(self.from_lat[idx], self.from_lon[idx], self.dest_lat[idx], self.dest_lon[idx],
                             self.t0[idx], self.t1[idx], t)  # fmt: skip


def _lognormal(rng: np.random.Generator, median: float, sigma: float) -> float:
    return float(median * np.exp(sigma * rng.standard_normal()))


class _Simulation:
    """One run; :func:`simulate` is the public entry point."""

    def __init__(
        self,
        engine: RoutingEngine,
        calls: Calls,
        fleet: Fleet,
        hospitals: Hospitals,
        policy: DispatchPolicy,
        cycle: JobCycle,
        epoch: pd.Timestamp,
        rng: np.random.Generator,
        progress: Callable[[int], None] | None,
        choose_hospital: Callable[[int, Snapped, int], int] | None = None,
        *,
        first_unit_any_type: bool = False,
        stack: StackRules | None = None,
        batch: BatchRules | None = None,
        relocation: RelocationRules | None = None,
        demand: DemandSurface | None = None,
    ) -> None:
        self.engine, self.calls, self.fleet, self.hospitals = engine, calls, fleet, hospitals
        self.batch = batch
        self.relocation = relocation or RelocationRules()
        if self.relocation.moves and demand is None:
            msg = f"relocation {self.relocation.mode!r} needs a demand surface"
            raise ConfigError(msg)
        if batch is not None and batch.bid_weights.get("coverage_loss", 0.0) > 0 and demand is None:
            msg = "decision epochs that bid coverage loss need a demand surface"
            raise ConfigError(msg)
        self.demand, self.epoch = demand, epoch
        self.relocation_booked, self.last_relocation = False, -np.inf
        self.batches = self.batches_several = self.epoch_bids = 0
        self.driving_s = 0.0
        self.epoch_sums: dict[str, float] = {"travel_time": 0.0, "stack_priority": 0.0}
        """Each factor's sum over the epochs' bids (:attr:`SimulationResult.epoch_factor_sums`)."""
        self.first_unit_any_type = first_unit_any_type
        self.rules = stack or StackRules()
        self.priority = calls.priority.copy()
        """Each call's place on the stack now (a welfare callback may raise it)."""
        self.hospital_factor = (
            np.ones(len(hospitals.lat)) if hospitals.handover_factor is None else hospitals.handover_factor
        )
        self.policy, self.cycle, self.rng, self.progress = policy, cycle, rng, progress
        self.choose_hospital = choose_hospital
        self.blue: Router = engine.router("blue-light")
        self.civilian: Router = engine.router("civilian")
        self.state = _State(fleet)
        self.of_type = {
            AEU: fleet.vtype == AEU,
            FRU: fleet.vtype == FRU,
            ANY: np.ones(len(fleet), dtype=bool),
        }
        """Which vehicles are of each requested type (:data:`ANY`: all)."""
        self.call_pts = engine.snap(calls.lat, calls.lon)
        self.call_pt = functools.lru_cache(maxsize=8192)(self.call_pts.__getitem__)
        """One call's snapped point: kept for the calls in hand (each is asked for several times, and building the
        one-point view cost 4% of a year), not for all of them (a year's would take half a gigabyte)."""
        self.station_pts = engine.snap(fleet.station_lat, fleet.station_lon)
        self.hosp_pts = engine.snap(hospitals.lat, hospitals.lon)
        self.station_pt = [self.station_pts[v] for v in range(len(fleet))]
        sp = self.station_pts
        self.dest_pts = Snapped(sp.lat.copy(), sp.lon.copy(), sp.node_idx.copy(), sp.snap_m.copy())
        """Each vehicle's waiting place on the road network (its station unless relocated): arrays, one row each."""
        posts = self.relocation.posts
        if posts is None:  # the default posts: every station (once) and every hospital
            stations = np.unique(np.c_[fleet.station_lat, fleet.station_lon], axis=0)
            self.post_lat = np.r_[stations[:, 0], hospitals.lat]
            self.post_lon = np.r_[stations[:, 1], hospitals.lon]
        else:
            self.post_lat, self.post_lon = posts.lat, posts.lon
        if self.relocation.moves:
            self.post_pts = engine.snap(self.post_lat, self.post_lon)
        self.move_times = np.full((len(fleet), self.relocation.max_moves_per_hour), -np.inf)
        """Each vehicle's latest relocation moves (the cap counts those in the last hour)."""
        self._rankings: dict[int, IntArray] = {}
        self.hosp_pt = [self.hosp_pts[h] for h in range(len(hospitals.lat))]
        self._shortlist: IntArray | None = None
        """Each call's nearest hospitals by straight line, made on first need (:meth:`_nearest_hospitals`)."""
        self._home_trip: dict[tuple[int, int, int], float] = {}
        """(hospital, station node, speed band) -> civilian drive home: hospitals repeat, scenes do not."""
        bands = getattr(self.civilian.profile, "band_of_hour", None)
        self._home_band = np.arange(HOURS_PER_WEEK) if bands is None else np.asarray(bands)
        """The civilian router's speed band of each hour of week: its times change only from band to band."""
        horizon_s = float(max(calls.t_s.max(initial=0), fleet.shift_end_s.max(initial=0)))
        self.horizon_s = horizon_s
        self._hour_of_week = self._hours(epoch, horizon_s)
        self.events: list[tuple[float, int, int, int]] = []
        self.seq = 0
        self.queue: list[tuple[int, float, int]] = []
        """The stack: (priority, ready time, call), one entry per AEU still wanted."""
        self._arrays: tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray] | None = None
        """The stack as arrays (calls, priority, ready time, lat, lon) while it is unchanged."""
        n = len(fleet)
        self.job_seq = np.full(n, -1, dtype=np.int64)
        """Sequence number of each busy vehicle's clear event (a stood-down job's event is then stale)."""
        self.job_call = np.full(n, -1, dtype=np.int64)
        self.job_row = np.full(n, -1, dtype=np.int64)
        self.job_depart = np.zeros(n)
        self.job_arrival = np.zeros(n)
        """Moving off and arriving on scene: a vehicle between the two (or before moving off) can be diverted."""
        self.job_from = np.zeros((n, 2))
        self.diverted = self.cancelled = self.upgraded = 0
        self.welfare_at = np.full(len(calls), np.nan)
        """When each waiting call's next welfare callback is due (one chain per call)."""
        self.jobs_on_shift = np.zeros(n, dtype=np.int64)
        self.first_sent = np.zeros(len(calls), dtype=bool)
        self.conveyed = np.zeros(len(calls), dtype=bool)
        self.clear_pt: list[Snapped] = list(self.station_pt)
        """Where each vehicle last cleared (or its station), snapped: the start of its next trip."""
        self.clear_hospital = np.full(len(fleet), -1, dtype=np.int64)
        """The hospital each vehicle last cleared at, or -1."""
        self.rows: list[tuple[object, ...]] = []
        self.moves: list[tuple[int, float, float, float, float, float, float, bool]] = []

    @staticmethod
    def _hours(epoch: pd.Timestamp, horizon_s: float) -> IntArray:
        """The London hour of week of every hour since the (hour-aligned) epoch, across clock changes."""
        if epoch != epoch.floor("h"):
            msg = f"the simulation epoch {epoch} must be on the hour"
            raise ConfigError(msg)
        return hours_of_week(pd.date_range(epoch, periods=int(horizon_s // 3600) + 49, freq="h"))

    def hour(self, t: float) -> int:
        """Hour of week, London time, at ``t`` seconds after the epoch."""
        return int(self._hour_of_week[int(t // 3600)])

    def push(self, t: float, kind: int, arg: int) -> int:
        self.seq += 1
        heapq.heappush(self.events, (t, kind, self.seq, arg))
        return self.seq

    def run(self) -> SimulationResult:
        f = self.fleet
        for s in range(len(f.shift_start_s)):
            self.push(float(f.shift_start_s[s]), _SHIFT_START, int(f.shift_vehicle[s]))
            self.push(float(f.shift_end_s[s]), _SHIFT_END, int(f.shift_vehicle[s]))
            if f.break_due_s is not None and np.isfinite(f.break_due_s[s]):
                self.push(float(f.break_due_s[s]), _BREAK, int(f.shift_vehicle[s]))
        c = self.calls
        for i in range(len(c)):
            self.push(float(c.t_s[i] + c.ready_s[i]), _CALL, i)
        if self.batch is not None and len(c):
            self.push(float(c.t_s[0]) + self.batch.every_s, _EPOCH, -1)
        done = 0
        while self.events:
            t, kind, seq, arg = heapq.heappop(self.events)
            if kind == _CALL:
                self.on_call(arg, t)
                done += 1
                if self.progress is not None and done % 1000 == 0:
                    self.progress(1000)
            elif kind == _CLEAR:
                if seq == self.job_seq[arg]:
                    self.on_clear(arg, t)
            elif kind == _SHIFT_START:
                self.on_shift_start(arg, t)
            elif kind == _SHIFT_END:
                self.on_shift_end(arg)
            elif kind == _WELFARE:
                self.on_welfare(arg, t)
            elif kind == _BREAK:
                self.on_break_due(arg, t)
            elif kind == _EPOCH:
                self.auction_stack(t)
                if self.batch is not None and t < self.horizon_s:
                    self.push(t + self.batch.every_s, _EPOCH, -1)
            elif kind == _RELOCATE:
                self.relocate(t)
            else:
                self.on_break_end(arg, t)
        if self.progress is not None:
            self.progress(done % 1000)
        moves = pd.DataFrame(
            self.moves,
            columns=["vehicle", "start_s", "end_s", "from_lat", "from_lon", "to_lat", "to_lon", "relocated"],
        )
        return SimulationResult(
            responses=self.frame(),
            unserved_calls=len({q[2] for q in self.queue}),
            moves=moves,
            diverted=self.diverted,
            welfare_cancelled=self.cancelled,
            welfare_upgraded=self.upgraded,
            relocations=int(moves["relocated"].sum()),
            batches=self.batches,
            batches_several=self.batches_several,
            driving_s=self.driving_s,
            epoch_bids=self.epoch_bids,
            epoch_factor_sums=dict(self.epoch_sums) if self.batch is not None else {},
        )

    # --- events ---------------------------------------------------------------------------------------------
    def on_call(self, call: int, t: float) -> None:
        c = self.calls
        aeu_wanted, want_fru = int(c.n_aeu[call]), bool(c.want_fru[call])
        if self.first_unit_any_type and (want_fru or aeu_wanted):
            sent = self.request(call, t, ANY)
            if sent is not None:
                want_fru = False  # the first unit went; an AEU also counts as one of the plan's AEUs
                aeu_wanted = max(aeu_wanted - 1, 0) if sent == AEU else aeu_wanted
        if want_fru and self.request(call, t, FRU) is None and aeu_wanted == 0:
            aeu_wanted = 1  # no car free: an ambulance instead
        if self.batch is not None:  # the ambulances wanted join the stack for a decision epoch
            for _ in range(aeu_wanted):
                self.wait(call, t)
            if aeu_wanted and self.priority[call] <= self.batch.immediate_up_to:
                self.auction_stack(t)
                for _ in range(sum(q[2] == call for q in self.queue)):
                    self.divert_for(call, t)
        else:
            for _ in range(aeu_wanted):
                if self.request(call, t, AEU) is None:
                    self.wait(call, t)
                    self.divert_for(call, t)
        # no unit at all yet for an urgent call: a car goes first, as a freed car would (core.stack, rule 2)
        urgent = self.priority[call] <= self.rules.fru_up_to
        if not self.first_sent[call] and (aeu_wanted or want_fru) and urgent:
            self.request(call, t, FRU)

    def wait(self, call: int, t: float) -> None:
        """Put an AEU request of ``call`` on the stack (in its old place if it was there before)."""
        ready = float(self.calls.t_s[call] + self.calls.ready_s[call])
        self.queue.append((int(self.priority[call]), ready, call))
        self._arrays = None
        r = self.rules
        if self.priority[call] >= r.welfare_from:
            waited = t - ready
            due = ready + (r.welfare_after_s if waited < r.welfare_after_s else waited + r.welfare_every_s)
            if due != self.welfare_at[call]:
                self.welfare_at[call] = due
                self.push(due, _WELFARE, call)

    def off_if_shift_ended(self, v: int) -> bool:
        """A vehicle just free whose shift ended while it was busy goes off duty; whether it did."""
        st = self.state
        if not st.off_after_job[v]:
            return False
        st.off_after_job[v] = False
        st.on_shift[v] = False
        return True

    def on_clear(self, v: int, t: float) -> None:
        st = self.state
        st.busy[v] = False
        self.job_seq[v] = -1
        if self.off_if_shift_ended(v):
            return
        self.book_relocation(t)
        if st.break_due[v]:
            self.go_home(v, t)
            self.start_break(v, max(t, st.t1[v]))
            return
        if self.batch is not None and self.fleet.vtype[v] == AEU:  # on its way home unless the epoch sends it
            self.after_job(v, t)
            self.auction_stack(t)
            return
        if not self.offer_stack(v, t, self.clear_pt[v], at_station=False):
            self.after_job(v, t)

    def on_shift_start(self, v: int, t: float) -> None:
        st = self.state
        st.on_shift[v] = True
        self.jobs_on_shift[v] = 0
        st.off_after_job[v] = False
        st.break_due[v] = False
        if st.busy[v]:
            return
        self.stay(v, t, float(st.station_lat[v]), float(st.station_lon[v]), self.station_pt[v], home=True)
        self.offer_stack(v, t, self.station_pt[v], at_station=True)

    def on_shift_end(self, v: int) -> None:
        st = self.state
        st.break_due[v] = False
        if st.busy[v]:
            st.off_after_job[v] = True
        else:
            st.on_shift[v] = False

    def on_break_due(self, v: int, t: float) -> None:
        """A crew's break falls due: taken now if idle (at the station, driving back first), else at next clear."""
        st = self.state
        if not st.on_shift[v]:
            return
        if st.busy[v]:
            st.break_due[v] = True
            return
        if not st.at_home[v]:  # waiting elsewhere (relocated, or where it cleared): back to the station first
            lat, lon, _ = st.positions(np.array([v]), t)
            where = self.engine.net.on_road(lat, lon)
            self.drive_to(v, t, float(lat[0]), float(lon[0]), self.station_pt[v], home=True,
                          trip=self.civilian.one_to_one(where, self.station_pt[v], depart=self.hour(t)),
                          relocated=False)  # fmt: skip
        self.start_break(v, max(t, st.t1[v]))

    def start_break(self, v: int, at: float) -> None:
        """Vehicle ``v`` (idle or just clear, heading home) is unavailable until ``at`` + the break."""
        st = self.state
        st.busy[v] = True
        st.break_due[v] = False
        self.push(at + self.fleet.break_s, _BREAK_END, v)

    def on_break_end(self, v: int, t: float) -> None:
        st = self.state
        st.busy[v] = False
        self.clear_pt[v] = self.station_pt[v]
        self.clear_hospital[v] = -1
        if self.off_if_shift_ended(v):
            return
        self.offer_stack(v, t, self.station_pt[v], at_station=True)

    def on_welfare(self, call: int, t: float) -> None:
        """A welfare callback to a call still on the stack (:mod:`core.stack`, rule 4)."""
        if t != self.welfare_at[call] or not any(q[2] == call for q in self.queue):
            return
        r = self.rules
        u = float(self.rng.random())
        if u < r.welfare_cancel_share:
            self.queue = [q for q in self.queue if q[2] != call]
            self._arrays = None
            self.cancelled += 1
            return
        if u < r.welfare_cancel_share + r.welfare_upgrade_share and self.priority[call] > 0:
            self.priority[call] -= 1
            self.upgraded += 1
            self.queue = [(int(self.priority[call]), q[1], q[2]) if q[2] == call else q for q in self.queue]
            self._arrays = None
        self.welfare_at[call] = t + r.welfare_every_s
        self.push(t + r.welfare_every_s, _WELFARE, call)

    def offer_stack(self, v: int, t: float, where: Snapped, *, at_station: bool) -> bool:
        """Offer a vehicle just free at ``where`` the stack (:mod:`core.stack`, rule 2); whether it took a call."""
        if not self.queue:
            return False
        if self.batch is not None and self.fleet.vtype[v] == AEU:
            self.auction_stack(t)
            return bool(self.state.busy[v])
        c = self.calls
        if self._arrays is None:  # the stack as arrays, rebuilt only when it changed
            calls = np.array([q[2] for q in self.queue], dtype=np.int64)
            self._arrays = (calls, np.array([q[0] for q in self.queue], dtype=np.int64),
                            np.array([q[1] for q in self.queue]), c.lat[calls], c.lon[calls])  # fmt: skip
        calls, priority, ready, lat, lon = self._arrays
        d = haversine_m(float(where.lat[0]), float(where.lon[0]), lat, lon)
        is_aeu = self.fleet.vtype[v] == AEU
        eligible = None if is_aeu else (priority <= self.rules.fru_up_to) & ~self.first_sent[calls]
        pick = stack_pick(priority, ready, d, self.rules, eligible=eligible, nearest_if_none=is_aeu)
        if pick is None:
            return False
        call = int(calls[pick])
        if is_aeu:
            self.queue.pop(pick)
            self._arrays = None
        self.dispatch(v, call, t, where, at_station=at_station, decided_by=_STACK)
        return True

    def auction_stack(self, t: float) -> None:
        """A decision epoch (:mod:`core.batch_dispatch`): every waiting AEU request auctioned among idle AEUs."""
        rules, st, c = self.batch, self.state, self.calls
        if rules is None or not self.queue:
            return
        idle = (st.on_shift & ~st.busy & self.of_type[AEU]).nonzero()[0]
        if idle.size == 0:
            return
        order = stack_order([q[0] for q in self.queue], [q[1] for q in self.queue])
        tasks = [self.queue[i] for i in order]
        calls = np.array([q[2] for q in tasks], dtype=np.int64)
        lat, lon, home = st.positions(idle, t)
        where = self.located(idle, lat, lon, home)
        crow = haversine_m(lat[:, None], lon[:, None], c.lat[calls][None, :], c.lon[calls][None, :])
        k = min(rules.candidates, idle.size)
        routed = np.zeros(crow.shape, dtype=bool)  # each call's k nearest idle ambulances
        if idle.size > k:
            np.put_along_axis(routed, np.argpartition(crow, k - 1, axis=0)[:k], True, axis=0)
        else:
            routed[:] = True
        travel = np.full(crow.shape, np.inf)
        hour = self.hour(t)
        if idle.size < len(calls):  # fewer vehicles than calls (a surge): one sweep per vehicle
            targets = self.call_pts[calls]
            for i in range(idle.size):
                cols = routed[i].nonzero()[0]
                if cols.size:
                    travel[i, cols] = self.blue.one_to_many(where[i], targets[cols], depart=hour)
        else:  # one sweep per call, from its candidates (the same times: shortest paths either way)
            for j, call in enumerate(calls.tolist()):
                rows = routed[:, j].nonzero()[0]
                travel[rows, j] = self.blue.many_to_one(where[rows], self.call_pt(call), depart=hour)
        priority = np.array([q[0] for q in tasks], dtype=np.int64)
        bid = np.isfinite(travel)
        n_bids = bid.sum(axis=0)  # per call: the ambulances routed to it
        factors = self.epoch_factors(idle, calls, lat, lon, t)
        cost = np.zeros(travel.shape)
        for name, w in rules.bid_weights.items():
            values = travel if name == "travel_time" else factors.get(name)
            if w > 0 and values is not None:
                cost = cost + w * values
        cost[~bid] = np.inf
        pairs = assign(cost, priority, crow, rules)
        epoch = self.batches
        self.batches += 1
        self.batches_several += len(tasks) > 1
        self.epoch_bids += int(n_bids.sum())
        self.epoch_sums["travel_time"] += float(travel[bid].sum())
        self.epoch_sums["stack_priority"] += float((n_bids * priority).sum())
        for name, values in factors.items():
            self.epoch_sums[name] = self.epoch_sums.get(name, 0.0) + float(
                np.broadcast_to(values, travel.shape)[bid].sum()
            )
        if not pairs:
            return
        taken = {int(order[j]) for _, j in pairs}
        self.queue = [q for i, q in enumerate(self.queue) if i not in taken]
        self._arrays = None
        for i, j in pairs:  # ``where`` is already the station's own point for a vehicle at its station
            self.dispatch(int(idle[i]), int(calls[j]), t, where[i], at_station=bool(home[i] & st.at_home[idle[i]]),
                          decided_by=_EPOCH_AUCTION, batch=epoch,
                          bid=float(cost[i, j] + rules.priority_s * priority[j]), bids=int(n_bids[j]))  # fmt: skip

    # --- move-up (core.relocation) --------------------------------------------------------------------------
    def book_relocation(self, t: float) -> None:
        """The idle fleet changed (a dispatch, a clear): book a relocation decision, at most one per ``every_s``."""
        r = self.relocation
        if not r.moves or self.relocation_booked:
            return
        self.relocation_booked = True
        self.push(max(t, self.last_relocation + r.every_s), _RELOCATE, -1)

    def relocate(self, t: float) -> None:
        """A relocation decision: idle ambulances moved to posts (:mod:`core.relocation`), none over its cap."""
        self.relocation_booked, self.last_relocation = False, t
        st, r = self.state, self.relocation
        idle = (st.on_shift & ~st.busy & self.of_type[AEU]).nonzero()[0]
        free = (self.move_times[idle] < t - 3600.0).any(axis=1)  # a move left under the hourly cap
        if not free.any() or self.demand is None:
            return
        snap = self.demand.snapshot_at(self.epoch + pd.Timedelta(seconds=t))
        if not snap.rate.any():  # no history to say where calls come from: nobody is moved on no evidence
            return
        post_cells = snap.cells_of(self.post_lat, self.post_lon)
        lat, lon, arrived = st.positions(idle, t)
        hour = self.hour(t)
        if r.mode == "compliance":
            ranking = self._rankings.get(id(snap))
            if ranking is None:
                ranking = self._rankings[id(snap)] = compliance_ranking(snap, post_cells)
            targets = compliance_targets(
                ranking, self.post_lat, self.post_lon, st.dest_lat[idle], st.dest_lon[idle]
            )
            gone = haversine_m(
                st.dest_lat[idle], st.dest_lon[idle], self.post_lat[targets], self.post_lon[targets]
            )
            for i in ((targets >= 0) & free & (gone > POST_RADIUS_M)).nonzero()[0]:
                where = self.located(idle[i : i + 1], lat[i : i + 1], lon[i : i + 1], arrived[i : i + 1])
                trip = self.civilian.one_to_one(where, self.post_pts[int(targets[i])], depart=hour)
                if np.isfinite(trip):
                    self.move_up(int(idle[i]), int(targets[i]), t, float(lat[i]), float(lon[i]), trip)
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
                crow = haversine_m(lat[cand], lon[cand], self.post_lat[p], self.post_lon[p])
                cand = cand[np.argsort(crow, kind="stable")[: r.candidates]]
                where = self.located(idle[cand], lat[cand], lon[cand], arrived[cand])
                trips = self.civilian.many_to_one(where, self.post_pts[p], depart=hour)
                score = values[cand, p] - trips - r.move_penalty_s
                j = int(np.argmax(score))
                if score[j] > best[0]:
                    best = (float(score[j]), int(cand[j]), p, float(trips[j]))
            _, i, p, trip = best
            if i < 0:
                return
            self.move_up(int(idle[i]), p, t, float(lat[i]), float(lon[i]), trip)
            free[i] = False

    def move_up(self, v: int, post: int, t: float, lat: float, lon: float, trip: float) -> None:
        """Send idle ambulance ``v`` (now at lat, lon) to wait at ``post``; count it against its hourly cap."""
        st = self.state
        home = (
            haversine_m(self.post_lat[post], self.post_lon[post], st.station_lat[v], st.station_lon[v]) < 50.0
        )
        self.drive_to(v, t, lat, lon, self.post_pts[post], home=bool(home), trip=trip, relocated=True)
        self.move_times[v, int(np.argmin(self.move_times[v]))] = t

    def epoch_factors(
        self, idle: IntArray, calls: IntArray, lat: FloatArray, lon: FloatArray, t: float
    ) -> dict[str, FloatArray]:
        """The weighted bid factors beyond travel time of an epoch's (ambulance, call) pairs, in their own units.

        Only those with a weight are computed: coverage loss (per ambulance: calls per hour only it reaches among
        the idle ambulances), jobs on shift, and 1 for a call outside the ambulance's home CCG.
        """
        rules = self.batch
        w = {} if rules is None else rules.bid_weights
        out: dict[str, FloatArray] = {}
        if w.get("coverage_loss", 0.0) > 0 and self.demand is not None:
            snap = self.demand.snapshot_at(self.epoch + pd.Timedelta(seconds=t))
            out["coverage_loss"] = coverage_loss_per_hour(snap, lat, lon, [], [])[:, None]
        if w.get("workload", 0.0) > 0:
            out["workload"] = self.jobs_on_shift[idle].astype(float)[:, None]
        if w.get("leaving_home_ccg", 0.0) > 0:
            home = self.fleet.home_ccg_idx[idle][:, None]
            out["leaving_home_ccg"] = (home != self.calls.ccg_idx[calls][None, :]).astype(float)
        return out

    def divert_for(self, call: int, t: float) -> bool:
        """Stand down the nearest ambulance on its way to a less urgent call, for ``call`` (rule 3); whether done."""
        r, st, c = self.rules, self.state, self.calls
        prio = int(self.priority[call])
        if prio > r.divert_up_to:
            return False
        busy = (
            st.busy & st.on_shift & self.of_type[AEU] & (self.job_arrival > t) & (self.job_seq >= 0)
        ).nonzero()[0]
        busy = busy[r.may_divert(prio, self.priority[self.job_call[busy]])]
        if busy.size == 0:
            return False
        heading = self.job_call[busy]  # straight-line progress to the scene, as idle vehicles' progress home
        lat, lon, _ = progress_home(self.job_from[busy, 0], self.job_from[busy, 1], c.lat[heading],
                                    c.lon[heading], self.job_depart[busy], self.job_arrival[busy], t)  # fmt: skip
        d = haversine_m(c.lat[call], c.lon[call], lat, lon)
        j = int(d.argmin())
        if d[j] > r.reach_m[prio]:
            return False
        v = int(busy[j])
        where = self.engine.net.on_road(lat[j : j + 1], lon[j : j + 1])  # on a road, no off-road leg
        self.stand_down(v, t, float(where.lat[0]), float(where.lon[0]))
        self.clear_pt[v] = where
        self.clear_hospital[v] = -1
        if self.batch is not None:  # the diverted ambulance takes the call it was diverted for
            k = next(i for i, q in enumerate(self.queue) if q[2] == call)
            self.queue.pop(k)
            self._arrays = None
            self.dispatch(v, call, t, where, at_station=False, decided_by=_DIVERSION)
        elif not self.offer_stack(v, t, where, at_station=False):  # cannot happen: ``call`` is on the stack
            self.go_home(v, t)
        return True

    def stand_down(self, v: int, t: float, lat: float, lon: float) -> None:
        """Cancel vehicle ``v``'s job at ``t``, at (lat, lon): no arrival in the record; its call waits again."""
        st = self.state
        row = list(self.rows[self.job_row[v]])
        call = int(row[0])
        row[6], row[7], row[8], row[9] = float("nan"), t, lat, lon
        if row[10]:
            self.conveyed[call] = False
        row[10], row[11] = False, -1  # still the first sent, if it was (the record's first_responder)
        self.rows[self.job_row[v]] = tuple(row)
        self.driving_s -= self.job_arrival[v] - max(t, self.job_depart[v])  # the rest of the way, not driven
        self.job_seq[v] = -1
        st.busy[v] = False
        st.from_lat[v], st.from_lon[v] = lat, lon
        st.t0[v] = st.t1[v] = t
        self.diverted += 1
        self.wait(call, t)

    # --- dispatch -------------------------------------------------------------------------------------------
    def request(self, call: int, t: float, vtype: int) -> int | None:
        """Offer the nearest idle vehicles of ``vtype`` to the policy; dispatch its choice; the type sent, or None."""
        st, f, c = self.state, self.fleet, self.calls
        idle = (st.on_shift & ~st.busy & self.of_type[vtype]).nonzero()[0]
        if idle.size == 0:
            return None
        lat, lon, home = st.positions(idle, t)
        dy = lat - c.lat[call]
        dx = (lon - c.lon[call]) * np.cos(np.radians(c.lat[call]))
        d2 = dx * dx + dy * dy
        k = min(self.cycle.candidates_k, idle.size)
        near = d2.argpartition(k - 1)[:k] if idle.size > k else np.arange(idle.size)
        near = near[d2[near].argsort(kind="stable")]
        vehicles = idle[near]
        rep_lat, rep_lon, rep_home = st.positions(vehicles, t - self.cycle.avl_lag_s)
        cat = np.concatenate
        both = self.located(cat((vehicles, vehicles)), cat((lat[near], rep_lat)), cat((lon[near], rep_lon)),
                            cat((home[near], rep_home)))  # fmt: skip
        cands = Candidates(
            vehicle=vehicles,
            vtype=f.vtype[vehicles],
            true=both[: len(vehicles)],
            reported=both[len(vehicles) :],
            home_ccg_idx=f.home_ccg_idx[vehicles],
            at_station=home[near] & st.at_home[vehicles],
            jobs_on_shift=self.jobs_on_shift[vehicles],
            idle_lat=lat,
            idle_lon=lon,
            idle_pos=near,
        )
        req = Request(
            call, t, self.hour(t), vtype, self.call_pt(call), int(c.ccg_idx[call]), bool(c.urgent[call])
        )
        pick = self.policy.choose(req, cands)
        if pick is None:
            return None
        v = int(vehicles[pick])
        if st.busy[v] or not st.on_shift[v]:
            msg = f"policy chose vehicle {f.vehicle_id[v]}, which is not idle"
            raise SimulationError(msg)
        at_station = bool(cands.at_station[pick])
        self.dispatch(
            v, call, t, self.station_pt[v] if at_station else cands.true[pick], at_station=at_station,
            decided_by=_POLICY,
        )  # fmt: skip
        return int(f.vtype[v])

    def located(self, vehicles: IntArray, lat: FloatArray, lon: FloatArray, arrived: BoolArray) -> Snapped:
        """Vehicles' positions on the road network, with no off-road leg.

        Arrived where it waits (its station, say): that place's own snapped point. On the move: the road node
        nearest the straight-line position (which may cross parks, rivers or the boundary, while a vehicle is on a
        road).
        """
        sp = self.dest_pts
        idx, snap = sp.node_idx[vehicles].copy(), sp.snap_m[vehicles].copy()
        out_lat, out_lon = sp.lat[vehicles].copy(), sp.lon[vehicles].copy()
        moving = (~arrived).nonzero()[0]
        if moving.size:
            road = self.engine.net.on_road(lat[moving], lon[moving])
            idx[moving], out_lat[moving], out_lon[moving] = road.node_idx, road.lat, road.lon
            snap[moving] = 0.0
        return Snapped(out_lat, out_lon, idx, snap)

    def travel_s(self, router: Router, src: Snapped, dst: Snapped, hour: int) -> float:
        return self.noisy(router.one_to_one(src, dst, depart=hour))

    def noisy(self, est: float) -> float:
        """A trip's time as driven: the router's estimate times a mean-one lognormal draw."""
        sigma = self.cycle.travel_sigma
        return est * float(np.exp(sigma * self.rng.standard_normal() - sigma * sigma / 2))

    def dispatch(
        self,
        v: int,
        call: int,
        t: float,
        start: Snapped,
        *,
        at_station: bool,
        decided_by: int,
        batch: int = -1,
        bid: float = float("nan"),
        bids: int = -1,
    ) -> None:
        """Send vehicle ``v`` from ``start`` (where it really is) and book its whole job until clear."""
        c, f, st, cyc = self.calls, self.fleet, self.state, self.cycle
        hour = self.hour(t)
        router = self.blue if c.urgent[call] else self.civilian
        target = self.call_pt(call)
        mobilise = _lognormal(
            self.rng, cyc.mobilise_station_s if at_station else cyc.mobilise_road_s, cyc.mobilise_sigma
        )
        drive = self.travel_s(router, start, target, hour)
        self.driving_s += drive - max(st.t1[v] - t, 0.0)  # sent on from its way home: the rest is not driven
        self.book_relocation(t)
        arrival = t + mobilise + drive
        is_aeu = f.vtype[v] == AEU
        hospital = None
        if is_aeu and c.convey[call] and not self.conveyed[call]:
            self.conveyed[call] = True
            leave = arrival + c.scene_aeu_s[call]
            hospital, to_hospital = self.hospital_for(call, self.hour(leave))
            to_hospital = self.noisy(to_hospital)
            self.driving_s += to_hospital
            at_hospital = leave + to_hospital
            handover = c.handover_s[call] * self.hospital_factor[hospital]
            clear = at_hospital + handover * self.cycle.handover_by_hour[self.hour(at_hospital) % 24]
            clear_lat, clear_lon = self.hospitals.lat[hospital], self.hospitals.lon[hospital]
            self.clear_pt[v] = self.hosp_pt[hospital]
            self.clear_hospital[v] = hospital
        else:
            clear = arrival + (c.scene_aeu_s[call] if is_aeu else c.scene_fru_s[call])
            clear_lat, clear_lon = c.lat[call], c.lon[call]
            self.clear_pt[v] = target
            self.clear_hospital[v] = -1
        first = not self.first_sent[call]
        self.first_sent[call] = True
        self.jobs_on_shift[v] += 1
        self.job_row[v] = len(self.rows)
        self.rows.append((
            call, v, int(f.vtype[v]), t, float(start.lat[0]), float(start.lon[0]), arrival, clear, float(clear_lat),
            float(clear_lon),
            hospital is not None, -1 if hospital is None else hospital, first, decided_by, batch, bid, bids,
        ))  # fmt: skip
        st.busy[v] = True
        st.from_lat[v], st.from_lon[v] = clear_lat, clear_lon
        st.t0[v] = st.t1[v] = clear  # at its clear location until it leaves (go_home sets the trip)
        self.job_call[v], self.job_depart[v], self.job_arrival[v] = call, t + mobilise, arrival
        self.job_from[v] = float(start.lat[0]), float(start.lon[0])
        self.job_seq[v] = self.push(clear, _CLEAR, v)

    def hospital_for(self, call: int, hour: int) -> tuple[int, float]:
        """The nearest hospital by blue-light time, or the second nearest as drawn for the call; the time there.

        Only the :data:`HOSPITAL_SHORTLIST` nearest by straight line are routed to. The time comes with the
        choice because the choice already routed it (a second query for the same trip cost 3% of a year).
        """
        if self.choose_hospital is not None:
            h = self.choose_hospital(call, self.call_pt(call), hour)
            return h, self.blue.one_to_one(self.call_pt(call), self.hosp_pt[h], depart=hour)
        if self._shortlist is None:
            self._shortlist = self._nearest_hospitals()
        short = self._shortlist[call]
        times = self.blue.one_to_many(self.call_pt(call), self.hosp_pts[short], depart=hour)
        order = times.argsort()
        k = int(order[1] if self.calls.second_hospital[call] and len(order) > 1 else order[0])
        return int(short[k]), float(times[k])

    def _nearest_hospitals(self, chunk: int = 20_000) -> IntArray:
        """Every call's :data:`HOSPITAL_SHORTLIST` nearest hospitals by straight line, nearest first.

        Computed in one vectorised pass: call by call it cost more than the routing.
        """
        c, h = self.calls, self.hospitals
        out = np.empty((len(c), min(HOSPITAL_SHORTLIST, len(h.lat))), dtype=np.int64)
        for s in range(0, len(c), chunk):
            crow = haversine_m(
                c.lat[s : s + chunk, None], c.lon[s : s + chunk, None], h.lat[None], h.lon[None]
            )
            out[s : s + chunk] = np.argsort(crow, axis=1)[:, : out.shape[1]]
        return out

    def go_home(self, v: int, t: float) -> None:
        st = self.state
        hour = self.hour(t)
        hospital = int(self.clear_hospital[v])
        key = (hospital, int(self.station_pts.node_idx[v]), int(self._home_band[hour]))
        trip = self._home_trip.get(key) if hospital >= 0 else None
        if trip is None:
            trip = self.civilian.one_to_one(self.clear_pt[v], self.station_pt[v], depart=hour)
            if hospital >= 0:
                self._home_trip[key] = trip
        self.drive_to(v, t, float(st.from_lat[v]), float(st.from_lon[v]), self.station_pt[v], trip=trip, home=True,
                      relocated=False, dest=(float(st.station_lat[v]), float(st.station_lon[v])))  # fmt: skip

    def after_job(self, v: int, t: float) -> None:
        """A vehicle clear and not sent on: home, or (relocation ``none``) waiting where it cleared."""
        if self.relocation.mode != "none":
            self.go_home(v, t)
            return
        st = self.state
        self.stay(v, t, float(st.from_lat[v]), float(st.from_lon[v]), self.clear_pt[v], home=False)

    def stay(self, v: int, t: float, lat: float, lon: float, pt: Snapped, *, home: bool) -> None:
        """Vehicle ``v`` waits from ``t`` where it is, at (lat, lon), on the network ``pt`` (a move of no length)."""
        st = self.state
        st.from_lat[v], st.from_lon[v] = lat, lon
        st.t0[v] = st.t1[v] = t
        self.wait_at(v, lat, lon, pt, home=home)
        self.moves.append((v, t, t, lat, lon, lat, lon, False))

    def wait_at(self, v: int, lat: float, lon: float, pt: Snapped, *, home: bool) -> None:
        """Make (lat, lon), on the network ``pt``, where vehicle ``v`` waits once its current move ends."""
        st, d = self.state, self.dest_pts
        st.dest_lat[v], st.dest_lon[v], st.at_home[v] = lat, lon, home
        d.lat[v], d.lon[v], d.node_idx[v], d.snap_m[v] = pt.lat[0], pt.lon[0], pt.node_idx[0], pt.snap_m[0]

    def drive_to(
        self,
        v: int,
        t: float,
        lat: float,
        lon: float,
        pt: Snapped,
        *,
        home: bool,
        trip: float,
        relocated: bool,
        dest: tuple[float, float] | None = None,
    ) -> None:
        """Send idle vehicle ``v``, now at (lat, lon), to wait at ``pt`` (``trip`` seconds away).

        ``dest`` is where it waits, when not ``pt``'s own point (a station's true place, for the truth log).
        """
        st = self.state
        self.driving_s += trip - max(st.t1[v] - t, 0.0)  # the rest of its current move is not driven
        st.from_lat[v], st.from_lon[v] = lat, lon
        st.t0[v], st.t1[v] = t, t + trip
        to_lat, to_lon = dest or (float(pt.lat[0]), float(pt.lon[0]))
        self.wait_at(v, to_lat, to_lon, pt, home=home)
        self.moves.append((v, t, t + trip, lat, lon, to_lat, to_lon, relocated))

    def frame(self) -> pd.DataFrame:
        cols = [
            "call", "vehicle", "vtype", "dispatch_s", "dispatch_lat", "dispatch_lon", "arrival_s", "clear_s",
            "clear_lat", "clear_lon", "conveyed", "hospital", "first_responder", "decided_by", "batch", "bid",
            "n_bids",
        ]  # fmt: skip
        return pd.DataFrame(self.rows, columns=cols)


def simulate(
    engine: RoutingEngine,
    calls: Calls,
    fleet: Fleet,
    hospitals: Hospitals,
    policy: DispatchPolicy,
    cycle: JobCycle,
    *,
    epoch: pd.Timestamp,
    rng: np.random.Generator,
    progress: Callable[[int], None] | None = None,
    choose_hospital: Callable[[int, Snapped, int], int] | None = None,
    first_unit_any_type: bool = False,
    stack: StackRules | None = None,
    batch: BatchRules | None = None,
    relocation: RelocationRules | None = None,
    demand: DemandSurface | None = None,
) -> SimulationResult:
    """Run the fleet through the calls with ``policy`` choosing vehicles (module docstring for the model).

    ``progress`` is called with the number of calls handled since its last call (for a progress bar).
    ``choose_hospital(call, scene, hour)`` replaces the nearest-hospital rule (a conveyance auction, say).
    ``first_unit_any_type`` offers each call's first unit from both vehicle types (the negative control's
    dispatcher, which sends the fastest idle vehicle whatever the plan). ``stack`` sets the rules for waiting calls
    (default: no diversion, no welfare callbacks, any reach). ``batch`` serves waiting ambulance requests by
    decision epochs instead (:mod:`core.batch_dispatch`). ``relocation`` says where idle ambulances wait
    (:mod:`core.relocation`; default: their stations); move-up needs ``demand``, the Category A demand surface.
    Deterministic for a given ``rng`` state and inputs.
    """
    sim = _Simulation(engine, calls, fleet, hospitals, policy, cycle, epoch, rng, progress, choose_hospital,
                      first_unit_any_type=first_unit_any_type, stack=stack, batch=batch, relocation=relocation,
                      demand=demand)  # fmt: skip
    result = sim.run()
    logger.info(
        "simulated %d calls: %d responses, %d unserved, %d diversions, %d welfare cancellations",
        len(calls),
        len(result.responses),
        result.unserved_calls,
        result.diverted,
        result.welfare_cancelled,
    )
    return result
