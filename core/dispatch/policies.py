"""Dispatch policies for the fleet simulation (:class:`core.dispatch.policy.DispatchPolicy`).

:class:`HistoricalDispatcher` is a *model* of how a human dispatcher with a CAD chose vehicles in 2016, used to
write the synthetic "historical" record; it is not the truth. Its parameters live in one file,
``core/data/synth/dispatcher.json``:

- knowledge: the CAD shows where vehicles on the move were ``avl_lag_s`` ago (the simulation supplies these
  reported positions), and stations exactly;
- estimates: travel times by the ``civilian`` profile (a route planner without blue-light speeds), not the
  emergency engine;
- home-CCG preference: ``home_ccg_penalty_s`` added to the estimate of a vehicle whose home station lies in
  another CCG than the call;
- imperfection: Gumbel noise of scale ``choice_noise_s`` on every estimate, so that the fastest vehicle is
  sometimes not the one sent (a softmax choice over the candidates).

:class:`FastestPolicy` sends the candidate with the shortest true blue-light time: the ideal the auction aims at.
:class:`AuctionPolicy` lets the candidates bid (:mod:`core.dispatch`) for the closed loop: the auction's choices
then drive the fleet, so later calls see their consequences.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pandas as pd

from core.bundled import bundled_path
from core.coords import haversine_m
from core.dispatch.auction import bid_and_allocate
from core.dispatch.bids import BidContext, Bidders, CallInfo
from core.dispatch.coverage import DemandSurface
from core.dispatch.policy import Candidates, Request, VehicleType
from core.errors import ConfigError
from core.io.config import read_config
from core.routing.engine import RoutingEngine

__all__ = [
    "AuctionPolicy",
    "DispatcherModel",
    "FastestPolicy",
    "HistoricalDispatcher",
    "read_dispatcher_model",
]


@dataclass(frozen=True)
class DispatcherModel:
    """Parameters of the historical-dispatcher model (module docstring)."""

    estimate_profile: str
    home_ccg_penalty_s: float
    choice_noise_s: float
    avl_lag_s: float
    candidates_k: int


def read_dispatcher_model(path: Path | None = None) -> DispatcherModel:
    """The dispatcher parameters from ``path`` (default: the bundled ``dispatcher.json``)."""
    path = path or bundled_path("synth", "dispatcher.json")
    return read_config(
        path,
        "dispatcher model",
        lambda doc: DispatcherModel(
            estimate_profile=str(doc["estimate_profile"]),
            home_ccg_penalty_s=float(doc["home_ccg_penalty_s"]),
            choice_noise_s=float(doc["choice_noise_s"]),
            avl_lag_s=float(doc["avl_lag_s"]),
            candidates_k=int(doc["candidates_k"]),
        ),
    )


class HistoricalDispatcher:
    """The human-with-a-CAD model (module docstring); ``rng`` is its own random stream."""

    def __init__(self, engine: RoutingEngine, model: DispatcherModel, rng: np.random.Generator) -> None:
        self.model = model
        self.router = engine.router(model.estimate_profile)
        self.rng = rng

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """The candidate with the lowest noisy, home-biased civilian estimate from its reported position."""
        est = self.router.many_to_one(candidates.reported, request.target, depart=request.hour)
        est = est + self.model.home_ccg_penalty_s * (candidates.home_ccg_idx != request.ccg_idx)
        est = est + self.model.choice_noise_s * self.rng.gumbel(size=len(est))
        return int(est.argmin())


class FastestPolicy:
    """Send the candidate with the shortest true blue-light travel time."""

    def __init__(self, engine: RoutingEngine) -> None:
        self.router = engine.router("blue-light")

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """The truly fastest candidate."""
        return int(np.argmin(self.router.many_to_one(candidates.true, request.target, depart=request.hour)))


class AuctionPolicy:
    """The auction as a dispatch policy: candidates bid from where they really are; the mechanism picks."""

    def __init__(
        self,
        engine: RoutingEngine,
        weights: dict[str, float],
        *,
        mechanism: str = "ssi",
        ccg_codes: tuple[str, ...] = (),
        demand: DemandSurface | None = None,
        epoch: pd.Timestamp | None = None,
    ) -> None:
        """``demand`` (with ``epoch``, the simulation's time 0) makes the coverage factor live; without it, 0."""
        self.router = engine.router("blue-light")
        self.weights, self.mechanism, self.ccg_codes = weights, mechanism, ccg_codes
        if demand is not None and epoch is None:
            msg = "a closed-loop auction with a demand surface needs the simulation's epoch"
            raise ConfigError(msg)
        self.demand, self.epoch = demand, epoch
        self.decisions: list[tuple[int, int, float, float, int]] = []
        """Every choice made, in the simulation's indices: (call, vehicle, time, the winner's bid, bids)."""
        self.factor_sums: dict[str, float] = {}
        """Each factor's sum over every finite value bid (its unit: :data:`core.dispatch.bids.FACTOR_UNITS`)."""
        self.factor_counts: dict[str, int] = {}

    def _context(self, request: Request, candidates: Candidates) -> BidContext:
        """The router and, with a demand surface, the hour's demand and every other idle vehicle."""
        if self.demand is None or self.epoch is None:
            return BidContext(router=self.router)
        return BidContext(
            router=self.router,
            coverage=self.demand.snapshot_at(self.epoch + pd.Timedelta(seconds=request.t_s)),
            other_idle_lat=np.delete(candidates.idle_lat, candidates.idle_pos),
            other_idle_lon=np.delete(candidates.idle_lon, candidates.idle_pos),
        )

    def _ccg(self, idx: int) -> str | None:
        return self.ccg_codes[idx] if 0 <= idx < len(self.ccg_codes) else None

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """The mechanism's winner among the candidates' bids."""
        bidders = Bidders(
            vehicle_id=[str(v) for v in candidates.vehicle],
            vehicle_type=["AEU" if t == VehicleType.AEU else "FRU" for t in candidates.vtype],
            position=candidates.true,
            home_ccg=[self._ccg(int(i)) for i in candidates.home_ccg_idx],
            jobs_done=candidates.jobs_on_shift,
        )
        call = CallInfo(
            str(request.call), request.target, _hour_as_time(request.hour), self._ccg(request.ccg_idx), 0.6
        )
        pos, target = candidates.true, request.target
        crow = haversine_m(pos.lat, pos.lon, target.lat[0], target.lon[0])  # for the ``closest`` baseline
        table, pick = bid_and_allocate(
            bidders, call, self._context(request, candidates), self.weights, self.mechanism, crow_m=crow
        )
        for k, name in enumerate(table.factors):
            values = table.values[:, k][np.isfinite(table.values[:, k])]
            self.factor_sums[name] = self.factor_sums.get(name, 0.0) + float(values.sum())
            self.factor_counts[name] = self.factor_counts.get(name, 0) + int(values.size)
        bids = table.bids
        if pick is not None:
            self.decisions.append(
                (request.call, int(candidates.vehicle[pick]), request.t_s, float(bids[pick]), len(bids))
            )
        return pick


def _hour_as_time(hour: int) -> datetime:
    """A datetime in hour-of-week ``hour`` (the first week of 2016 begins on Monday 4 January)."""
    return datetime(2016, 1, 4) + timedelta(hours=hour)
