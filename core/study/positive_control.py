"""The positive control: whether an estimator recovers a loss that is known because it was built in.

The same synthetic calls are simulated twice: once by a dispatcher with a known error, once by the truly fastest one
(:class:`core.dispatch.policies.FastestPolicy`, either type first for Category A, as the negative control's). The
*true loss* is the difference of the two worlds' Category A response times (call to first arrival), call by call.
The estimator sees only the erring world's record, as it would see a real service's, and its gain there is its
*estimated loss*. A trustworthy estimator recovers the true loss: ``recovery_ratio`` near 1.

The errors (``--error``):

- ``kth:K:SHARE``: for a share ``SHARE`` of the Category A calls (drawn per call from the seed), every unit sent is
  the K-th fastest candidate instead of the fastest (the slowest offered, if fewer). ``kth:2:0.3``: the
  second-fastest, for 30% of them.
- ``delay:S``: every call waits ``S`` more seconds before it can be dispatched (call handling ``S`` s slower).

A dispatch that is late, not wrong, is invisible to an estimator that holds the auction when the historical vehicle
was sent (the corrected one): both sides leave at the same moment, so it recovers none of a ``delay`` loss. That is
what it should do: it measures the choice of vehicle, not the time to choose. SYNTHETIC by construction.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.dispatch.policies import FastestPolicy
from core.dispatch.policy import Candidates, Request
from core.errors import ConfigError, DataError
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.simulation.synth import SyntheticWorld, generate_world
from core.simulation.synth.kept import kept_world
from core.study.evaluation import CallEvaluator
from core.study.experiments import category_a_ids
from core.study.stats import BOOTSTRAP_RESAMPLES, bootstrap_mean_ci

__all__ = [
    "CHEAP_DAYS",
    "CHEAP_ERROR",
    "RECOVERY_RANGE",
    "DispatchError",
    "ErringPolicy",
    "PositiveControl",
    "cheap_of",
    "erring_policy",
    "parse_error",
    "positive_worlds",
    "run_positive_control",
]

RECOVERY_RANGE = (0.8, 1.2)
"""A positive control passes when its recovery ratio lies in this range."""
CHEAP_ERROR = "kth:2:0.3"
"""The error ``experiment`` builds into one day of its own synthetic data set (its cheap positive control)."""
CHEAP_DAYS = 1
"""The days of the cheap positive control: the data set's first."""

_ERROR = re.compile(r"^(?:kth:(?P<k>\d+):(?P<share>[0-9.]+)|delay:(?P<delay>[0-9.]+))$")


@dataclass(frozen=True)
class DispatchError:
    """A known error of a dispatcher (module docstring): the K-th fastest for a share of calls, or a delay."""

    text: str
    k: int = 1
    share: float = 0.0
    delay_s: float = 0.0


def parse_error(text: str) -> DispatchError:
    """``kth:K:SHARE`` or ``delay:S`` (module docstring).

    Raises
    ------
    ConfigError
        For anything else, or K < 2, SHARE outside (0, 1], S not positive.
    """
    m = _ERROR.match(text.strip())
    if m is not None and m["delay"] is not None and float(m["delay"]) > 0:
        return DispatchError(text.strip(), delay_s=float(m["delay"]))
    if m is not None and m["k"] is not None and int(m["k"]) >= 2 and 0 < float(m["share"]) <= 1:
        return DispatchError(text.strip(), k=int(m["k"]), share=float(m["share"]))
    msg = (
        f"error {text!r} is not kth:K:SHARE (K at least 2, SHARE in (0, 1], e.g. kth:2:0.3) or delay:S "
        "(e.g. delay:60)"
    )
    raise ConfigError(msg)


