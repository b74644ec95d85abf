"""The fleet simulation: one discrete-event engine, with a pluggable dispatch policy, for a day or a year.

The generator runs it with the historical-dispatcher model (:mod:`core.dispatch.policies`) to write a synthetic year;
an auction plugs in as another :class:`~core.dispatch.policy.DispatchPolicy` to replay the same calls
closed-loop. There is one simulation, not one per use.

Model
-----
- Time is seconds since the simulation's start (``epoch``, UTC). Vehicles work shifts (on-shift intervals); a
  vehicle whose shift ends during a job finishes the job first.
- A call becomes ready for dispatch ``ready_s`` after it was answered. Its plan asks for an FRU, an AEU, both (FRU
  first) or neither; with ``first_unit_any_type`` a Category A call's first unit is offered from idle vehicles of
  both types (an AEU sent first stands for one of the plan's units). For each unit the simulation offers the policy
  the ``candidates_k`` nearest idle on-shift vehicles of that type (straight-line distance from where they really
  are); the policy picks one or none. An AEU request that cannot be met waits on the stack, served by the documented
  rules of :mod:`core.dispatch.stack` (order, offer to freed vehicles, diversion, welfare callbacks); an FRU request
  that cannot be met is dropped, or turned into an AEU request if the plan has no AEU. With ``batch`` every AEU
  request joins the stack and decision epochs allocate the whole stack at once instead (:mod:`core.dispatch.batch`);
  diversion and welfare callbacks still apply.
- Category A under 2016's rule (``first_unit_any_type``, the generator's default): the first unit is the
  policy's choice among idle vehicles of either type; if it cannot convey, an ambulance follows; a call with
  ``Calls.second_unit`` (Red 1) whose first unit was an ambulance gets a second resource where one is free. A car
  goes to a less urgent call only by ``StackRules.cars_lower_if_no_category_a``.
  How often the first unit was the nearest (by the blue-light engine from where each candidate truly was) is
  counted: ``SimulationResult.first_unit_nearest``.
- REAP (``reap``, :mod:`core.dispatch.reap`, applied by :mod:`core.simulation.escalation`): the level is reviewed
  every ``review_s``; by level, new low calls are closed by telephone advice, low calls are held (put on the
  stack, offered to no vehicle, until the level drops), and vacant shifts (``Fleet.shift_vacant``) that start are
  filled by overtime.
- Crews take a meal break when it falls due (``Fleet.break_due_s``): at once if idle, else when they next clear;
  the break is protected (taken at the station, unavailable for ``Fleet.break_s``).
- A dispatched vehicle mobilises (longer from a station than on the road), drives (the blue-light engine for
  urgent calls, civilian otherwise, times multiplied by lognormal noise so that "observed" times differ from any
  estimate), spends its scene time, and an AEU that conveys drives to a hospital (the nearest, or the second
  nearest with a set probability) and hands over: the call's drawn handover time times the hospital's factor and
  the hour's (``Hospitals.handover_factor``, ``JobCycle.handover_by_hour``). Then it is clear: it is offered the
  stack, or drives back to its station at civilian speed. Only the stack's diversion rule stands a vehicle down.
- Where an idle ambulance waits is ``relocation``'s (:mod:`core.dispatch.relocation`): its station by default, where it
  cleared with ``none``, or a post that move-up sends it to (never while on a job, at most so often an hour). A
  crew waiting anywhere but its own station mobilises as on the road.
- Idle vehicles on the way are at the straight-line interpolation between where they left and where they will wait,
  on the road nearest to it (:func:`~core.simulation.state.progress_home`). What the CAD shows (``reported``
  positions) lags
  ``avl_lag_s`` behind. Every such move is recorded (``SimulationResult.moves``): the ground truth of where idle
  vehicles were, which the study's method has to estimate.
"""

from __future__ import annotations

import functools
import heapq
import logging
from collections.abc import Callable

import numpy as np
import pandas as pd

