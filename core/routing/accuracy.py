"""How well a routing engine predicts real journeys: cross-validated by blocks of dates, beside a noise floor.

Each profile is scored the same way (scikit-learn's time-series discipline: the fit never sees the scored days):

1. the journeys are split into ``k`` folds of consecutive dates (:func:`core.routing.journeys.date_block_folds`);
2. for each fold, a model is fitted on the other folds: for a bundled profile only the fixed delay of attendance
   journeys (call handling + turnout, the median of observed − engine time over the training attendance
   journeys; travel-only journeys get none), for a calibration (:mod:`core.routing.fit`) the whole profile.
   The delay is one per time-of-day band (:data:`core.routing.profiles.TIME_BANDS`) by default, for every profile
   alike, because turnout is not travel and depends on the hour (fire crews rest at night); ``delay="constant"``
   fits one delay for all hours;
3. the fold is predicted with that model, so every journey is scored exactly once, by a model not fitted on it.

Reported over the held-out predictions: bias (mean predicted − observed), MAE, RMSE, median absolute error,
Spearman ρ, the Wasserstein distance W1 between the predicted and observed distributions, and MAE and bias by
straight-line distance band and by hour of day. Each fold also fits the spread of its training journeys around
their predictions (:func:`core.routing.spread.fit_residuals`), so that the held-out journeys are scored as
distributions too (CRPS, interval coverage, PIT, W1 of a sample: :mod:`core.routing.spread`), beside the same
scores of the point prediction as a point mass.

The noise floor: the spread (mean absolute deviation from their median) of the observed times of journeys the
engine puts under 60 s of travel. Those are journeys of a few hundred metres, so what spreads their times is
call handling, turnout and recording, not driving; no engine can predict journeys better than that.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import datetime
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy import stats

from core.arrays import FloatArray, IntArray
from core.bootstrap import bootstrap_mean_ci
from core.clock import LONDON_TZ, hour_of_week
from core.coords import haversine_m
from core.routing.engine import Router, RoutingEngine
from core.routing.journeys import ObservedJourneys, date_block_folds
from core.routing.network import Snapped
from core.routing.profiles import MIN_BAND_JOURNEYS, TIME_BANDS, Profile, time_band_of_hour
from core.routing.spread import LEVELS, distribution_scores, fit_residuals, point_scores

__all__ = [
    "DISTANCE_BANDS_KM",
    "AccuracyReport",
    "FittedModel",
    "PreparedJourneys",
    "band_delays",
    "benchmark_document",
    "cross_validate",
    "fixed_delay_model",
    "noise_floor",
    "prepare_journeys",
    "score_profile",
    "travel_times",
]


DISTANCE_BANDS_KM: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 5.0, float("inf"))
"""Edges of the straight-line distance bands that errors are broken down by."""

NOISE_FLOOR_BELOW_S = 60.0
"""Journeys the engine puts under this travel time define the noise floor (module docstring)."""


@dataclass(frozen=True)
class PreparedJourneys:
    """Journeys snapped to the network once, with their folds, for every profile to be scored on."""

    journeys: ObservedJourneys
    origin: Snapped
    dest: Snapped
    depart: list[datetime]
    crow_m: FloatArray
    folds: IntArray
    k: int
    band: IntArray
    """Each journey's time-of-day band (:data:`core.routing.profiles.TIME_BANDS`) at departure."""

    def __len__(self) -> int:
        return len(self.journeys)


def prepare_journeys(
    engine: RoutingEngine, journeys: ObservedJourneys, *, folds: int = 5
) -> PreparedJourneys:
    """Snap origins and destinations and assign date-block folds.

    Raises
    ------
    DataError
        Fewer distinct dates than folds, or a point too far from any road (naming the journey).
    """
    t = journeys.table
    fold = date_block_folds(t["depart_time"], folds)
    origin = engine.snap(t["origin_lat"].to_numpy(float), t["origin_lon"].to_numpy(float))
    dest = engine.snap(t["dest_lat"].to_numpy(float), t["dest_lon"].to_numpy(float))
    crow = haversine_m(origin.lat, origin.lon, dest.lat, dest.lon)
    depart = [ts.to_pydatetime() for ts in t["depart_time"]]
    band = time_band_of_hour()[[hour_of_week(d) for d in depart]]
    return PreparedJourneys(
        journeys, origin, dest, depart, crow, fold, folds, np.asarray(band, dtype=np.int64)
    )


def travel_times(router: Router, prepared: PreparedJourneys, rows: IntArray | None = None) -> FloatArray:
    """The engine's travel time of each journey (all, or those at ``rows``), seconds, departing at its time."""
    idx = np.arange(len(prepared)) if rows is None else rows
    o, d, when = prepared.origin, prepared.dest, prepared.depart
    return np.array([router.one_to_one(o[int(i)], d[int(i)], depart=when[int(i)]) for i in idx], dtype=float)


