"""Bids: a weighted sum of named factors, each a small function of (bidders, call, context), with a breakdown.

A bid is ``Σ wᵢ · fᵢ`` in seconds-equivalent units: travel time is in seconds (weight 1 in the study's setting), and
each other factor's weight says how many seconds one unit of it is worth. Factors (values per bidder):

- ``travel_time`` (s): the routing engine's time from the bidder's position to the call: the study's only factor.
- ``coverage_loss`` (calls per hour): the expected Category A demand that the bidder alone, of every idle vehicle
  in London, reaches in 8 minutes: what its leaving uncovers (:mod:`core.dispatch.coverage`; 0 without a demand surface
  in the context). Its weight is seconds per call-per-hour.
- ``workload`` (jobs): jobs the bidder has been sent to on its current shift so far.
- ``capability`` (0-1): the chance the call needs conveyance when the bidder cannot convey (an FRU); 0 for AEUs.
  An FRU arrives sooner, an AEU can take the patient: the travel-time factor and this one trade off.
- ``leaving_home_ccg`` (0/1): 1 when the call lies outside the bidder's home CCG.
- ``late_risk`` (probability): the chance the bidder misses the call's target (the category's, ``CallInfo.target_s``)
  on the way, from the routing profile's spread (:mod:`core.routing.spread`; a profile without one is a point
  mass: 1 when its time exceeds the target, else 0); 0 for a call without a target. Its weight is seconds per unit
  of probability: what a certain miss is worth beside a second of travel. Two bidders both sure to arrive in time,
  or both sure to be late, differ by travel time alone; between them the factor prefers the surer one.

Weights come from ``core/data/auctions/weights.json`` (presets ``study`` and ``balanced``) or any mapping.
"""

from __future__ import annotations

import functools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import numpy.typing as npt

from core.arrays import FloatArray
from core.bundled import bundled_path
from core.dispatch.coverage import CoverageSnapshot, coverage_loss_per_hour
from core.errors import ConfigError
from core.routing.engine import Router
from core.routing.network import Snapped

__all__ = [
    "FACTORS",
    "FACTOR_UNITS",
    "BidContext",
    "BidTable",
    "Bidders",
    "CallInfo",
    "check_weights",
    "compute_bids",
    "late_risk_of",
    "read_weights",
]


@dataclass(frozen=True)
class Bidders:
    """The vehicles bidding: ids, types (``AEU``/``FRU``), positions, home CCGs and jobs done on shift."""

    vehicle_id: Sequence[str]
    vehicle_type: Sequence[str]
    position: Snapped
    home_ccg: Sequence[str | None]
    jobs_done: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.vehicle_id)


@dataclass(frozen=True)
class CallInfo:
    """The call being auctioned."""

    incident_id: str
    target: Snapped
    when: datetime
    ccg: str | None
    convey_probability: float
    """Chance the patient will need taking to hospital (from the category or complaint)."""
    hour_of_week: int | None = None
    """``when``'s hour of week (:func:`core.clock.hour_of_week`) where the caller knows it: the router's speed
    band without converting ``when`` again."""
    target_s: float | None = None
    """The category's response target (:data:`core.records.categories.TARGET_S`), for ``late_risk``."""


@dataclass(frozen=True)
class BidContext:
    """What factors may consult beyond the bidders and the call."""

    router: Router
    coverage: CoverageSnapshot | None = None
    """The demand surface of the call's hour (:mod:`core.dispatch.coverage`); None: coverage_loss is 0."""
    other_idle_lat: FloatArray = field(default_factory=lambda: np.zeros(0))
    """Every idle vehicle in London that is not bidding (for coverage)."""
    other_idle_lon: FloatArray = field(default_factory=lambda: np.zeros(0))


Factor = Callable[[Bidders, CallInfo, BidContext], FloatArray]


def travel_time(b: Bidders, call: CallInfo, ctx: BidContext) -> FloatArray:
    """Seconds from each bidder to the call (one many-to-one query)."""
    return ctx.router.many_to_one(
        b.position, call.target, depart=call.when if call.hour_of_week is None else call.hour_of_week
    )