from core.arrays import BoolArray, FloatArray, IntArray
from core.clock import HOURS_PER_WEEK, hours_of_week
from core.coords import METRES_PER_DEGREE, haversine_m
from core.dispatch.batch import BatchRules
from core.dispatch.coverage import DemandSurface
from core.dispatch.policy import Candidates, DispatchPolicy, Request, VehicleType
from core.dispatch.reap import ReapRules
from core.dispatch.relocation import RelocationRules
from core.dispatch.stack import StackRules, stack_pick
from core.errors import ConfigError, SimulationError
from core.routing.engine import Router, RoutingEngine
from core.routing.network import Snapped
from core.simulation.breaks import on_break_due, on_break_end, start_break
from core.simulation.epochs import auction_stack
from core.simulation.escalation import closed_by_telephone, held, on_review, on_vacancy
from core.simulation.hospital_choice import hospital_for
from core.simulation.model import (
    Break,
    Calls,
    DecidedBy,
    Dispatched,
    Event,
    Fleet,
    Hospitals,
    JobCycle,
    Moved,
    SimulationResult,
)
from core.simulation.move_up import book_relocation, relocate
from core.simulation.schedule import fixed_events
from core.simulation.state import FleetState
from core.simulation.waiting import StackArrays, divert_for, on_welfare, stack_arrays, with_row, without_row

__all__ = ["simulate"]