class ErringPolicy:
    """The truly fastest candidate, but the K-th fastest for a share of Category A calls (module docstring)."""

    def __init__(self, engine: RoutingEngine, error: DispatchError, *, seed: int) -> None:
        self.fastest, self.error, self.seed = FastestPolicy(engine), error, seed

    def errs_on(self, call: int) -> bool:
        """Whether the call (the simulation's index) is one of those the error applies to: the same every time."""
        return bool(np.random.default_rng([self.seed, call]).random() < self.error.share)

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """The fastest, or the K-th fastest where the call errs."""
        if not (request.category_a and self.error.share > 0 and self.errs_on(request.call)):
            return self.fastest.choose(request, candidates)
        times = self.fastest.router.many_to_one(candidates.true, request.target, depart=request.hour)
        order = np.argsort(times, kind="stable")
        return int(order[min(self.error.k, len(order)) - 1])


@dataclass(frozen=True)
class PositiveControl:
    """Both worlds, the true loss and the estimate (SYNTHETIC)."""

    error: DispatchError
    erring: Dataset
    fastest: Dataset
    calls: pd.DataFrame
    """One row per Category A call: ``incident_id``, ``erring_response_s``, ``fastest_response_s``, ``true_loss_s``
    and the estimator's ``estimated_loss_s`` and ``control_gain_s`` (its gain on the fastest world's record)."""
    estimator: str
    neighbourhood: str
    seed: int

    def figures(self) -> dict[str, Any]:
        """``summary.json``'s figures: each mean with its bootstrap 95% CI, over the calls with all four values."""
        c = self.calls.dropna(subset=["true_loss_s", "estimated_loss_s", "control_gain_s"])
        true = c["true_loss_s"].to_numpy(float)
        est = c["estimated_loss_s"].to_numpy(float)
        beyond = est - c["control_gain_s"].to_numpy(float)
        return {
            "error": self.error.text,
            "estimator": self.estimator,
            "neighbourhood": self.neighbourhood,
            "calls": len(self.calls),
            "n": len(c),
            "dropped": len(self.calls) - len(c),
            "erring_calls": int(self.calls["errs"].sum()),
            "true_loss_s": _mean_ci(true, self.seed),
            "estimated_loss_s": _mean_ci(est, self.seed),
            "estimated_loss_beyond_bias_s": _mean_ci(beyond, self.seed),
            "recovery_ratio": _ratio_ci(est, true, self.seed),
            "recovery_ratio_beyond_bias": _ratio_ci(beyond, true, self.seed),
        }


def _mean_ci(x: npt.NDArray[np.float64], seed: int) -> dict[str, Any]:
    return {"mean_s": float(x.mean()) if len(x) else float("nan"), "ci95_s": bootstrap_mean_ci(x, seed=seed)}


def _ratio_ci(num: npt.NDArray[np.float64], den: npt.NDArray[np.float64], seed: int) -> dict[str, Any]:
    """mean(num) / mean(den), with a paired percentile bootstrap CI (the same calls resampled for both)."""
    if len(num) < 2 or den.mean() == 0:
        return {"ratio": float("nan"), "ci95": (float("nan"), float("nan"))}
    rng = np.random.default_rng(seed)
    ratios = np.empty(BOOTSTRAP_RESAMPLES)
    for b in range(BOOTSTRAP_RESAMPLES):
        k = rng.integers(0, len(num), len(num))
        ratios[b] = num[k].mean() / den[k].mean()
    low, high = np.quantile(ratios, [0.025, 0.975])
    return {"ratio": float(num.mean() / den.mean()), "ci95": (float(low), float(high))}


def response_s(ds: Dataset, incident_ids: list[str]) -> npt.NDArray[np.float64]:
    """Each incident's call to first arrival (s) in a record (NaN: nobody arrived)."""
    r = ds.responses
    first = r.groupby("incident_id", observed=True)["arrival_time"].min()
    calls = ds.incidents.set_index("incident_id")["call_time"]
    ids = pd.Index(incident_ids)
    seconds = (first.reindex(ids) - calls.reindex(ids)).dt.total_seconds()
    return np.asarray(seconds.to_numpy(float))


