"""The engine's ranking error on real journeys, and what it does to a claimed gain (the winner's curse).

An auction picks the lowest of several noisy estimates, so it picks the most underestimated: a gain timed by the
engine is an upper bound of the real one. Real records show by how much. In LFB records whose first two pumps came
from different stations (both taken as sent at the call: the records give attendance from the call, not the
dispatch), the engine times each station to the fire. For each such *pair*:

- the predicted gap: the engine's time from the second pump's station minus the first's (positive: the engine
  ranks the station whose pump arrived first as faster, as it did);
- the observed gap: the second pump's attendance minus the first's (never negative; call handling and turnout
  are the same call's, so they cancel).

:class:`GapRelation` is the observed gap as a function of the predicted one, fitted on both orientations of every
pair (which station is "first" is the outcome, not a choice, so the relation is odd: f(-x) = -f(x)): an isotonic
regression (the gap grows with the prediction, in no assumed shape) and a least-squares slope through the origin
with a bootstrap CI. :func:`expected_real_gain` carries an engine gain through it.

REAL DATA, but from fire engines of 2009: pumps are not ambulances, and a pump on the road is recorded by its station.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import isotonic_regression

from core.arrays import FloatArray
from core.clock import hours_of_week
from core.errors import DataError
from core.io.lfb import LfbRecords, bundled_lfb_paths, read_lfb_records
from core.routing.engine import RoutingEngine
from core.study.stats import bootstrap_mean_ci

__all__ = [
    "BOOTSTRAP",
    "GapRelation",
    "RankCheck",
    "bundled_relation",
    "expected_real_gain",
    "fit_relation",
    "rank_check",
]

BOOTSTRAP = 400
"""Resamples for the slope's CI and for :func:`expected_real_gain`'s."""
_WIDE_GAP_S = 60.0
"""A ranking the engine is sure of: its two times more than this apart."""


@dataclass(frozen=True)
class GapRelation:
    """The observed gap as a function of the engine's predicted gap (module docstring), from ``n`` pairs."""

    x: FloatArray
    """The isotonic fit's knots: predicted gaps (s), increasing, symmetric about 0."""
    y: FloatArray
    """The observed gap at each knot (s)."""
    slope: float
    """Observed over predicted, least squares through the origin."""
    slope_ci95: tuple[float, float]
    n: int
    source: str

    def expected(self, predicted: FloatArray) -> FloatArray:
        """The observed gap to expect for engine-predicted gaps (s); flat beyond the fitted range."""
        out: FloatArray = np.interp(np.asarray(predicted, dtype=float), self.x, self.y)
        return out

    def figures(self) -> dict[str, Any]:
        """As ``summary.json`` holds it: the slope with its CI and the fit at a few predicted gaps."""
        at = np.array([-300.0, -120.0, -60.0, -30.0, 0.0, 30.0, 60.0, 120.0, 300.0])
        return {
            "pairs": self.n,
            "source": self.source,
            "slope": self.slope,
            "slope_ci95": list(self.slope_ci95),
            "isotonic": {f"{x:g}": float(y) for x, y in zip(at, self.expected(at), strict=True)},
            "note": "fitted on fire engines (LFB), not ambulances; both orientations of every pair",
        }


def fit_relation(predicted: FloatArray, observed: FloatArray, *, source: str, seed: int = 0) -> GapRelation:
    """:class:`GapRelation` of pairs' predicted and observed gaps (s), each pair taken both ways round.

    Raises
    ------
    DataError
        With fewer than two pairs.
    """
    p, o = np.asarray(predicted, dtype=float), np.asarray(observed, dtype=float)
    if len(p) < 2:
        msg = f"{source}: {len(p)} pair(s) of stations; a relation needs at least two"
        raise DataError(msg)
    x, y = np.r_[p, -p], np.r_[o, -o]
    order = np.argsort(x, kind="stable")
    fit = isotonic_regression(y[order]).x
    knots, first = np.unique(x[order], return_index=True)
    values = np.maximum.reduceat(fit, first)  # (tied predictions share one fitted value)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(p), size=(BOOTSTRAP, len(p)))
    slopes = (p[draws] * o[draws]).sum(axis=1) / np.maximum((p[draws] ** 2).sum(axis=1), 1e-12)
    low, high = np.quantile(slopes, [0.025, 0.975])
    return GapRelation(
        x=knots,
        y=values,
        slope=float((p * o).sum() / max(float((p**2).sum()), 1e-12)),
        slope_ci95=(float(low), float(high)),
        n=len(p),
        source=source,
    )


