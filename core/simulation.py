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
  are); the policy picks one or none. An AEU request that cannot be met waits in a queue until an AEU clears or
  starts its shift, which then takes the most urgent, longest-waiting call within 15 km (or the nearest waiting
  call); an FRU request that cannot be met is dropped, or turned into an AEU request if the plan has no AEU.
- A dispatched vehicle mobilises (longer from a station than on the road), drives (the blue-light engine for
  urgent calls, civilian otherwise, times multiplied by lognormal noise so that "observed" times differ from any
  estimate), spends its scene time, and an AEU that conveys drives to a hospital (the nearest, or the second
  nearest with a set probability) and hands over. Then it is clear: it takes the next queued job of its type, or
  drives back to its station at civilian speed. Vehicles are not diverted once dispatched.
- Idle vehicles on the way back are at the straight-line interpolation between where they cleared and their
  station, on the road nearest to it (:func:`progress_home`). What the CAD shows (``reported`` positions) lags
  ``avl_lag_s`` behind. Every such move is recorded (``SimulationResult.moves``): the ground truth of where idle
  vehicles were, which the study's method has to estimate.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.coords import haversine_m
from core.errors import ConfigError, SimulationError
from core.network import Snapped
from core.profiles import LONDON_TZ
from core.routing import Router, RoutingEngine

