"""Evaluating one call: the historical vehicle beside the auction's winner.

The study's way (``estimator="study"``, ``neighbourhood="study"``): for a call, the idle vehicles within the
neighbourhood (20 km² by default) at the call time, with positions estimated as in :mod:`core.study.idle`, bid
(:mod:`core.dispatch.bids`) and the mechanism allocates the call. The historical vehicle (the first one dispatched)
is timed with the same routing engine from its recorded dispatch location and time to the incident; the winner from
its estimated position at the call time. Both are *simulated* travel times, as in the study, so the two engines can
be compared on equal terms.

That way charges the historical side with the wrong vehicle and times the two sides at different moments
(``docs/method/estimator.md``). The corrected estimator (``estimator="corrected"``):

- the historical vehicle is the first allocation's first arrival (:func:`core.records.incidents.first_arrived`),
  the response that stopped the clock;
- the auction is held when it was sent, so both sides see the same fleet, and the first allocation's vehicles bid
  in it from where the record says they were sent (:mod:`core.study.allocation`).

``neighbourhood="london"``: the candidates are the idle vehicles with evidence of staffing (:mod:`core.study.idle`,
``staffed``) anywhere in London that could beat the historical vehicle: no farther, as the crow flies, than the
engine's top speed times its time. The historical vehicle is then always a candidate, and no call is dropped for
want of a bidder. The bound is on travel time: with the study's weights (travel time alone) no vehicle it leaves
out could have won; with other factors weighted, one slower but with a lower bid could, and is left out.

On synthetic data the evaluator can also be given the simulation's truth
(:class:`~core.simulation.true_positions.TruePositions`): the winner is then also timed from where it really
was (the *oracle* timing, SYNTHETIC only), and the distance between its estimated and its true position is
recorded. The winner is still chosen from the estimates, as the method must; the difference between the two
timings is the estimation bias.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.clock import hours_of_week
from core.coords import haversine_m
from core.dispatch import (
    LOWEST_BID_WINS,
    BidContext,
    Bidders,
    BidTable,
    CallInfo,
    check_weights,
    lowest_bids,
    read_weights,
)
from core.dispatch.auction import bid_and_allocate
from core.dispatch.coverage import DemandSurface
from core.errors import ConfigError, UnknownIncidentError
from core.records.categories import target_of
from core.records.incidents import Dataset, as_text, epoch_ns, first_arrived, first_row_of, first_sent
from core.routing.engine import Departure, NetworkRouter, RoutingEngine
from core.routing.network import Snapped
from core.simulation.true_positions import TruePositions
from core.study.allocation import Allocated, FirstAllocation
from core.study.calls import CallEvaluation, calls_frame, calls_table
from core.study.idle import (
    DEFAULT_AREA_KM2,
    DEFAULT_IDLE_MODEL,
    IdleFleet,
    IdleMatches,
    IdlePositions,
    shift_began,
    shift_bounds,
)

__all__ = ["ESTIMATORS", "LONDON_M", "NEIGHBOURHOODS", "ROWS_AT_ONCE", "CallEvaluator", "check_estimator"]

ESTIMATORS = ("corrected", "study")
"""Who the historical side is and when the auction is held (module docstring); ``study`` reproduces the study."""
NEIGHBOURHOODS = ("london", "study")
"""Who bids: ``london``, staffed vehicles anywhere that could win; ``study``, idle vehicles within 20 km²."""
_BOUND_SLACK = (1.02, 50.0)
"""The bound's safety margin (factor, metres): lengths and times are rounded, and a station off the road is
measured from its node."""


def check_estimator(estimator: str, neighbourhood: str) -> None:
    """Refuse an estimator or a neighbourhood that is not one of :data:`ESTIMATORS`, :data:`NEIGHBOURHOODS`.

    Raises
    ------
    ConfigError
        Naming the option and the values it takes.
    """
    for name, value, known in (
        ("estimator", estimator, ESTIMATORS),
        ("neighbourhood", neighbourhood, NEIGHBOURHOODS),
    ):
        if value not in known:
            msg = f"{name} {value!r} is not one of {', '.join(known)}"
            raise ConfigError(msg)


ROWS_AT_ONCE = 20_000
"""Calls whose rows :meth:`CallEvaluator.evaluate_many` gathers before making them a table."""
LONDON_M = 90_000.0
"""Farther than any two points of Greater London are apart (the bound where the historical time is infinite)."""
_WORKLOAD_WINDOW = pd.Timedelta(hours=12)
"""A vehicle's shift when the vehicles table gives none: its workload counts the jobs of the last 12 hours."""