@dataclass(frozen=True)
class FittedModel:
    """A model fitted on some journeys: its fixed delay and how it predicts any journeys (observed-time scale)."""

    fixed_delay_s: float
    predict: Callable[[IntArray], FloatArray]
    """Rows of the prepared journeys -> predicted observed times, seconds (the delay added where it applies)."""
    details: dict[str, Any] = field(default_factory=dict)


Fit = Callable[[IntArray], FittedModel]
"""Training rows -> a fitted model."""


def band_delays(
    residual_s: FloatArray, attendance: npt.NDArray[np.bool_], band: IntArray, *, delay: str
) -> FloatArray:
    """The delay per time band that minimises the absolute error of attendance journeys (the median residual).

    A band with fewer than :data:`core.routing.profiles.MIN_BAND_JOURNEYS` journeys, or ``delay="constant"``, takes the
    median over all of them; without attendance journeys every delay is 0.
    """
    ok = attendance & np.isfinite(residual_s)
    out = np.full(len(TIME_BANDS), float(np.median(residual_s[ok])) if ok.any() else 0.0)
    if delay == "band":
        for b in range(len(TIME_BANDS)):
            in_band = ok & (band == b)
            if in_band.sum() >= MIN_BAND_JOURNEYS:
                out[b] = float(np.median(residual_s[in_band]))
    return out


def fixed_delay_model(router: Router, prepared: PreparedJourneys, *, delay: str = "band") -> Fit:
    """A profile as it is, with only the fixed delay fitted (on the training rows it is given)."""
    times = travel_times(router, prepared)
    attendance = prepared.journeys.is_attendance
    observed = prepared.journeys.observed_s

    def fit(train: IntArray) -> FittedModel:
        d = band_delays(observed[train] - times[train], attendance[train], prepared.band[train], delay=delay)
        applied = d[prepared.band] * attendance
        mean = float(applied[train][attendance[train]].mean()) if attendance[train].any() else 0.0
        return FittedModel(
            mean,
            lambda rows: times[rows] + applied[rows],
            {"delay_s": dict(zip(TIME_BANDS, d.round(1).tolist(), strict=True))},
        )

    return fit


@dataclass(frozen=True)
class AccuracyReport:
    """Held-out accuracy of one profile on observed journeys (module docstring)."""

    name: str
    n: int
    folds: int
    fixed_delay_s: float
    """Mean over folds of the delay fitted on each fold's training journeys."""
    fold_delays_s: tuple[float, ...]
    bias_s: float
    mae_s: float
    rmse_s: float
    median_abs_s: float
    spearman: float
    wasserstein_s: float
    by_distance: pd.DataFrame
    """``band, n, bias_s, mae_s`` by straight-line distance."""
    by_hour: pd.DataFrame
    """``hour, n, bias_s, mae_s`` by local hour of departure."""
    predicted_s: FloatArray
    """Each journey's held-out prediction (observed-time scale)."""
    n_unroutable: int = 0
    in_sample: bool = False
    """The profile was fitted to these very journeys: its figures here are in-sample, not a validation."""
    details: list[dict[str, Any]] = field(default_factory=list)
    """Each fold's fitted model details (the delays, a calibration's parameters), for provenance."""
    spread: dict[str, Any] = field(default_factory=dict)
    """The held-out distribution's scores (:func:`core.routing.spread.distribution_scores`), the point mass's
    (``point_`` keys) and the CRPS gained over the point, with its paired bootstrap CI."""

    def summary(self) -> dict[str, Any]:
        """The figures of ``summary.json`` (``n`` scored; ``n_unroutable`` dropped, the engine found no route)."""
        return {
            **{k: v for k, v in self.spread.items() if not k.endswith("_each_s")},
            "n": self.n,
            "fixed_delay_s": self.fixed_delay_s,
            "bias_s": self.bias_s,
            "mae_s": self.mae_s,
            "rmse_s": self.rmse_s,
            "median_abs_s": self.median_abs_s,
            "spearman": self.spearman,
            "wasserstein_s": self.wasserstein_s,
            "in_sample": self.in_sample,
            "n_unroutable": self.n_unroutable,
        }


def _breakdown(key: pd.Series, error: FloatArray, name: str) -> pd.DataFrame:
    frame = pd.DataFrame({name: key.to_numpy(), "error": error, "abs": np.abs(error)})
    out = frame.groupby(name, observed=True).agg(
        n=("error", "size"), bias_s=("error", "mean"), mae_s=("abs", "mean")
    )
    return out.reset_index()