logger = logging.getLogger(__name__)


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
        reap: ReapRules | None = None,
    ) -> None:
        self.engine, self.calls, self.fleet, self.hospitals = engine, calls, fleet, hospitals
        self.reap = reap or ReapRules()
        self.reap_level = 1
        self.reap_log: list[tuple[float, int]] = []
        self.filled: list[int] = []
        self.hear_and_treat = 0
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
        """Each factor's sum over the epochs' bids
        (:attr:`~core.simulation.model.SimulationResult.epoch_factor_sums`)."""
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
        self.state = FleetState(fleet)
        self.of_type = {
            VehicleType.AEU: fleet.vtype == VehicleType.AEU,
            VehicleType.FRU: fleet.vtype == VehicleType.FRU,
            VehicleType.ANY: np.ones(len(fleet), dtype=bool),
        }
        """Which vehicles are of each requested type (``VehicleType.ANY``: all)."""
        self.vtype_of: list[int] = fleet.vtype.tolist()
        self.is_aeu: list[bool] = (fleet.vtype == VehicleType.AEU).tolist()
        """Each vehicle's type and whether it is an ambulance, as plain Python values: asked at every dispatch, where
        comparing a NumPy integer with the enum took about 8 us (line profiler, 3 generated days)."""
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
        self.compliance_rankings: dict[int, IntArray] = {}
        self.hosp_pt = [self.hosp_pts[h] for h in range(len(hospitals.lat))]
        self._shortlist: IntArray | None = None
        """Each call's nearest hospitals by straight line, made on first need
        (:func:`core.simulation.hospital_choice.nearest_hospitals`)."""
        self._home_trip: dict[tuple[int, int, int], float] = {}
        """(hospital, station node, speed band) -> civilian drive home: hospitals repeat, scenes do not."""
        bands = getattr(self.civilian.profile, "band_of_hour", None)
        self._home_band = np.arange(HOURS_PER_WEEK) if bands is None else np.asarray(bands)
        """The civilian router's speed band of each hour of week: its times change only from band to band."""
        horizon_s = float(max(calls.t_s.max(initial=0), fleet.shift_end_s.max(initial=0)))
        self.horizon_s = horizon_s
        self._hour_of_week: list[int] = self._hours(epoch, horizon_s).tolist()
        self.events: list[tuple[float, int, int, int]] = []
        self.seq = 0
        self.queue: list[tuple[int, float, int]] = []
        """The stack: (priority, ready time, call), one entry per AEU still wanted."""
        self.stack_arrays: StackArrays | None = None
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
        self.first_unit_choices = self.first_unit_nearest = 0
        self.welfare_at = np.full(len(calls), np.nan)
        """When each waiting call's next welfare callback is due (one chain per call)."""
        self.jobs_on_shift = np.zeros(n, dtype=np.int64)
        self.first_sent = np.zeros(len(calls), dtype=bool)
        self.conveyed = np.zeros(len(calls), dtype=bool)
        self.clear_pt: list[Snapped] = list(self.station_pt)
        """Where each vehicle last cleared (or its station), snapped: the start of its next trip."""
        self.clear_hospital = np.full(len(fleet), -1, dtype=np.int64)
        """The hospital each vehicle last cleared at, or -1."""
        self.rows: list[Dispatched] = []
        self.moves: list[Moved] = []
        self.breaks: list[Break] = []

    @staticmethod
    def _hours(epoch: pd.Timestamp, horizon_s: float) -> IntArray:
        """The London hour of week of every hour since the (hour-aligned) epoch, across clock changes."""
        if epoch != epoch.floor("h"):
            msg = f"the simulation epoch {epoch} must be on the hour"
            raise ConfigError(msg)
        return hours_of_week(pd.date_range(epoch, periods=int(horizon_s // 3600) + 49, freq="h"))

    def hour(self, t: float) -> int:
        """Hour of week, London time, at ``t`` seconds after the epoch."""
        return self._hour_of_week[int(t // 3600)]

    def push(self, t: float, kind: Event, arg: int) -> int:
        self.seq += 1
        heapq.heappush(self.events, (t, kind, self.seq, arg))
        return self.seq

    def run(self) -> SimulationResult:
        c = self.calls
        fixed = fixed_events(self.fleet, self.calls, first_seq=self.seq + 1)
        self.seq += fixed.count
        if self.batch is not None and len(c):
            self.push(float(c.t_s[0]) + self.batch.every_s, Event.EPOCH, -1)
        if self.reap.active and len(c):
            self.push(float(c.t_s[0]), Event.REAP, -1)
        done = 0
        events = self.events
        coming = next(fixed.rows, None)
        pop = heapq.heappop
        CALL, CLEAR, SHIFT_START, SHIFT_END = Event.CALL, Event.CLEAR, Event.SHIFT_START, Event.SHIFT_END
        WELFARE, BREAK, EPOCH, RELOCATE, REAP, VACANCY = (
            Event.WELFARE,
            Event.BREAK,
            Event.EPOCH,
            Event.RELOCATE,
            Event.REAP,
            Event.VACANCY,
        )
        while True:  # the earlier of the fixed schedule's next event and the heap's: one order, as one heap
            if events and (coming is None or events[0] < coming):
                t, kind, seq, arg = pop(events)
            elif coming is not None:
                t, kind, seq, arg = coming
                coming = next(fixed.rows, None)
            else:
                break
            if kind == CALL:
                self.on_call(arg, t)
                done += 1
                if self.progress is not None and done % 1000 == 0:
                    self.progress(1000)
            elif kind == CLEAR:
                if seq == self.job_seq[arg]:
                    self.on_clear(arg, t)
            elif kind == SHIFT_START:
                self.on_shift_start(arg, t)
            elif kind == SHIFT_END:
                self.on_shift_end(arg)
            elif kind == WELFARE:
                on_welfare(self, arg, t)
            elif kind == BREAK:
                on_break_due(self, arg, t)
            elif kind == EPOCH:
                auction_stack(self, t)
                if self.batch is not None and t < self.horizon_s:
                    self.push(t + self.batch.every_s, Event.EPOCH, -1)
            elif kind == RELOCATE:
                relocate(self, t)
            elif kind == REAP:
                on_review(self, t)
            elif kind == VACANCY:
                on_vacancy(self, arg, t)
            else:
                on_break_end(self, arg, t)
        if self.progress is not None:
            self.progress(done % 1000)
        moves = pd.DataFrame(self.moves, columns=Moved._fields)
        return SimulationResult(
            responses=pd.DataFrame(self.rows, columns=Dispatched._fields),
            unserved_calls=len({q[2] for q in self.queue}),
            moves=moves,
            breaks=pd.DataFrame(self.breaks, columns=Break._fields),
            diverted=self.diverted,
            welfare_cancelled=self.cancelled,
            welfare_upgraded=self.upgraded,
            relocations=int(moves["relocated"].sum()),
            batches=self.batches,
            batches_several=self.batches_several,
            driving_s=self.driving_s,
            epoch_bids=self.epoch_bids,
            epoch_factor_sums=dict(self.epoch_sums) if self.batch is not None else {},
            reap_levels=pd.DataFrame(self.reap_log, columns=["t_s", "level"]),
            filled_shifts=tuple(self.filled),
            hear_and_treat=self.hear_and_treat,
            first_unit_choices=self.first_unit_choices,
            first_unit_nearest=self.first_unit_nearest,
        )

    # --- events ---------------------------------------------------------------------------------------------
    def on_call(self, call: int, t: float) -> None:
        c = self.calls
        aeu_wanted, want_fru = int(c.n_aeu[call]), bool(c.want_fru[call])
        if (aeu_wanted or want_fru) and self.reap.active:
            if closed_by_telephone(self, call):
                return
            if held(self, int(self.priority[call])):  # REAP holds it: on the stack, no vehicle offered
                for _ in range(max(aeu_wanted, 1)):
                    self.wait(call, t)
                return
        if self.first_unit_any_type and c.category_a[call] and (want_fru or aeu_wanted):
            sent = self.request(call, t, VehicleType.ANY)
            if sent is not None:
                want_fru = False  # the first unit went; an AEU also counts as one of the plan's AEUs
                aeu_wanted = max(aeu_wanted - 1, 0) if sent == VehicleType.AEU else aeu_wanted
                if sent == VehicleType.AEU and c.second_unit is not None and c.second_unit[call]:
                    self.request(call, t, VehicleType.ANY)  # a second resource, where one is free
        if want_fru and self.request(call, t, VehicleType.FRU) is None and aeu_wanted == 0:
            aeu_wanted = 1  # no car free: an ambulance instead
        if self.batch is not None:  # the ambulances wanted join the stack for a decision epoch
            for _ in range(aeu_wanted):
                self.wait(call, t)
            if aeu_wanted and self.priority[call] <= self.batch.immediate_up_to:
                auction_stack(self, t)
                for _ in range(sum(q[2] == call for q in self.queue)):
                    divert_for(self, call, t)
        else:
            for _ in range(aeu_wanted):
                if self.request(call, t, VehicleType.AEU) is None:
                    self.wait(call, t)
                    divert_for(self, call, t)
                    if not self.first_sent[call] and self.car_may_take(call):
                        self.request(
                            call, t, VehicleType.FRU, reach_m=self.rules.reach_m[self.priority[call]]
                        )
        # no unit at all yet for an urgent call: a car goes first, as a freed car would (core.dispatch.stack, rule 2)
        urgent = self.priority[call] <= self.rules.fru_up_to
        if not self.first_sent[call] and (aeu_wanted or want_fru) and urgent:
            self.request(call, t, VehicleType.FRU)

    def car_may_take(self, call: int) -> bool:
        """Whether a car may go to ``call`` (cars are kept for Category A: :mod:`core.dispatch.stack`, rule 2).

        Category A always; the rest only with ``cars_lower_if_no_category_a`` and no Category A call on the stack.

        """
        r = self.rules
        if self.priority[call] <= r.fru_up_to:
            return True
        return r.cars_lower_if_no_category_a and not any(q[0] <= r.fru_up_to for q in self.queue)

    def wait(self, call: int, t: float) -> None:
        """Put an AEU request of ``call`` on the stack (in its old place if it was there before)."""
        c = self.calls
        ready = float(c.t_s[call] + c.ready_s[call])
        priority = int(self.priority[call])
        self.queue.append((priority, ready, call))
        if self.stack_arrays is not None:  # one more row, not the whole stack again
            self.stack_arrays = with_row(self.stack_arrays, (call, priority, ready, c.lat[call], c.lon[call]))
        r = self.rules
        if priority >= r.welfare_from:
            waited = t - ready
            due = ready + (r.welfare_after_s if waited < r.welfare_after_s else waited + r.welfare_every_s)
            if due != self.welfare_at[call]:
                self.welfare_at[call] = due
                self.push(due, Event.WELFARE, call)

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
        book_relocation(self, t)
        if st.break_due[v]:
            self.go_home(v, t)
            start_break(self, v, t, max(t, st.t1[v]))
            return
        if self.batch is not None and self.is_aeu[v]:  # on its way home unless the epoch sends it
            self.after_job(v, t)
            auction_stack(self, t)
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

    def offer_stack(self, v: int, t: float, where: Snapped, *, at_station: bool) -> bool:
        """Offer a vehicle just free at ``where`` the stack (rule 2 of :mod:`core.dispatch.stack`); whether taken."""
        if not self.queue:
            return False
        if self.batch is not None and self.is_aeu[v]:
            auction_stack(self, t)
            return bool(self.state.busy[v])
        if self.stack_arrays is None:  # made again only when changed other than by a row
            self.stack_arrays = stack_arrays(self.queue, self.calls)
        calls, priority, ready, lat, lon = self.stack_arrays
        d = haversine_m(float(where.lat[0]), float(where.lon[0]), lat, lon)
        is_aeu = self.is_aeu[v]
        hold = self.reap.holds(self.reap_level)
        eligible = None
        if hold <= int(priority.max()):  # REAP holds the rest, each for at most hold_max_s
            eligible = (priority < hold) | (ready <= t - self.reap.hold_max_s)
        if not is_aeu:
            urgent = priority <= self.rules.fru_up_to
            if self.rules.cars_lower_if_no_category_a and not urgent.any():
                urgent = ~urgent  # no Category A call waits: a car may take a lower one
            eligible = urgent & ~self.first_sent[calls] & (True if eligible is None else eligible)
        pick = stack_pick(priority, ready, d, self.rules, eligible=eligible, nearest_if_none=is_aeu)
        if pick is None:
            return False
        call = int(calls[pick])
        if is_aeu:
            self.queue.pop(pick)
            self.stack_arrays = without_row(self.stack_arrays, pick)
        self.dispatch(v, call, t, where, at_station=at_station, decided_by=DecidedBy.STACK)
        return True

    # --- dispatch -------------------------------------------------------------------------------------------
    def request(self, call: int, t: float, vtype: VehicleType, *, reach_m: float = np.inf) -> int | None:
        """Offer the nearest idle vehicles of ``vtype`` to the policy; dispatch its choice; the type sent, or None.

        Only vehicles within ``reach_m`` (straight line) are offered.

        """
        st, f, c = self.state, self.fleet, self.calls
        idle = (st.on_shift & ~st.busy & self.of_type[vtype]).nonzero()[0]
        if idle.size == 0:
            return None
        lat, lon, home = st.positions(idle, t)
        dy = lat - c.lat[call]
        dx = (lon - c.lon[call]) * np.cos(np.radians(c.lat[call]))
        d2 = dx * dx + dy * dy
        if np.isfinite(reach_m):
            near_enough = d2 <= (reach_m / METRES_PER_DEGREE) ** 2
            if not near_enough.any():
                return None
            idle, lat, lon, home, d2 = (a[near_enough] for a in (idle, lat, lon, home, d2))
        k = min(self.cycle.candidates_k, idle.size)
        near = d2.argpartition(k - 1)[:k] if idle.size > k else np.arange(idle.size)
        near = near[d2[near].argsort(kind="stable")]
        vehicles = idle[near]
        rep_lat, rep_lon, rep_home = st.positions(vehicles, t - self.cycle.avl_lag_s)
        cat = np.concatenate
        both = self.located(
            cat((vehicles, vehicles)),
            cat((lat[near], rep_lat)),
            cat((lon[near], rep_lon)),
            cat((home[near], rep_home)),
        )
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
            call,
            t,
            self.hour(t),
            vtype,
            self.call_pt(call),
            int(c.ccg_idx[call]),
            bool(c.urgent[call]),
            bool(c.category_a[call]),
        )
        pick = self.policy.choose(req, cands)
        if pick is None:
            return None
        if vtype == VehicleType.ANY and not self.first_sent[call]:
            self.first_unit_choices += 1
            true_s = self.blue.many_to_one(cands.true, req.target, depart=req.hour)
            self.first_unit_nearest += bool(true_s[pick] <= true_s.min())
        v = int(vehicles[pick])
        if st.busy[v] or not st.on_shift[v]:
            msg = f"policy chose vehicle {f.vehicle_id[v]}, which is not idle"
            raise SimulationError(msg)
        at_station = bool(cands.at_station[pick])
        self.dispatch(
            v,
            call,
            t,
            self.station_pt[v] if at_station else cands.true[pick],
            at_station=at_station,
            decided_by=DecidedBy.POLICY,
        )
        return self.vtype_of[v]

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
        est = router.one_to_one(src, dst, depart=hour)
        error = self.cycle.travel_error
        if error is not None and router is self.blue and np.isfinite(est):
            # one draw from the real journeys' spread around the engine's time (the winner's curse can appear)
            level = self.rng.random()
            return max(float(np.interp(level, error.levels, error.travel_quantiles(np.array([est]))[0])), 1.0)
        return self.noisy(est)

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
        c, st, cyc = self.calls, self.state, self.cycle
        hour = self.hour(t)
        router = self.blue if c.urgent[call] else self.civilian
        target = self.call_pt(call)
        mobilise = _lognormal(
            self.rng, cyc.mobilise_station_s if at_station else cyc.mobilise_road_s, cyc.mobilise_sigma
        )
        drive = self.travel_s(router, start, target, hour)
        self.driving_s += drive - max(st.t1[v] - t, 0.0)  # sent on from its way home: the rest is not driven
        book_relocation(self, t)
        arrival = t + mobilise + drive
        is_aeu = self.is_aeu[v]
        hospital = None
        if is_aeu and c.convey[call] and not self.conveyed[call]:
            self.conveyed[call] = True
            leave = arrival + c.scene_aeu_s[call]
            hospital, to_hospital = hospital_for(self, call, self.hour(leave))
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
        self.rows.append(
            Dispatched(
                call=call,
                vehicle=v,
                vtype=self.vtype_of[v],
                dispatch_s=t,
                dispatch_lat=float(start.lat[0]),
                dispatch_lon=float(start.lon[0]),
                arrival_s=arrival,
                clear_s=clear,
                clear_lat=float(clear_lat),
                clear_lon=float(clear_lon),
                conveyed=hospital is not None,
                hospital=-1 if hospital is None else hospital,
                first_responder=first,
                decided_by=int(decided_by),
                batch=batch,
                bid=bid,
                n_bids=bids,
            )
        )
        st.busy[v] = True
        st.from_lat[v], st.from_lon[v] = clear_lat, clear_lon
        st.t0[v] = st.t1[v] = clear  # at its clear location until it leaves (go_home sets the trip)
        self.job_call[v], self.job_depart[v], self.job_arrival[v] = call, t + mobilise, arrival
        self.job_from[v] = float(start.lat[0]), float(start.lon[0])
        self.job_seq[v] = self.push(clear, Event.CLEAR, v)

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
        self.drive_to(
            v,
            t,
            float(st.from_lat[v]),
            float(st.from_lon[v]),
            self.station_pt[v],
            trip=trip,
            home=True,
            relocated=False,
            dest=(float(st.station_lat[v]), float(st.station_lon[v])),
        )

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
        self.moves.append(Moved(v, t, t, lat, lon, lat, lon, relocated=False))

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
        self.moves.append(Moved(v, t, t + trip, lat, lon, to_lat, to_lon, relocated))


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
    reap: ReapRules | None = None,
) -> SimulationResult:
    """Run the fleet through the calls with ``policy`` choosing vehicles (module docstring for the model).

    ``progress`` is called with the number of calls handled since its last call (for a progress bar).
    ``choose_hospital(call, scene, hour)`` replaces the nearest-hospital rule (a conveyance auction, say).
    ``first_unit_any_type`` offers each Category A call's first unit from both vehicle types (the negative control's
    dispatcher, which sends the fastest idle vehicle whatever the plan); other calls keep their plan's. ``stack``
    sets the rules for waiting calls (default: no diversion, no welfare callbacks, any reach). ``batch`` serves
    waiting ambulance requests by decision epochs instead (:mod:`core.dispatch.batch`). ``relocation`` says where
    idle ambulances wait (:mod:`core.dispatch.relocation`; default: their stations); move-up needs ``demand``, the
    Category A demand surface. ``reap`` is the escalation plan (:mod:`core.dispatch.reap`; default: none).
    Deterministic for a given ``rng`` state and inputs.
    """
    sim = _Simulation(
        engine,
        calls,
        fleet,
        hospitals,
        policy,
        cycle,
        epoch,
        rng,
        progress,
        choose_hospital,
        first_unit_any_type=first_unit_any_type,
        stack=stack,
        batch=batch,
        relocation=relocation,
        demand=demand,
        reap=reap,
    )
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