def coverage_loss(b: Bidders, call: CallInfo, ctx: BidContext) -> FloatArray:
    """Calls per hour that each bidder alone would reach in 8 minutes: what its leaving uncovers."""
    if ctx.coverage is None:
        return np.zeros(len(b))
    return coverage_loss_per_hour(
        ctx.coverage, b.position.lat, b.position.lon, ctx.other_idle_lat, ctx.other_idle_lon
    )


def workload(b: Bidders, call: CallInfo, ctx: BidContext) -> FloatArray:
    """Jobs each bidder has done on its shift."""
    return np.asarray(b.jobs_done, dtype=float)


def capability(b: Bidders, call: CallInfo, ctx: BidContext) -> FloatArray:
    """The chance of a conveyance the bidder could not do (FRUs cannot convey)."""
    return np.array([call.convey_probability if t == "FRU" else 0.0 for t in b.vehicle_type])


def leaving_home_ccg(b: Bidders, call: CallInfo, ctx: BidContext) -> FloatArray:
    """1 where the call is outside the bidder's home CCG."""
    return np.array([float(call.ccg is not None and h is not None and h != call.ccg) for h in b.home_ccg])


def late_risk_of(travel_s: FloatArray, target_s: float | None, router: Router) -> FloatArray:
    """The chance that each drive, timed at ``travel_s`` by ``router``, takes longer than ``target_s``.

    From the router's profile's spread, or a point mass without one (module docstring); 0 without a target.
    """
    t = np.asarray(travel_s, dtype=float)
    if target_s is None:
        return np.zeros(len(t))
    out = np.ones(len(t))  # an unreachable bidder is sure to be late
    ok = np.isfinite(t)
    spread = router.profile.spread
    if spread is None:
        out[ok] = (t[ok] > target_s).astype(float)
    else:
        out[ok] = 1.0 - spread.within(t[ok], target_s)
    return out


def late_risk(b: Bidders, call: CallInfo, ctx: BidContext) -> FloatArray:
    """The chance each bidder misses the call's target, from a travel query of its own.

    :func:`compute_bids` reuses the travel-time column instead.
    """
    return late_risk_of(travel_time(b, call, ctx), call.target_s, ctx.router)


FACTORS: dict[str, Factor] = {
    "travel_time": travel_time,
    "coverage_loss": coverage_loss,
    "workload": workload,
    "capability": capability,
    "leaving_home_ccg": leaving_home_ccg,
    "late_risk": late_risk,
}
"""Every bid factor by name, in display order."""

FACTOR_UNITS: dict[str, str] = {
    "travel_time": "s",
    "coverage_loss": "calls/h uncovered",
    "workload": "jobs on shift",
    "capability": "chance of a conveyance it cannot do",
    "leaving_home_ccg": "outside its home CCG (0/1)",
    "late_risk": "chance of missing the target",
}
"""Each factor's unit, as views label its raw value beside its weighted contribution."""


@dataclass(frozen=True)
class BidTable:
    """Every bid with each factor's value and weighted contribution, and how long deliberation took."""

    vehicle_id: list[str]
    factors: list[str]
    values: FloatArray
    """Shape (bidders, factors), in each factor's own unit."""
    weights: FloatArray
    deliberation_s: float

    @property
    def contributions(self) -> FloatArray:
        """Shape (bidders, factors): weight × value, in seconds-equivalent."""
        return self.values * self.weights[None, :]

    @property
    def bids(self) -> FloatArray:
        """Each bidder's bid: the sum of its contributions (inf when it cannot reach the call)."""
        return np.asarray(self.contributions.sum(axis=1), dtype=float)

    @property
    def winner(self) -> int | None:
        """Position of the lowest finite bid, or None."""
        bids = self.bids
        return int(np.argmin(bids)) if len(bids) and np.isfinite(bids).any() else None