def cross_validate(name: str, prepared: PreparedJourneys, fit: Fit) -> AccuracyReport:
    """Fit on k-1 date blocks, predict the k-th, for every k; score the held-out predictions (module docstring)."""
    predicted = np.full(len(prepared), np.nan)
    quantiles = np.full((len(prepared), len(LEVELS)), np.nan)
    observed = prepared.journeys.observed_s
    delays: list[float] = []
    details: list[dict[str, Any]] = []
    for f in range(prepared.k):
        test = np.flatnonzero(prepared.folds == f)
        train = np.flatnonzero(prepared.folds != f)
        model = fit(train)
        predicted[test] = model.predict(test)
        spread = fit_residuals(model.predict(train), observed[train])
        quantiles[test] = spread.quantiles(np.nan_to_num(predicted[test]))
        delays.append(model.fixed_delay_s)
        details.append(
            {"fold": f, "train": len(train), "test": len(test), **model.details, "spread_n": spread.n}
        )
    ok = np.isfinite(predicted)
    p, o = predicted[ok], observed[ok]
    error = p - o
    local = prepared.journeys.table["depart_time"].dt.tz_convert(LONDON_TZ)
    bands = pd.cut(pd.Series(prepared.crow_m / 1000), list(DISTANCE_BANDS_KM), right=False)
    band_text = bands.map(
        lambda b: f"{b.left:g}-{b.right:g} km" if np.isfinite(b.right) else f"{b.left:g}+ km"
    )
    return AccuracyReport(
        name=name,
        n=int(ok.sum()),
        folds=prepared.k,
        fixed_delay_s=float(np.mean(delays)),
        fold_delays_s=tuple(delays),
        bias_s=float(error.mean()),
        mae_s=float(np.abs(error).mean()),
        rmse_s=float(np.sqrt((error**2).mean())),
        median_abs_s=float(np.median(np.abs(error))),
        spearman=float(stats.spearmanr(p, o).statistic) if np.ptp(p) > 0 and np.ptp(o) > 0 else float("nan"),
        wasserstein_s=float(stats.wasserstein_distance(p, o)),
        by_distance=_breakdown(band_text[ok].astype(str), error, "band"),
        by_hour=_breakdown(local[ok].dt.hour, error, "hour"),
        predicted_s=predicted,
        n_unroutable=int((~ok).sum()),
        details=details,
        spread=_spread_scores(quantiles[ok], p, o),
    )


def _spread_scores(quantiles: FloatArray, predicted: FloatArray, observed: FloatArray) -> dict[str, Any]:
    """The distribution's and the point mass's scores, and the CRPS the distribution gains (paired CI)."""
    if len(observed) == 0:
        return {}
    dist, point = distribution_scores(quantiles, LEVELS, observed), point_scores(predicted, observed)
    gain = point.pop("crps_each_s") - dist.pop("crps_each_s")
    low, high = bootstrap_mean_ci(gain)
    return {
        **dist,
        **{f"point_{k}": v for k, v in point.items()},
        "crps_gain_s": float(gain.mean()),
        "crps_gain_ci95_s": [low, high],
    }


def noise_floor(travel_s: FloatArray, observed_s: FloatArray) -> tuple[int, float]:
    """(n, mean absolute deviation from the median, s) of observed times the engine puts under 60 s of travel."""
    short = observed_s[np.isfinite(travel_s) & (travel_s < NOISE_FLOOR_BELOW_S)]
    if len(short) == 0:
        return 0, float("nan")
    return len(short), float(np.mean(np.abs(short - np.median(short))))


def score_profile(
    engine: RoutingEngine, profile: str | Profile, prepared: PreparedJourneys, *, delay: str = "band"
) -> AccuracyReport:
    """Cross-validated accuracy of a profile as it is (only its fixed delay fitted per fold)."""
    router = engine.router(profile)
    report = cross_validate(router.profile.name, prepared, fixed_delay_model(router, prepared, delay=delay))
    fitted_to = getattr(router.profile, "fitted_to", None)
    return replace(report, in_sample=fitted_to == prepared.journeys.fingerprint)


def benchmark_document(
    prepared: PreparedJourneys, reports: list[AccuracyReport], floor: tuple[int, float]
) -> dict[str, Any]:
    """What ``summary.json`` of an observed-journeys benchmark holds (``profiles`` keys: ``summary()``)."""
    return {
        "data": prepared.journeys.description or prepared.journeys.source,
        "source": prepared.journeys.source,
        "journeys": len(prepared),
        "folds": prepared.k,
        "fold_sizes": np.bincount(prepared.folds, minlength=prepared.k).tolist(),
        "noise_floor": {
            "n": floor[0],
            "mean_abs_deviation_s": floor[1],
            "below_travel_s": NOISE_FLOOR_BELOW_S,
        },
        "profiles": {r.name: r.summary() for r in reports},
        "fold_delays_s": {r.name: list(r.fold_delays_s) for r in reports},
        "fold_details": {r.name: r.details for r in reports},
        "by_distance": {r.name: r.by_distance.to_dict(orient="records") for r in reports},
        "by_hour": {r.name: r.by_hour.to_dict(orient="records") for r in reports},
    }