def cheap_of(span: Mapping[str, Any]) -> dict[str, Any]:
    """The cheap positive control's arguments for the data set generated from ``span`` (its first day, CHEAP_ERROR).

    For :func:`run_positive_control` and :func:`positive_worlds`, as ``experiment`` runs it by default.
    """
    return {
        "start": span["start"],
        "days": CHEAP_DAYS,
        "seed": span["seed"],
        "error": parse_error(CHEAP_ERROR),
        "travel_error": span.get("travel_error"),
    }


def erring_policy(engine: RoutingEngine, error: DispatchError, *, seed: int) -> ErringPolicy | FastestPolicy:
    """The erring world's dispatcher: the fastest vehicle, but for the calls ``error`` strikes."""
    return ErringPolicy(engine, error, seed=seed) if error.share > 0 else FastestPolicy(engine)


def positive_worlds(
    engine: RoutingEngine,
    *,
    start: date,
    days: int,
    seed: int,
    error: DispatchError,
    travel_error: str | None = None,
    keep: Path | None = None,
) -> tuple[Dataset, Dataset]:
    """The erring and the truly fastest world's records, each simulated once and kept in ``keep``."""

    def world(policy: Any, delay_s: float, name: str) -> Dataset:
        def make() -> SyntheticWorld:
            return generate_world(
                engine,
                start=start,
                days=days,
                seed=seed,
                policy=policy,
                first_unit_any_type=True,
                dispatch_delay_s=delay_s,
                travel_error=travel_error,
            )

        span = {"start": start, "days": days, "seed": seed, "travel_error": travel_error}
        return kept_world(keep, {"world": name, **span}, make).data

    erring = world(erring_policy(engine, error, seed=seed), error.delay_s, f"positive-control erring {error}")
    return erring, world(FastestPolicy(engine), 0.0, "positive-control fastest")


def run_positive_control(
    engine: RoutingEngine,
    *,
    start: date,
    days: int,
    seed: int,
    error: DispatchError,
    estimator: str = "corrected",
    neighbourhood: str = "london",
    travel_error: str | None = None,
    keep: Path | None = None,
) -> PositiveControl:
    """Simulate both worlds (module docstring) and run the estimator on each world's record.

    ``travel_error`` (:func:`core.simulation.synth.generate.generate_world`) makes both worlds' drives err as real
    journeys do around the engine's times: the true loss is then driven, the estimated one still timed by the engine.
    ``keep``: where the two worlds are kept once simulated (:func:`core.simulation.synth.kept.kept_world`).

    Raises
    ------
    DataError
        When the days hold no Category A call.
    """
    policy = erring_policy(engine, error, seed=seed)
    erring, fastest = positive_worlds(
        engine, start=start, days=days, seed=seed, error=error, travel_error=travel_error, keep=keep
    )
    ids = category_a_ids(erring)
    if not ids:
        msg = f"{start} + {days} days: no Category A call to compare"
        raise DataError(msg)

    def gain(ds: Dataset) -> npt.NDArray[np.float64]:
        calls = CallEvaluator(ds, engine, estimator=estimator, neighbourhood=neighbourhood).evaluate_many(ids)
        g = (calls["historical_travel_s"] - calls["winner_travel_s"]).where(calls["n_bidders"] > 0)
        return np.asarray(g.to_numpy(float))

    erring_s, fastest_s = response_s(erring, ids), response_s(fastest, ids)
    row = pd.Index(erring.incidents["incident_id"]).get_indexer(ids)
    errs = np.array([isinstance(policy, ErringPolicy) and policy.errs_on(int(k)) for k in row])
    calls = pd.DataFrame(
        {
            "incident_id": ids,
            "errs": errs,
            "erring_response_s": erring_s,
            "fastest_response_s": fastest_s,
            "true_loss_s": erring_s - fastest_s,
            "estimated_loss_s": gain(erring),
            "control_gain_s": gain(fastest),
        }
    )
    return PositiveControl(error, erring, fastest, calls, estimator, neighbourhood, seed)