__all__ = [
    "AEU",
    "ANY",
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

HOSPITAL_SHORTLIST = 4
"""Hospitals routed to when choosing where to convey: the nearest by straight line (the fastest is among them)."""

QUEUE_REACH_M = 15_000.0
"""A freed ambulance takes the most urgent waiting call within this distance (else the nearest waiting one)."""

_SHIFT_START, _CLEAR, _CALL, _SHIFT_END = 0, 1, 2, 3
"""Event kinds, in the order they are handled at equal times (freed vehicles before new calls)."""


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

    def __len__(self) -> int:
        return len(self.vtype)


@dataclass(frozen=True, eq=False)
class Hospitals:
    """Where conveyed patients go."""

    hospital_id: Sequence[str]
    lat: FloatArray
    lon: FloatArray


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


class DispatchPolicy(Protocol):
    """Chooses which of the candidates to send: the dispatcher model, an auction, a baseline."""

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """Position in ``candidates`` of the vehicle to send, or None to send none (the request waits)."""
        ...


@dataclass(frozen=True)
class SimulationResult:
    """One row per vehicle sent (the responses table before ids are joined in) and what was left undone."""

    responses: pd.DataFrame
    unserved_calls: int
    """Calls still waiting for an AEU when the simulation ended."""
    moves: pd.DataFrame
    """Every idle vehicle's way home: ``vehicle, start_s, end_s, from_lat, from_lon`` (from there at ``start_s``,
    straight towards its station, there at ``end_s`` and waiting; a shift start is a move of zero length from the
    station). Before its first move a vehicle is at its station."""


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
    frac = np.clip((t - t0) / np.maximum(t1 - t0, 1e-9), 0.0, 1.0)
    lat = from_lat + frac * (station_lat - from_lat)
    lon = from_lon + frac * (station_lon - from_lon)
    return lat, lon, frac >= 1.0


class _State:
    """Mutable vehicle state as arrays, so candidate search is vectorised over the fleet."""

    def __init__(self, fleet: Fleet) -> None:
        n = len(fleet)
        self.on_shift = np.zeros(n, dtype=bool)
        self.busy = np.zeros(n, dtype=bool)
        self.off_after_job = np.zeros(n, dtype=bool)
        self.from_lat = fleet.station_lat.copy()
        self.from_lon = fleet.station_lon.copy()
        self.t0 = np.zeros(n)
        self.t1 = np.zeros(n)
        """Moving from (from_lat, from_lon) at t0 to the station at t1; at the station from t1 on."""
        self.station_lat = fleet.station_lat
        self.station_lon = fleet.station_lon

    def positions(self, idx: IntArray, t: float) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Where vehicles ``idx`` are at ``t`` (straight-line progress home), and whether at their station."""
        return progress_home(self.from_lat[idx], self.from_lon[idx], self.station_lat[idx], self.station_lon[idx],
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
    ) -> None:
        self.engine, self.calls, self.fleet, self.hospitals = engine, calls, fleet, hospitals
        self.first_unit_any_type = first_unit_any_type
        self.policy, self.cycle, self.rng, self.progress = policy, cycle, rng, progress
        self.choose_hospital = choose_hospital
        self.blue: Router = engine.router("blue-light")
        self.civilian: Router = engine.router("civilian")
        self.state = _State(fleet)
        self.call_pts = engine.snap(calls.lat, calls.lon)
        self.station_pts = engine.snap(fleet.station_lat, fleet.station_lon)
        self.hosp_pts = engine.snap(hospitals.lat, hospitals.lon)
        self.station_pt = [self.station_pts[v] for v in range(len(fleet))]
        self.hosp_pt = [self.hosp_pts[h] for h in range(len(hospitals.lat))]
        self._home_trip: dict[tuple[int, int, int], float] = {}
        """(hospital, station node, hour) -> civilian drive home: hospitals repeat, scenes do not."""
        horizon_s = float(max(calls.t_s.max(initial=0), fleet.shift_end_s.max(initial=0)))
        self._hour_of_week = self._hours(epoch, horizon_s)
        self.events: list[tuple[float, int, int, int]] = []
        self.seq = 0
        self.queue: list[tuple[int, float, int]] = []  # (priority, ready time, call): AEUs still wanted
        self.first_sent = np.zeros(len(calls), dtype=bool)
        self.conveyed = np.zeros(len(calls), dtype=bool)
        self.clear_pt: list[Snapped] = list(self.station_pt)
        """Where each vehicle last cleared (or its station), snapped: the start of its next trip."""
        self.clear_hospital = np.full(len(fleet), -1, dtype=np.int64)
        """The hospital each vehicle last cleared at, or -1."""
        self.rows: list[tuple[object, ...]] = []
        self.moves: list[tuple[int, float, float, float, float]] = []

    @staticmethod
    def _hours(epoch: pd.Timestamp, horizon_s: float) -> IntArray:
        """The London hour of week of every hour since the (hour-aligned) epoch, across clock changes."""
        if epoch != epoch.floor("h"):
            msg = f"the simulation epoch {epoch} must be on the hour"
            raise ConfigError(msg)
        hours = pd.date_range(epoch, periods=int(horizon_s // 3600) + 49, freq="h").tz_convert(LONDON_TZ)
        return np.asarray(hours.day_of_week * 24 + hours.hour, dtype=np.int64)

    def hour(self, t: float) -> int:
        """Hour of week, London time, at ``t`` seconds after the epoch."""
        return int(self._hour_of_week[int(t // 3600)])

    def push(self, t: float, kind: int, arg: int) -> None:
        self.seq += 1
        heapq.heappush(self.events, (t, kind, self.seq, arg))

    def run(self) -> SimulationResult:
        f = self.fleet
        for s in range(len(f.shift_start_s)):
            self.push(float(f.shift_start_s[s]), _SHIFT_START, int(f.shift_vehicle[s]))
            self.push(float(f.shift_end_s[s]), _SHIFT_END, int(f.shift_vehicle[s]))
        c = self.calls
        for i in range(len(c)):
            self.push(float(c.t_s[i] + c.ready_s[i]), _CALL, i)
        done = 0
        while self.events:
            t, kind, _, arg = heapq.heappop(self.events)
            if kind == _CALL:
                self.on_call(arg, t)
                done += 1
                if self.progress is not None and done % 1000 == 0:
                    self.progress(1000)
            elif kind == _CLEAR:
                self.on_clear(arg, t)
            elif kind == _SHIFT_START:
                self.on_shift_start(arg, t)
            else:
                self.on_shift_end(arg)
        if self.progress is not None:
            self.progress(done % 1000)
        moves = pd.DataFrame(self.moves, columns=["vehicle", "start_s", "end_s", "from_lat", "from_lon"])
        return SimulationResult(responses=self.frame(), unserved_calls=len(self.queue), moves=moves)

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
        for _ in range(aeu_wanted):
            if self.request(call, t, AEU) is None:
                self.queue.append((int(c.priority[call]), t, call))

    def on_clear(self, v: int, t: float) -> None:
        st = self.state
        st.busy[v] = False
        if st.off_after_job[v]:
            st.off_after_job[v] = False
            st.on_shift[v] = False
            return
        if self.fleet.vtype[v] == AEU and self.queue:
            call = self.next_queued(st.from_lat[v], st.from_lon[v])
            self.dispatch(v, call, t, self.clear_pt[v], at_station=False)
            return
        self.go_home(v, t)

    def on_shift_start(self, v: int, t: float) -> None:
        st = self.state
        st.on_shift[v] = True
        st.off_after_job[v] = False
        if st.busy[v]:
            return
        st.from_lat[v], st.from_lon[v] = st.station_lat[v], st.station_lon[v]
        st.t0[v] = st.t1[v] = t
        self.moves.append((v, t, t, float(st.station_lat[v]), float(st.station_lon[v])))
        if self.fleet.vtype[v] == AEU and self.queue:
            call = self.next_queued(st.station_lat[v], st.station_lon[v])
            self.dispatch(v, call, t, self.station_pt[v], at_station=True)

    def on_shift_end(self, v: int) -> None:
        st = self.state
        if st.busy[v]:
            st.off_after_job[v] = True
        else:
            st.on_shift[v] = False

    def next_queued(self, lat: float, lon: float) -> int:
        """Take a freed AEU's next job off the queue.

        The most urgent, longest-waiting call within :data:`QUEUE_REACH_M`, or the nearest queued call if none is
        that close.
        """
        c = self.calls
        calls = np.array([q[2] for q in self.queue])
        d = haversine_m(lat, lon, c.lat[calls], c.lon[calls])
        near = np.flatnonzero(d <= QUEUE_REACH_M)
        if near.size:
            pick = int(near[min(range(near.size), key=lambda j: self.queue[near[j]][:2])])
        else:
            pick = int(np.argmin(d))
        return self.queue.pop(pick)[2]

    # --- dispatch -------------------------------------------------------------------------------------------
    def request(self, call: int, t: float, vtype: int) -> int | None:
        """Offer the nearest idle vehicles of ``vtype`` to the policy; dispatch its choice; the type sent, or None."""
        st, f, c = self.state, self.fleet, self.calls
        idle = np.flatnonzero(st.on_shift & ~st.busy & ((f.vtype == vtype) | (vtype == ANY)))
        if idle.size == 0:
            return None
        lat, lon, home = st.positions(idle, t)
        dy = lat - c.lat[call]
        dx = (lon - c.lon[call]) * np.cos(np.radians(c.lat[call]))
        d2 = dx * dx + dy * dy
        k = min(self.cycle.candidates_k, idle.size)
        near = np.argpartition(d2, k - 1)[:k] if idle.size > k else np.arange(idle.size)
        near = near[np.argsort(d2[near], kind="stable")]
        vehicles = idle[near]
        rep_lat, rep_lon, rep_home = st.positions(vehicles, t - self.cycle.avl_lag_s)
        cands = Candidates(
            vehicle=vehicles,
            vtype=f.vtype[vehicles],
            true=self.located(vehicles, lat[near], lon[near], home[near]),
            reported=self.located(vehicles, rep_lat, rep_lon, rep_home),
            home_ccg_idx=f.home_ccg_idx[vehicles],
            at_station=home[near],
        )
        req = Request(
            call, t, self.hour(t), vtype, self.call_pts[call], int(c.ccg_idx[call]), bool(c.urgent[call])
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
            v, call, t, self.station_pt[v] if at_station else cands.true[pick], at_station=at_station
        )
        return int(f.vtype[v])

    def located(self, vehicles: IntArray, lat: FloatArray, lon: FloatArray, at_station: BoolArray) -> Snapped:
        """Vehicles' positions on the road network, with no off-road leg.

        At a station: the station's own snapped point. On the move: the road node nearest the straight-line
        position home (which may cross parks, rivers or the boundary, while a vehicle is on a road).
        """
        sp = self.station_pts
        idx, snap = sp.node_idx[vehicles].copy(), sp.snap_m[vehicles].copy()
        out_lat, out_lon = sp.lat[vehicles].copy(), sp.lon[vehicles].copy()
        moving = np.flatnonzero(~at_station)
        if moving.size:
            road = self.engine.net.on_road(lat[moving], lon[moving])
            idx[moving], out_lat[moving], out_lon[moving] = road.node_idx, road.lat, road.lon
            snap[moving] = 0.0
        return Snapped(out_lat, out_lon, idx, snap)

    def travel_s(self, router: Router, src: Snapped, dst: Snapped, hour: int) -> float:
        est = float(router.many_to_one(src, dst, depart=hour)[0])
        sigma = self.cycle.travel_sigma
        return est * float(np.exp(sigma * self.rng.standard_normal() - sigma * sigma / 2))

    def dispatch(self, v: int, call: int, t: float, start: Snapped, *, at_station: bool) -> None:
        """Send vehicle ``v`` from ``start`` (where it really is) and book its whole job until clear."""
        c, f, st, cyc = self.calls, self.fleet, self.state, self.cycle
        hour = self.hour(t)
        router = self.blue if c.urgent[call] else self.civilian
        target = self.call_pts[call]
        mobilise = _lognormal(
            self.rng, cyc.mobilise_station_s if at_station else cyc.mobilise_road_s, cyc.mobilise_sigma
        )
        arrival = t + mobilise + self.travel_s(router, start, target, hour)
        is_aeu = f.vtype[v] == AEU
        hospital = None
        if is_aeu and c.convey[call] and not self.conveyed[call]:
            self.conveyed[call] = True
            leave = arrival + c.scene_aeu_s[call]
            hospital = self.hospital_for(call, self.hour(leave))
            at_hospital = leave + self.travel_s(self.blue, target, self.hosp_pt[hospital], self.hour(leave))
            clear = at_hospital + c.handover_s[call]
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
        self.rows.append((
            call, v, int(f.vtype[v]), t, float(start.lat[0]), float(start.lon[0]), arrival, clear, float(clear_lat),
            float(clear_lon),
            hospital is not None, -1 if hospital is None else hospital, first,
        ))  # fmt: skip
        st.busy[v] = True
        st.from_lat[v], st.from_lon[v] = clear_lat, clear_lon
        st.t0[v] = st.t1[v] = clear  # at its clear location until it leaves (go_home sets the trip)
        self.push(clear, _CLEAR, v)

    def hospital_for(self, call: int, hour: int) -> int:
        """The nearest hospital by blue-light time, or the second nearest as drawn for the call.

        Only the :data:`HOSPITAL_SHORTLIST` nearest by straight line are routed to.
        """
        if self.choose_hospital is not None:
            return self.choose_hospital(call, self.call_pts[call], hour)
        c, h = self.calls, self.hospitals
        crow = haversine_m(c.lat[call], c.lon[call], h.lat, h.lon)
        short = np.argsort(crow)[:HOSPITAL_SHORTLIST]
        times = self.blue.one_to_many(self.call_pts[call], self.hosp_pts[short], depart=hour)
        order = short[np.argsort(times)]
        return int(order[1] if c.second_hospital[call] and len(order) > 1 else order[0])

    def go_home(self, v: int, t: float) -> None:
        st = self.state
        hour = self.hour(t)
        hospital = int(self.clear_hospital[v])
        key = (hospital, int(self.station_pts.node_idx[v]), hour)
        trip = self._home_trip.get(key) if hospital >= 0 else None
        if trip is None:
            trip = float(self.civilian.many_to_one(self.clear_pt[v], self.station_pt[v], depart=hour)[0])
            if hospital >= 0:
                self._home_trip[key] = trip
        st.t0[v], st.t1[v] = t, t + trip
        self.moves.append((v, t, t + trip, float(st.from_lat[v]), float(st.from_lon[v])))

    def frame(self) -> pd.DataFrame:
        cols = [
            "call", "vehicle", "vtype", "dispatch_s", "dispatch_lat", "dispatch_lon", "arrival_s", "clear_s",
            "clear_lat", "clear_lon", "conveyed", "hospital", "first_responder",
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
) -> SimulationResult:
    """Run the fleet through the calls with ``policy`` choosing vehicles (module docstring for the model).

    ``progress`` is called with the number of calls handled since its last call (for a progress bar).
    ``choose_hospital(call, scene, hour)`` replaces the nearest-hospital rule (a conveyance auction, say).
    ``first_unit_any_type`` offers each call's first unit from both vehicle types (the negative control's
    dispatcher, which sends the fastest idle vehicle whatever the plan). Deterministic for a given ``rng`` state and
    inputs.
    """
    sim = _Simulation(engine, calls, fleet, hospitals, policy, cycle, epoch, rng, progress, choose_hospital,
                      first_unit_any_type=first_unit_any_type)  # fmt: skip
    result = sim.run()
    logger.info(
        "simulated %d calls: %d responses, %d unserved",
        len(calls),
        len(result.responses),
        result.unserved_calls,
    )
    return result
