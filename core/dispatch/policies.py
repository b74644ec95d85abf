"""Dispatch policies for the fleet simulation (:class:`core.dispatch.policy.DispatchPolicy`).

:class:`HistoricalDispatcher` is a *model* of how a London dispatcher with a CAD chose vehicles in 2016, used to
write the synthetic "historical" record; it is not the truth. The rule it follows is 2016's (REFERENCES.md): for
Category A the nearest available resource of any type, then a transport-capable vehicle if that one cannot
convey, and a second resource for Red 1 where one is free (the simulation asks for those units:
:mod:`core.simulation.events`). Where it errs is a set of named assumptions, each a parameter of
``core/data/synth/dispatcher.json`` with its source there, each varied by ``bluelight sensitivity``:

- ``avl_lag_s``: the CAD shows where vehicles on the move were that long ago (the simulation supplies these
  reported positions), and stations exactly;
- ``estimate_profile``: the travel times the CAD ranks by (``blue-light``: the engine's emergency profile);
- ``home_ccg_penalty_s``: added to the estimate of a vehicle whose home station lies in another CCG than the call,
  for calls below Category A only (dispatchers kept vehicles in their home CCG; Category A took the nearest);
- ``choice_noise_s``: Gumbel noise of this scale on every estimate (a softmax choice over the candidates): the
  misjudgements no rule explains;
- ``offer_returning``: whether a crew driving back to its station is offered before it arrives; without, a
  station vehicle is preferred to any returning one.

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
from core.config import read_config
from core.coords import haversine_m
from core.dispatch.auction import bid_and_allocate
from core.dispatch.bids import BidContext, Bidders, CallInfo
from core.dispatch.coverage import DemandSurface
from core.dispatch.policy import Candidates, Request, VehicleType
from core.errors import ConfigError
from core.records.categories import CATEGORY_A_TARGET_S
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
    offer_returning: bool = True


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
            offer_returning=_flag(doc["offer_returning"], path, "offer_returning"),
        ),
    )


def _flag(value: object, path: Path, field: str) -> bool:
    """A JSON true or false (``"false"`` would read as true)."""
    if not isinstance(value, bool):
        msg = f"{path.name}, field {field!r}: true or false, not {value!r}"
        raise ConfigError(msg)
    return value


class HistoricalDispatcher:
    """The human-with-a-CAD model (module docstring); ``rng`` is its own random stream."""

    def __init__(self, engine: RoutingEngine, model: DispatcherModel, rng: np.random.Generator) -> None:
        self.model = model
        self.router = engine.router(model.estimate_profile)
        self.rng = rng

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """The candidate with the lowest noisy estimate from its reported position (module docstring)."""
        m = self.model
        est = self.router.many_to_one(candidates.reported, request.target, depart=request.hour)
        if not request.category_a:
            est = est + m.home_ccg_penalty_s * (candidates.home_ccg_idx != request.ccg_idx)
        est = est + m.choice_noise_s * self.rng.gumbel(size=len(est))
        if not m.offer_returning and candidates.at_station.any():
            est = np.where(candidates.at_station, est, np.inf)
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
            str(request.call),
            request.target,
            _hour_as_time(request.hour),
            self._ccg(request.ccg_idx),
            0.6,
            target_s=CATEGORY_A_TARGET_S
            if request.category_a
            else None,  # the closed loop knows Category A only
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