@dataclass(frozen=True)
class _Batch:
    """A batch of calls before its auctions (:meth:`CallEvaluator._gather`)."""

    incident_ids: list[str]
    k: npt.NDArray[np.int64]
    """The calls' rows of the incidents table."""
    times: pd.api.extensions.ExtensionArray
    """The call times."""
    when: pd.api.extensions.ExtensionArray
    """When each auction is held: the call time, or (corrected) the historical vehicle's dispatch."""
    hours: npt.NDArray[np.int64]
    """The hour of week of ``when``: the router's band."""
    targets: Snapped
    idle: IdleMatches
    first: npt.NDArray[np.int64]
    """Each call's historical vehicle's row of :attr:`CallEvaluator.first` (-1: none)."""
    position: Snapped
    """The bidders on the road, in the order of ``idle``."""
    sources: Snapped
    """The sweeps' sources: each call's bidders, then its historical vehicle where it shares their sweep."""
    sweep_ptr: npt.NDArray[np.int64]
    """Call ``c``'s sweep sources are ``sources[sweep_ptr[c]:sweep_ptr[c + 1]]``."""
    at: npt.NDArray[np.int64]
    """Where each bidder is among ``sources``."""
    hist_at: npt.NDArray[np.int64]
    """Where the historical vehicle is among ``sources``, for the calls ``with_hist``."""
    with_hist: npt.NDArray[np.bool_]
    hist_travel: npt.NDArray[np.float64] | None = None
    """Each call's historical vehicle's time, where it was timed before the sweeps (the London neighbourhood)."""


@dataclass(frozen=True)
class _Picks:
    """The study's auctions of a batch (:meth:`CallEvaluator._study_auctions`), a value per call."""

    pick: npt.NDArray[np.int64]
    """The winner's index among the call's bidders (-1: none)."""
    winner: npt.NDArray[np.int64]
    """Its row of the idle fleet (-1: none)."""
    winner_travel_s: npt.NDArray[np.float64]
    historical_travel_s: npt.NDArray[np.float64]
    historical_bidder: npt.NDArray[np.int64]
    """Where the historical vehicle is among the call's bidders (-1: not there)."""


class _Labels:
    """A column of few distinct strings (categories, CCGs, vehicles) kept as codes.

    A year's calls hold a million, and a Python string each would cost 60 bytes; ``labels[k]`` is the string, or
    None where the column has none.
    """

    def __init__(self, column: pd.Series | npt.NDArray[np.object_]) -> None:
        codes, uniques = pd.factorize(column, use_na_sentinel=True)
        self._codes = codes.astype(np.int32)
        self._labels: list[str | None] = [*(str(u) for u in uniques), None]  # code -1: the last, None
        self._label_array = np.array(self._labels, dtype=object)

    def __getitem__(self, k: int) -> str | None:
        return self._labels[int(self._codes[k])]

    def take(self, k: npt.NDArray[np.int64]) -> list[str | None]:
        """The labels of rows ``k``."""
        return cast(list[str | None], self._label_array[self._codes[k]].tolist())

    def rows_in(self, among: list[str]) -> npt.NDArray[np.int64]:
        """Each value's first row in ``among`` (-1: none or missing), one lookup per distinct value."""
        return first_row_of(self._label_array, among)[self._codes]