@dataclass(frozen=True)
class RankCheck:
    """The pairs, their two gaps, and the relation fitted on them."""

    pairs: pd.DataFrame
    """``incident_id, first_station, second_station, predicted_gap_s, observed_gap_s``."""
    relation: GapRelation

    def figures(self) -> dict[str, Any]:
        """``summary.json``'s figures (module docstring for the gaps)."""
        pred = self.pairs["predicted_gap_s"].to_numpy(float)
        obs = self.pairs["observed_gap_s"].to_numpy(float)
        wrong, wide = pred < 0, np.abs(pred) > _WIDE_GAP_S
        return {
            "pairs": len(pred),
            "ranking_accuracy": float((pred > 0).mean()),
            "ranking_accuracy_gap_over_60s": float((pred[wide] > 0).mean()) if wide.any() else float("nan"),
            "pairs_gap_over_60s": int(wide.sum()),
            "claimed_saving_when_wrong_s": float(-pred[wrong].mean()) if wrong.any() else float("nan"),
            "observed_loss_when_wrong_s": float(obs[wrong].mean()) if wrong.any() else float("nan"),
            "pairs_wrong": int(wrong.sum()),
            "relation": self.relation.figures(),
        }


def rank_check(
    engine: RoutingEngine, records: LfbRecords, *, profile: str = "blue-light", seed: int = 0
) -> RankCheck:
    """Time both stations of every pair (module docstring) with one sweep a fire, and fit the relation.

    Raises
    ------
    DataError
        When the records hold fewer than two fires whose first two pumps came from different stations.
    """
    f = records.fires
    both = f["second_pump_station"].notna() & (f["second_pump_station"] != f["first_pump_station"])
    f = f[both.to_numpy()].reset_index(drop=True)
    if len(f) < 2:
        msg = (
            f"{records.source}: {len(f)} fire(s) whose first two pumps came from different stations; the check "
            "needs the second pump's station and attendance time (second_pump_station, second_pump_attendance_s)"
        )
        raise DataError(msg)
    index = {n: k for k, n in enumerate(records.stations["name"])}
    position = engine.net.on_road(
        records.stations["lat"].to_numpy(float), records.stations["lon"].to_numpy(float)
    )
    rows = np.ravel(
        np.column_stack([f["first_pump_station"].map(index), f["second_pump_station"].map(index)])
    ).astype(np.int64)
    times = engine.router(profile).many_to_one_each(
        position[rows],
        np.arange(0, len(rows) + 1, 2, dtype=np.int64),
        engine.snap(f["lat"].to_numpy(float), f["lon"].to_numpy(float)),
        hours_of_week(f["call_time"]),
    )
    pairs = pd.DataFrame(
        {
            "incident_id": f["incident_id"].to_numpy(),
            "first_station": f["first_pump_station"].to_numpy(),
            "second_station": f["second_pump_station"].to_numpy(),
            "predicted_gap_s": times[1::2] - times[0::2],
            "observed_gap_s": (f["second_attendance_s"] - f["attendance_s"]).to_numpy(float),
        }
    )
    keep = np.isfinite(pairs["predicted_gap_s"].to_numpy(float))
    pairs = pairs[keep].reset_index(drop=True)
    relation = fit_relation(
        pairs["predicted_gap_s"].to_numpy(float),
        pairs["observed_gap_s"].to_numpy(float),
        source=records.source,
        seed=seed,
    )
    return RankCheck(pairs, relation)


def bundled_relation(engine: RoutingEngine, *, profile: str = "blue-light", seed: int = 0) -> GapRelation:
    """The relation measured on the bundled LFB 2009 records: what an engine gain is carried through by default."""
    return rank_check(engine, read_lfb_records(*bundled_lfb_paths()), profile=profile, seed=seed).relation


def expected_real_gain(gain: FloatArray, relation: GapRelation, *, seed: int = 0) -> dict[str, Any]:
    """An engine gain per call (s) carried through the relation: its mean and bootstrap CI over the calls.

    The CI is over the calls only; the relation's own uncertainty is its slope's CI (:meth:`GapRelation.figures`).
    """
    real = relation.expected(np.asarray(gain, dtype=float))
    real = real[np.isfinite(real)]
    return {
        "n": len(real),
        "mean_s": float(real.mean()) if len(real) else float("nan"),
        "ci95_s": bootstrap_mean_ci(real, seed=seed),
        "relation": f"isotonic, from {relation.n:,} pairs of fire stations ({relation.source})",
    }