def compute_bids(
    bidders: Bidders,
    call: CallInfo,
    ctx: BidContext,
    weights: Mapping[str, float],
    *,
    only: frozenset[str] | None = None,
) -> BidTable:
    """Every bidder's bid for ``call``; factors with weight 0 are still computed, so the breakdown shows them.

    ``only`` computes those factors alone and leaves the others 0: the same bids when it holds every factor that
    weighs (an evaluation of many calls that shows no breakdown, whose weights were checked once, not per call).

    Raises
    ------
    ConfigError
        For a weight naming no factor, or when every weight is zero.
    """
    if only is None:
        check_weights(weights, "bid weights")
    started = time.perf_counter()
    names = list(FACTORS)
    values = np.zeros((len(bidders), len(names)))
    if len(bidders):
        travel = names.index("travel_time")
        timed = only is None or "travel_time" in only
        for j, n in enumerate(names):
            if n == "late_risk" and (only is None or n in only) and timed:
                values[:, j] = late_risk_of(values[:, travel], call.target_s, ctx.router)  # already timed
            elif only is None or n in only:
                values[:, j] = FACTORS[n](bidders, call, ctx)
    w = _weight_vector(tuple(weights.get(n, 0.0) for n in names))
    # an unreachable bidder's travel time is inf; 0 × inf must not turn other factors' columns into NaN
    if not np.isfinite(values).all():
        values = np.where(np.isinf(values) & (w[None, :] == 0), 0.0, values)
    return BidTable(list(bidders.vehicle_id), names, values, w, time.perf_counter() - started)


@functools.lru_cache(maxsize=64)
def _weight_vector(weights: tuple[float, ...]) -> FloatArray:
    """The weights in factor order, as an array made once (an evaluation bids 440,000 times with the same)."""
    w = np.array(weights, dtype=float)
    w.flags.writeable = False
    return w


def check_weights(weights: object, where: str) -> dict[str, float]:
    """``weights`` as factor -> weight, if every weight is a known factor's finite, non-negative number.

    A negative weight would make the auction prefer, say, slower vehicles; NaN or infinity would leave every call
    without a winner. Neither is a policy, so both are refused.

    Raises
    ------
    ConfigError
        Naming ``where`` and the offending factor.
    """
    if not isinstance(weights, Mapping):
        msg = f"{where}: bid weights must be an object of factor: weight (factors: {', '.join(FACTORS)})"
        raise ConfigError(msg)
    unknown = sorted(str(k) for k in set(weights) - set(FACTORS))
    if unknown:
        msg = f"{where}: unknown bid factor(s) {', '.join(unknown)} (known: {', '.join(FACTORS)})"
        raise ConfigError(msg)
    out = {}
    for name, w in weights.items():
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w) or w < 0:
            msg = f"{where}: the weight of {name!r} is {w!r}; a weight is a finite number >= 0"
            raise ConfigError(msg)
        out[str(name)] = float(w)
    if not any(out.values()):
        msg = (
            f"{where}: every bid weight is zero: all bids would be 0 and the first bidder would win "
            f"(use the study preset)"
        )
        raise ConfigError(msg)
    return out


def read_weights(preset: str = "study", path: Path | None = None) -> dict[str, float]:
    """A weights preset from ``path`` (default: the bundled ``weights.json``).

    A weights file is ``{"<preset>": {"<factor>": weight, ...}, ...}`` like the bundled one, or one flat
    ``{"<factor>": weight, ...}`` (then ``preset`` is not needed).

    Raises
    ------
    ConfigError
        For a missing preset or file, or a weight that is not a finite number >= 0 (:func:`check_weights`).
    """
    path = path or bundled_path("auctions", "weights.json")
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        msg = f"{path}: not a valid weights file ({err})"
        raise ConfigError(msg) from err
    if isinstance(doc, dict) and preset not in doc and set(doc) & set(FACTORS):  # one flat set of weights
        return check_weights(doc, str(path))
    if not isinstance(doc, dict) or preset not in doc:
        presets = ", ".join(k for k in doc if k != "description") if isinstance(doc, dict) else "none"
        msg = (
            f"{path}: no weights preset {preset!r} (has: {presets}); a weights file is "
            f'{{"{preset}": {{"travel_time": 1.0, ...}}}} or a flat {{"travel_time": 1.0, ...}}'
        )
        raise ConfigError(msg)
    return check_weights(doc[preset], f"{path}, preset {preset!r}")