class CallEvaluator:
    """Evaluates calls of one data set with one engine, mechanism and set of weights; keeps the idle fleet warm."""

    def __init__(
        self,
        ds: Dataset,
        engine: RoutingEngine,
        *,
        profile: str = "blue-light",
        mechanism: str = "ssi",
        weights: dict[str, float] | None = None,
        area_km2: float = DEFAULT_AREA_KM2,
        box_km: float | None = None,
        idle: IdleFleet | None = None,
        idle_model: str = DEFAULT_IDLE_MODEL,
        truth: TruePositions | None = None,
        coverage: bool | None = None,
        estimator: str = "study",
        neighbourhood: str = "study",
    ) -> None:
        """Set up the evaluation; the options below change what is evaluated.

        ``estimator`` and ``neighbourhood``: one of :data:`ESTIMATORS` and of :data:`NEIGHBOURHOODS` (module
        docstring). The defaults reproduce the study.

        ``box_km``: the neighbourhood as a square of that side instead of the ``area_km2`` circle
        (:meth:`core.study.idle.IdleFleet.at`); ``idle`` shares an idle fleet (its own model then); ``truth``
        adds the oracle timing (module docstring). ``coverage``: whether bids get the live coverage factor
        (:mod:`core.dispatch.coverage`: a demand surface from the days before the call, and every idle vehicle
        in London, about 1.3 ms a call); None, the default, computes it when its weight is positive.

        Raises
        ------
        ConfigError
            For an unknown estimator or neighbourhood.
        DataError
            For a data set without what they need (arrival times; the vehicles' shifts), naming the field.
        """
        check_estimator(estimator, neighbourhood)
        self.estimator, self.neighbourhood = estimator, neighbourhood
        self.ds, self.engine, self.mechanism, self.area_km2 = ds, engine, mechanism, area_km2
        self.box_km, self.truth = box_km, truth
        self.router = engine.router(profile)
        self.weights = check_weights(weights if weights is not None else read_weights("study"), "bid weights")
        self._weighed = frozenset(n for n, w in self.weights.items() if w > 0)
        """The factors whose weight is positive: the only ones that can change a pick."""
        self._travel_weight = (
            self.weights["travel_time"]
            if self._weighed == {"travel_time"} and mechanism in LOWEST_BID_WINS
            else None
        )
        """Where travel time alone weighs and the lowest bid wins (the study's auction), its weight: a call's bids
        are then its bidders' travel times times it (:func:`core.dispatch.bids.compute_bids` adds the other factors'
        zeros), and its pick :func:`core.dispatch.mechanisms.lowest_bid`, so a batch needs neither tables nor rounds."""
        live = coverage if coverage is not None else self.weights.get("coverage_loss", 0.0) > 0
        self.demand = DemandSurface.of(ds) if live else None
        """The demand surface for live coverage, or None (coverage_loss is then 0)."""
        self._plain_context = BidContext(router=self.router)
        self.idle = idle or IdleFleet(ds, engine, model=idle_model, staffed=neighbourhood == "london")
        self._top_speed_mps = self.router.profile.top_speed_kph(engine.net) / 3.6
        """No vehicle moves faster (:meth:`core.routing.profiles.NetworkProfile.top_speed_kph`): the London bound."""
        inc = ds.incidents
        incident_ids = as_text(inc["incident_id"])
        self._target_rows = pd.Index(incident_ids, dtype=object)
        """Incident id -> row, of Python strings: an Arrow-string index converts itself on every lookup."""
        t_lat, t_lon = inc["lat"].to_numpy(float), inc["lon"].to_numpy(float)
        t_dist, t_node = engine.net.nearest_nodes(t_lat, t_lon)
        self._targets = Snapped(t_lat, t_lon, t_node, t_dist)
        """Every call's point snapped at once (one KD-tree query, not one a call); :meth:`_target` checks the limit."""
        self._call_time = inc["call_time"].array  # its own unit and zone, as the table has them
        self._call_hour = hours_of_week(self._call_time)
        """Each call's hour of week (:func:`core.clock.hour_of_week`), the router's band."""
        self._call_category = _Labels(as_text(inc["category"]))
        self._call_ccg = _Labels(inc["ccg"])
        needed = [
            "incident_id",
            "vehicle_id",
            "dispatch_time",
            "arrival_time",
            "dispatch_lat",
            "dispatch_lon",
            "conveyed",
            "first_responder",
        ]
        r = ds.responses[[c for c in needed if c in ds.responses]].sort_values("dispatch_time", kind="stable")
        r = r.reset_index(drop=True)  # labels are positions: first_sent's rows are then positions in r
        kept = ["incident_id", "vehicle_id", "dispatch_time", "arrival_time", "dispatch_lat", "dispatch_lon"]
        # every response's incident row, once: the rest is arithmetic on rows, not lookups of id strings
        incident_of = first_row_of(as_text(r["incident_id"]), incident_ids)
        codes = incident_of.copy()  # grouped by incident; one not in the table (unvalidated data) by its id
        unknown = codes < 0
        if unknown.any():
            codes[unknown] = len(inc) + pd.factorize(r["incident_id"][unknown], use_na_sentinel=False)[0]
        first = first_arrived(r, codes) if estimator == "corrected" else first_sent(r, codes)
        self.first = first[kept].set_index("incident_id")
        """Each call's historical vehicle, where and when it was sent and when it arrived
        (:func:`~core.records.incidents.first_sent`, or the corrected estimator's
        :func:`~core.records.incidents.first_arrived`)."""
        f = self.first
        first_incident = incident_of[first.index.to_numpy()]
        self._first_of = np.full(len(inc) + 1, -1, dtype=np.int64)
        """Incident row -> its historical vehicle's row of :attr:`first`, -1 where none was sent (the last: spare)."""
        self._first_of[first_incident] = np.arange(len(first_incident))
        # the spare, where a response to an incident not in the table (only in an unvalidated data set) wrote
        self._first_of[-1] = -1
        self._first_vehicle = _Labels(as_text(f["vehicle_id"]))
        fleet = self.idle.vehicle_id
        self._fleet_id_row = first_row_of(fleet, fleet)
        """Idle fleet row -> the first row with its vehicle id: rows compared as ids (a repeated id is one vehicle)."""
        self._first_fleet_row = np.r_[self._first_vehicle.rows_in(fleet), -1]
        """Each historical vehicle's first row of the idle fleet (-1: not in the vehicles table, never a bidder; the
        last, a spare for a call with none, row -1 of :attr:`first`)."""
        self._first_start = engine.net.on_road(
            f["dispatch_lat"].to_numpy(float), f["dispatch_lon"].to_numpy(float)
        )
        self._first_time = f["dispatch_time"].array
        self._first_hour = hours_of_week(f["dispatch_time"])
        """The hour of week of each historical dispatch (:func:`core.clock.hour_of_week`), the router's band."""
        self._first_observed = (f["arrival_time"] - f["dispatch_time"]).dt.total_seconds().to_numpy(float)
        stations = ds.stations.set_index("station_id")["ccg"]
        vehicles = ds.vehicles.set_index("vehicle_id")
        self.home_ccg = vehicles["home_station_id"].map(stations).to_dict()
        self.vehicle_type: dict[str, str] = {str(k): str(v) for k, v in vehicles["vehicle_type"].items()}
        shifts = vehicles["shift"] if "shift" in vehicles else pd.Series(dtype=object)
        self.shift_start = {str(k): b[0] for k, s in shifts.items() if (b := shift_bounds(s)) is not None}
        """Vehicle -> the local hour its daily shift starts, where the vehicles table says."""
        codes, vehicles_sent = pd.factorize(as_text(r["vehicle_id"]))
        order = np.argsort(codes, kind="stable")  # stable: each vehicle's in dispatch order
        times, cut = (
            epoch_ns(r["dispatch_time"])[order],
            np.searchsorted(codes[order], np.arange(len(vehicles_sent) + 1)),
        )
        self.dispatches = {str(v): times[cut[k] : cut[k + 1]] for k, v in enumerate(vehicles_sent)}
        """Each vehicle's dispatch times (ns since the epoch, sorted), for its workload."""
        self.allocation = (
            FirstAllocation(r, incident_of, len(inc), fleet) if estimator == "corrected" else None
        )
        """Each incident's first allocation, bidding where it was sent from (the corrected estimator)."""
        conveyed_at = np.zeros(len(inc) + 1, dtype=bool)
        conveyed_at[incident_of[r["conveyed"].astype(bool).to_numpy()]] = True
        conveyed = conveyed_at[first_incident]
        category = inc["category"].to_numpy(object)[first_incident]
        self.convey_p = {str(c): float(p) for c, p in pd.Series(conveyed).groupby(category).mean().items()}
        """Category -> the share of its attended incidents whose patient was conveyed."""

    def jobs_done(self, vehicle: str, t: pd.Timestamp) -> int:
        """Jobs ``vehicle`` was sent to on its shift before ``t`` (the last 12 h where no shift is known)."""
        times = self.dispatches.get(vehicle)
        if times is None:
            return 0
        start = self.shift_start.get(vehicle)
        since = t - _WORKLOAD_WINDOW if start is None else shift_began(start, t)
        return int(np.searchsorted(times, t.value) - np.searchsorted(times, since.value))

    def _context(self, when: pd.Timestamp, bidders: IdlePositions) -> BidContext:
        """What the factors consult: the router, and with live coverage the hour's demand and London's idle fleet."""
        if self.demand is None:
            return self._plain_context
        everyone = self.idle.everywhere(when)
        bidding = set(bidders.vehicle_id)
        other = np.array([v not in bidding for v in everyone.vehicle_id], dtype=bool)
        return BidContext(
            router=self.router,
            coverage=self.demand.snapshot_at(when),
            other_idle_lat=everyone.lat[other],
            other_idle_lon=everyone.lon[other],
        )

    def call(self, incident_id: str) -> tuple[pd.Timestamp, float, float, str, str | None]:
        """The call's time, place, category and CCG (None outside the CCGs).

        Raises
        ------
        KeyError
            For an incident that is not in the data set.
        """
        k = cast(int, self._target_rows.get_loc(incident_id))  # ids are unique
        when = self._call_time[k]
        return (
            when,
            float(self._targets.lat[k]),
            float(self._targets.lon[k]),
            cast(str, self._call_category[k]),
            self._call_ccg[k],
        )

    def _rows(self, incident_ids: list[str]) -> npt.NDArray[np.int64]:
        """The calls' rows of the incidents table.

        Raises
        ------
        UnknownIncidentError
            Naming the first incident that is not in the data set (a KeyError).
        OutsideNetworkError
            For a call farther from the roads than the engine's limit (as
            :meth:`core.routing.engine.RoutingEngine.snap`).
        """
        k = self._target_rows.get_indexer(pd.Index(incident_ids))
        if (k < 0).any():
            raise UnknownIncidentError(incident_ids[int(np.flatnonzero(k < 0)[0])])
        far = np.flatnonzero(~(self._targets.snap_m[k] <= self.engine.max_snap_m))
        if len(far):
            self.engine.snap(self._targets.lat[k[far]], self._targets.lon[k[far]])
        return np.asarray(k, dtype=np.int64)

    def evaluate(self, incident_id: str) -> CallEvaluation:
        """Evaluate one call (module docstring), with every factor of its bids (the breakdown a reviewer reads)."""
        return self.evaluate_batch([incident_id], breakdown=True)[0]

    def _gather(self, incident_ids: list[str], fast: bool) -> _Batch:
        """The calls' rows, idle fleets (one query) and sweep sources (bidders snapped at once)."""
        k = self._rows(incident_ids)
        times, targets, first = self._call_time[k], self._targets[k], self._first_of[k]
        when, hours = times, self._call_hour[k]
        if self.estimator == "corrected":  # held when the historical vehicle was sent
            sent = first >= 0
            if sent.any():
                dispatched = pd.DatetimeIndex(self._first_time[np.maximum(first, 0)]).as_unit("ns")
                when = pd.DatetimeIndex(times).as_unit("ns").where(~sent, dispatched).array
                hours = np.where(sent, self._first_hour[np.maximum(first, 0)], hours)
        hist_travel = None
        if self.neighbourhood == "london":  # anyone who could beat the historical vehicle's time
            hist_travel = self._time_historical(first, targets)
            unsent = np.isnan(hist_travel)
            radius = np.where(unsent, LONDON_M, self.reach_m(hist_travel))
            idle = self.idle.at_many(when, targets.lat, targets.lon, radius_m=radius)
            if unsent.any():  # no historical time to bound by: the nearest candidate's, as live mode has it
                idle = idle.within(self._nearest_bound(idle, targets, hours, unsent, radius))
        else:
            idle = self.idle.at_many(
                when, targets.lat, targets.lon, area_km2=self.area_km2, box_km=self.box_km
            )
        if self.allocation is not None:
            idle = self._with_allocation(idle, self.allocation.of(k), targets)
        # with the study's auction, the historical vehicle is routed in its bidders' sweep where it departs in the
        # same speed band: a many-to-one query's times are each source's own shortest path, to the millisecond
        # (London-wide it was timed already, for the bound)
        router = self.router if fast and hist_travel is None else None
        band = router.band_of_hour if isinstance(router, NetworkRouter) else None
        with_hist = np.zeros(len(k), dtype=bool) if band is None else (first >= 0)
        if band is not None:
            with_hist[with_hist] = band[self._first_hour[first[with_hist]]] == band[hours[with_hist]]
        with_hist &= idle.ptr[1:] > idle.ptr[:-1]
        # the sweeps' sources: each call's bidders on the road, then its historical vehicle where it shares the sweep
        position = self.engine.net.on_road(idle.lat, idle.lon)
        hist_start = self._first_start[first[with_hist]]
        extra = np.r_[0, np.cumsum(with_hist)]
        at = np.arange(len(position)) + np.repeat(extra[:-1], np.diff(idle.ptr))
        hist_at = (idle.ptr[1:] + extra[:-1])[with_hist]
        sources = Snapped(
            *(
                np.empty(len(position) + len(hist_start), dtype=getattr(position, f).dtype)
                for f in ("lat", "lon", "node_idx", "snap_m")
            )
        )
        for f in ("lat", "lon", "node_idx", "snap_m"):
            getattr(sources, f)[at], getattr(sources, f)[hist_at] = (
                getattr(position, f),
                getattr(hist_start, f),
            )
        sweep_ptr = np.r_[idle.ptr[:-1] + extra[:-1], len(sources)].astype(np.int64)
        return _Batch(
            incident_ids=incident_ids,
            k=k,
            times=times,
            when=when,
            hours=hours,
            targets=targets,
            idle=idle,
            first=first,
            position=position,
            sources=sources,
            sweep_ptr=sweep_ptr,
            at=at,
            hist_at=hist_at,
            with_hist=with_hist,
            hist_travel=hist_travel,
        )

    def _nearest_bound(
        self,
        idle: IdleMatches,
        targets: Snapped,
        hours: npt.NDArray[np.int64],
        calls: npt.NDArray[np.bool_],
        radius: npt.NDArray[np.float64],
    ) -> npt.NDArray[np.float64]:
        """``radius``, but for ``calls`` the reach of their nearest candidate's time (:meth:`reach_m`)."""
        out = radius.copy()
        for c in np.flatnonzero(calls & (idle.ptr[1:] > idle.ptr[:-1])).tolist():
            a = int(idle.ptr[c])
            out[c] = self.reach_beyond(float(idle.lat[a]), float(idle.lon[a]), targets[c], int(hours[c]))
        return out

    def reach_beyond(self, lat: float, lon: float, target: Snapped, depart: Departure) -> float:
        """How far a vehicle can be and still beat one at (``lat``, ``lon``): :meth:`reach_m` of its time."""
        start = self.engine.net.on_road([lat], [lon])
        return float(self.reach_m(self.router.one_to_one(start, target, depart=depart)))

    def reach_m(self, travel_s: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """How far a vehicle can be (m, as the crow flies) and still beat ``travel_s``.

        The engine's top speed times it, plus 2% and 50 m (lengths and times are rounded, a station off the road
        is measured from its node), at most all of London.
        """
        t = np.asarray(travel_s, dtype=float)
        reach: npt.NDArray[np.float64] = np.minimum(
            t * self._top_speed_mps * _BOUND_SLACK[0] + _BOUND_SLACK[1], LONDON_M
        )
        return reach

    @staticmethod
    def _with_allocation(idle: IdleMatches, alloc: Allocated, targets: Snapped) -> IdleMatches:
        """The calls' candidates with their first allocations', where the record says they were sent from."""
        distance = haversine_m(targets.lat[alloc.call], targets.lon[alloc.call], alloc.lat, alloc.lon)
        return idle.joined(alloc.call, alloc.vehicle, alloc.lat, alloc.lon, distance)

    def _time_historical(
        self, first: npt.NDArray[np.int64], targets: Snapped, skip: npt.NDArray[np.bool_] | None = None
    ) -> npt.NDArray[np.float64]:
        """The historical vehicles ``first`` timed from where and when they were sent (NaN: none was), but ``skip``."""
        out = np.full(len(first), np.nan)
        todo = first >= 0 if skip is None else (first >= 0) & ~skip
        for c in np.flatnonzero(todo).tolist():
            f = int(first[c])
            out[c] = self.router.one_to_one(self._first_start[f], targets[c], depart=int(self._first_hour[f]))
        return out

    def _historical_travel(
        self, b: _Batch, travel: npt.NDArray[np.float64] | None = None
    ) -> npt.NDArray[np.float64]:
        """Each call's historical vehicle's time from where and when it was sent (NaN: none was).

        ``travel``: the batch's sweeps, which hold it where it shared its call's (:meth:`_gather`).
        """
        if b.hist_travel is not None:
            return b.hist_travel
        out = self._time_historical(b.first, b.targets, skip=b.with_hist)
        if travel is not None:
            out[b.with_hist] = travel[b.hist_at]
        return out

    def _historical_bidder(self, b: _Batch) -> npt.NDArray[np.int64]:
        """Where the historical vehicle is among each call's bidders (-1: not there).

        Found by fleet rows: a repeated id is one vehicle.
        """
        want = np.repeat(self._first_fleet_row[b.first], np.diff(b.idle.ptr))
        hit = self._fleet_id_row[b.idle.vehicle] == want
        return lowest_bids(
            np.where(hit, 0.0, np.inf), b.idle.ptr
        )  # the first hit of each call, as its lowest bid

    def _study_auctions(self, b: _Batch) -> _Picks:
        """The study's auction (travel time alone weighs, the lowest bid wins) for every call of a batch at once."""
        assert self._travel_weight is not None  # (only then)
        travel = self.router.many_to_one_each(b.sources, b.sweep_ptr, b.targets, b.hours)
        bidders = travel[b.at]
        pick = lowest_bids(bidders * self._travel_weight, b.idle.ptr)
        row = np.where(pick >= 0, b.idle.ptr[:-1] + pick, len(bidders))  # the last: a spare for no winner
        return _Picks(
            pick=pick,
            winner=np.r_[b.idle.vehicle, -1][row],
            winner_travel_s=np.r_[bidders, np.inf][row],
            historical_travel_s=self._historical_travel(b, travel),
            historical_bidder=self._historical_bidder(b),
        )

    def evaluate_batch(self, incident_ids: list[str], *, breakdown: bool = False) -> list[CallEvaluation]:
        """Evaluate calls together: their idle fleets in one query, their bidders snapped at once.

        The same evaluation as one call at a time, which would cost more in Python than in routing. Without
        ``breakdown`` the bids hold only the factors that weigh (the others are 0), which makes the same pick, and
        where travel time alone weighs all the batch's auctions are run at once (:meth:`_study_auctions`): there
        is no bid table (``bids`` is None) and, without the truth, no bidders' positions (``idle``).
        """
        fast = not breakdown and self._travel_weight is not None
        b = self._gather(incident_ids, fast)
        picks = self._study_auctions(b) if fast else None
        hist_travel = picks.historical_travel_s if picks is not None else self._historical_travel(b)
        hist_idx = picks.historical_bidder if picks is not None else self._historical_bidder(b)
        no_oracle = None if self.truth is None else (float("nan"), float("nan"))
        out = []
        for c, (iid, j, f) in enumerate(zip(incident_ids, b.k, b.first, strict=True)):
            category, ccg, target, when = (
                cast(str, self._call_category[j]),
                self._call_ccg[j],
                b.targets[c],
                b.when[c],
            )
            hist_vehicle = None if f < 0 else str(self._first_vehicle[f])
            hist_observed = float("nan") if f < 0 else float(self._first_observed[f])
            a, z = int(b.idle.ptr[c]), int(b.idle.ptr[c + 1])
            if a == z:
                out.append(
                    CallEvaluation(
                        iid,
                        b.times[c],
                        category,
                        ccg,
                        hist_vehicle,
                        float(hist_travel[c]),
                        hist_observed,
                        None,
                        float("inf"),
                        0,
                        None,
                        oracle=no_oracle,
                        auction_time=when,
                    )
                )
                continue
            bidders = None if fast and self.truth is None else b.idle.of(c)
            table: BidTable | None = None
            if picks is not None:
                pick = None if picks.pick[c] < 0 else int(picks.pick[c])
                winner_travel = float(picks.winner_travel_s[c])
            else:
                assert bidders is not None  # (built where not fast)
                table, pick = self.auction(
                    iid,
                    when,
                    target,
                    category,
                    ccg,
                    bidders,
                    historical=int(hist_idx[c]),
                    position=b.position[a:z],
                    breakdown=breakdown,
                    hour_of_week=int(b.hours[c]),
                )
                travel = table.values[:, table.factors.index("travel_time")]
                winner_travel = float("inf") if pick is None else float(travel[pick])
            winner = None if pick is None else int(b.idle.vehicle[a + pick])
            oracle = (
                no_oracle if pick is None or bidders is None else self._oracle(bidders, pick, target, when)
            )
            if oracle is not None and winner is not None and self._sent_first(int(b.k[c]), winner):
                oracle = (
                    winner_travel,
                    0.0,
                )  # it bid from where the record says it was sent: that is the truth
            out.append(
                CallEvaluation(
                    incident_id=iid,
                    call_time=b.times[c],
                    category=category,
                    ccg=ccg,
                    historical_vehicle=hist_vehicle,
                    historical_travel_s=float(hist_travel[c]),
                    historical_observed_s=hist_observed,
                    winner_vehicle=None if winner is None else self.idle.vehicle_id[winner],
                    winner_travel_s=winner_travel,
                    n_bidders=z - a,
                    bids=table,
                    idle=bidders,
                    historical_bidder=bool(hist_idx[c] >= 0),
                    historical_type=self.vehicle_type.get(hist_vehicle) if hist_vehicle else None,
                    winner_type=None if winner is None else self.idle.vehicle_type[winner],
                    oracle=oracle,
                    auction_time=when,
                )
            )
        return out

    def _table(self, b: _Batch, picks: _Picks) -> pd.DataFrame:
        """The rows :func:`calls_table` gives, built from the batch's arrays: a year's calls make no object a call."""
        n = np.diff(b.idle.ptr)
        sent = np.flatnonzero(b.first >= 0)
        hist_vehicle: list[str | None] = [None] * len(b.k)
        for c, v in zip(sent.tolist(), self._first_vehicle.take(b.first[sent]), strict=True):
            hist_vehicle[c] = str(v)
        hist_type = [
            self.vehicle_type.get(v) if v and m else None for v, m in zip(hist_vehicle, n > 0, strict=True)
        ]
        winner_vehicle = np.array([*self.idle.vehicle_id, None], dtype=object)[picks.winner]
        return calls_frame(
            {
                "incident_id": b.incident_ids,
                "call_time": b.times,
                "category": self._call_category.take(b.k),
                "ccg": self._call_ccg.take(b.k),
                "historical_vehicle": hist_vehicle,
                "historical_travel_s": picks.historical_travel_s,
                "historical_observed_s": np.where(b.first >= 0, self._first_observed[b.first], np.nan),
                "winner_vehicle": winner_vehicle.tolist(),
                "winner_travel_s": picks.winner_travel_s,
                "n_bidders": n,
                "historical_bidder": picks.historical_bidder >= 0,
                "historical_type": hist_type,
                "winner_type": np.array([*self.idle.vehicle_type, None], dtype=object)[picks.winner].tolist(),
            }
        )

    def auction(
        self,
        incident_id: str,
        when: pd.Timestamp,
        target: Snapped,
        category: str,
        ccg: str | None,
        idle: IdlePositions,
        *,
        jobs_done: npt.NDArray[np.int64] | None = None,
        historical: int = -1,
        position: Snapped | None = None,
        breakdown: bool = True,
        hour_of_week: int | None = None,
    ) -> tuple[BidTable, int | None]:
        """The bids of the vehicles ``idle`` for a call, and the mechanism's pick (an index into ``idle``, or None).

        The replay's evaluation and the live recommendation (:mod:`core.live.shadow`), through
        :func:`core.dispatch.auction.bid_and_allocate`.
        ``jobs_done`` is each bidder's workload, the record's when not given; ``historical`` the index of the
        vehicle the dispatcher sent (-1: none), which the mechanism ``historical`` picks. ``position``: the bidders
        already on the road (:meth:`core.routing.network.RoadNetwork.on_road`); ``breakdown=False`` computes only the
        factors that weigh (:func:`core.dispatch.bids.compute_bids`); ``hour_of_week`` is ``when``'s, where known.
        """
        only = None if breakdown else self._weighed
        if jobs_done is None:
            jobs_done = (
                np.array([self.jobs_done(v, when) for v in idle.vehicle_id], dtype=np.int64)
                if only is None or "workload" in only
                else np.zeros(len(idle), dtype=np.int64)
            )
        bidders = Bidders(
            vehicle_id=idle.vehicle_id,
            vehicle_type=idle.vehicle_type,
            position=self.engine.net.on_road(idle.lat, idle.lon) if position is None else position,
            home_ccg=[self.home_ccg.get(v) for v in idle.vehicle_id],
            jobs_done=jobs_done,
        )
        call = CallInfo(
            incident_id,
            target,
            when.to_pydatetime(),
            ccg,
            self.convey_p.get(category, 0.6),
            hour_of_week,
            target_s=target_of(category),
        )
        return bid_and_allocate(
            bidders,
            call,
            self._context(when, idle),
            self.weights,
            self.mechanism,
            crow_m=idle.distance_m,
            historical=historical,
            only=only,
        )

    def _sent_first(self, incident: int, vehicle: int) -> bool:
        """Whether the idle fleet's ``vehicle`` is in the first allocation of the incident at row ``incident``."""
        return self.allocation is not None and vehicle in self.allocation.of(np.array([incident])).vehicle

    def _oracle(
        self, idle: IdlePositions, pick: int, target: Snapped, when: pd.Timestamp
    ) -> tuple[float, float] | None:
        """The winner's travel time from its true position, and its position error (m); None without truth."""
        if self.truth is None:
            return None
        lat, lon = self.truth.at([idle.vehicle_id[pick]], when)
        error = float(haversine_m(idle.lat[pick], idle.lon[pick], lat[0], lon[0]))
        start = self.engine.net.on_road(lat, lon)
        return self.router.one_to_one(start, target, depart=when.to_pydatetime()), error

    def evaluate_many(self, incident_ids: list[str]) -> pd.DataFrame:
        """One row per call: the calls table (:func:`~core.study.calls.calls_frame`).

        Built :data:`ROWS_AT_ONCE` calls at a time: a year's idle fleets at once would hold a few hundred MB more.
        The study's auction without the truth makes its rows as columns (:meth:`_table`), the others from the calls'
        evaluations.
        """
        columns = self._travel_weight is not None and self.truth is None

        def rows(ids: list[str]) -> pd.DataFrame:
            if columns:
                b = self._gather(ids, True)
                return self._table(b, self._study_auctions(b))
            return calls_table(self.evaluate_batch(ids))

        parts = [rows(incident_ids[k : k + ROWS_AT_ONCE]) for k in range(0, len(incident_ids), ROWS_AT_ONCE)]
        return (
            pd.concat(parts, ignore_index=True) if len(parts) > 1 else (parts[0] if parts else pd.DataFrame())
        )
