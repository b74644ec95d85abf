"""How sure the engine is: the distribution of real journeys' times around its prediction, and how it is scored.

A point prediction that minimises absolute error is narrower than real journeys (issue 35): what a dispatcher needs
is the chance of arriving in time, so each prediction gets a distribution. :class:`ResidualModel` is the simplest
one a planner can check: the empirical quantiles of observed − predicted seconds within bands of the prediction
(a piecewise-constant quantile regression on the predicted time), so the spread may grow with the journey as
Budge, Ingolfsson and Zerom found it does for ambulances. It is fitted on training journeys only and scored on
held-out ones (:func:`core.routing.accuracy.cross_validate`).

Scores (:func:`distribution_scores`), each over held-out journeys:

- ``crps_s``: the continuous ranked probability score, from the quantiles (twice the mean pinball loss over the
  levels); a point prediction's CRPS is its absolute error, so the two compare directly;
- ``coverage_80`` / ``coverage_50``: the share of journeys inside the 10–90% / 25–75% interval;
- ``pit_ks``: the Kolmogorov–Smirnov distance of the probability integral transform (each journey's predicted
  CDF at its observed time) from uniform: 0 for a calibrated distribution;
- ``w1_sampled_s``: the Wasserstein distance between one sample per journey and the observations;
- ``median_mae_s`` / ``median_spearman``: the distribution's median as a point prediction.

A point prediction is scored as a point mass (:func:`point_scores`): its intervals hold only exact hits.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.arrays import FloatArray
from core.errors import ConfigError

__all__ = [
    "LEVELS",
    "ResidualModel",
    "check_levels",
    "distribution_scores",
    "fit_residuals",
    "point_scores",
]

LEVELS: tuple[float, ...] = tuple(np.round(np.arange(0.005, 1.0, 0.01), 3).tolist())
"""The quantile levels a fitted model keeps (0.5%, 1.5%, ..., 99.5%): fine enough for the 10-90% interval and
the CRPS, coarse enough to store in a profile file."""

BANDS = 6
"""Bands of the predicted time, each holding about the same number of training journeys."""

MIN_PER_BAND = 200
"""Fewer training journeys than this in a band: fewer bands (a quantile at 0.5% needs a few hundred)."""


def check_levels(levels: Sequence[float], option: str = "quantiles") -> tuple[float, ...]:
    """``levels`` as a sorted tuple, each strictly between 0 and 1.

    Raises
    ------
    ConfigError
        Naming ``option``, for a level outside (0, 1), repeated, unsorted, or none at all.
    """
    values = tuple(float(x) for x in levels)
    problem = None
    if not values:
        problem = "give at least one level"
    elif not all(0.0 < x < 1.0 for x in values):
        problem = "each level lies strictly between 0 and 1"
    elif any(b <= a for a, b in itertools.pairwise(values)):
        problem = "the levels must be sorted and distinct"
    if problem:
        msg = f"--{option} {','.join(f'{x:g}' for x in values)}: {problem}"
        raise ConfigError(msg)
    return values


@dataclass(frozen=True)
class ResidualModel:
    """Quantiles of observed − predicted seconds, per band of the predicted time (module docstring)."""

    edges_s: tuple[float, ...]
    """The predicted times between bands (one fewer than the bands)."""
    levels: tuple[float, ...]
    residual_s: tuple[tuple[float, ...], ...]
    """Per band, the residual's quantile at each level (non-decreasing)."""
    n: tuple[int, ...]
    """Training journeys per band."""
    offset_s: float = 0.0
    """The fixed delay (call handling and turnout) inside the journeys' predictions: :meth:`travel_quantiles`
    looks a travel-only prediction up at travel + offset and takes the offset off again."""

    def band_of(self, predicted_s: FloatArray) -> np.ndarray:
        """Each prediction's band."""
        return np.searchsorted(np.asarray(self.edges_s), np.asarray(predicted_s, dtype=float), side="right")

    def quantiles(self, predicted_s: FloatArray, levels: Sequence[float] | None = None) -> FloatArray:
        """The predicted time's quantiles at ``levels`` (default: the model's), one row per prediction (s).

        Never below 0 s: a journey takes no negative time.
        """
        table = np.asarray(self.residual_s)
        if levels is not None:
            table = np.array([np.interp(levels, self.levels, row) for row in table])
        p = np.asarray(predicted_s, dtype=float)
        out: FloatArray = np.maximum(p[:, None] + table[self.band_of(p)], 0.0)
        return out

    def travel_quantiles(self, travel_s: FloatArray, levels: Sequence[float] | None = None) -> FloatArray:
        """The quantiles of a drive the engine times at ``travel_s`` (no call handling or turnout in it)."""
        t = np.asarray(travel_s, dtype=float)
        out: FloatArray = np.maximum(self.quantiles(t + self.offset_s, levels) - self.offset_s, 0.0)
        return out

    def within(self, travel_s: FloatArray, limit_s: float) -> FloatArray:
        """The chance that a drive the engine times at ``travel_s`` takes at most ``limit_s`` seconds."""
        t = np.asarray(travel_s, dtype=float)
        return _cdf_at(self.travel_quantiles(t), self.levels, np.full(len(t), float(limit_s)))

    def to_dict(self) -> dict[str, Any]:
        """As stored in a profile file."""
        return {
            "kind": "residual quantiles by band of the predicted time",
            "edges_s": list(self.edges_s),
            "levels": list(self.levels),
            "residual_s": [list(r) for r in self.residual_s],
            "n": list(self.n),
            "offset_s": self.offset_s,
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], where: str) -> ResidualModel:
        """Read one back (:meth:`to_dict`).

        Raises
        ------
        ConfigError
            Naming ``where`` (the file and field), for a table of the wrong shape or quantiles that decrease.
        """
        try:
            levels = check_levels(doc["levels"], "levels")
            rows = tuple(tuple(float(x) for x in r) for r in doc["residual_s"])
            edges = tuple(float(x) for x in doc["edges_s"])
            n = tuple(int(x) for x in doc["n"])
            offset = float(doc.get("offset_s", 0.0))
        except (KeyError, TypeError, ValueError, ConfigError) as err:
            msg = f"{where}: not a residual model ({err})"
            raise ConfigError(msg) from err
        problem = None
        if len(rows) != len(edges) + 1 or len(n) != len(rows):
            problem = f"{len(rows)} bands need {len(rows) - 1} edges and {len(rows)} counts"
        elif any(len(r) != len(levels) for r in rows):
            problem = f"each band needs one quantile per level ({len(levels)})"
        elif any(np.any(np.diff(r) < 0) for r in rows) or np.any(np.diff(edges) <= 0):
            problem = "quantiles and edges must not decrease"
        if problem:
            msg = f"{where}: {problem}"
            raise ConfigError(msg)
        return cls(edges, levels, rows, n, offset)


def fit_residuals(
    predicted_s: FloatArray,
    observed_s: FloatArray,
    *,
    bands: int = BANDS,
    levels: Sequence[float] = LEVELS,
    offset_s: float = 0.0,
) -> ResidualModel:
    """The empirical residual quantiles in ``bands`` bands of equal count of the predicted time.

    Journeys with no prediction are left out; fewer bands are used when a band would hold fewer than
    :data:`MIN_PER_BAND` journeys (one band at least).
    """
    p, y = np.asarray(predicted_s, dtype=float), np.asarray(observed_s, dtype=float)
    ok = np.isfinite(p) & np.isfinite(y)
    p, r = p[ok], y[ok] - p[ok]
    k = max(1, min(bands, len(p) // MIN_PER_BAND))
    edges = np.unique(np.quantile(p, np.arange(1, k) / k)) if k > 1 and len(p) else np.array([])
    band = np.searchsorted(edges, p, side="right")
    rows, counts = [], []
    for b in range(len(edges) + 1):
        mine = r[band == b]
        rows.append(tuple(np.quantile(mine, levels).tolist()) if len(mine) else tuple(0.0 for _ in levels))
        counts.append(len(mine))
    return ResidualModel(tuple(edges.tolist()), tuple(levels), tuple(rows), tuple(counts), float(offset_s))


def _cdf_at(q: FloatArray, levels: Sequence[float], y: FloatArray) -> FloatArray:
    """Each row's CDF (quantiles ``q`` at ``levels``) at its ``y``: 0 below the lowest quantile, 1 above the top."""
    return np.array([np.interp(v, row, levels, left=0.0, right=1.0) for v, row in zip(y, q, strict=True)])


def _at_level(q: FloatArray, levels: Sequence[float], tau: float | FloatArray) -> FloatArray:
    """Each row's quantile at ``tau`` (one level for all rows, or one a row), linear between ``levels``."""
    taus = np.broadcast_to(np.asarray(tau, dtype=float), (len(q),))
    return np.array([np.interp(a, levels, row) for a, row in zip(taus, q, strict=True)])


def distribution_scores(
    quantiles_s: FloatArray, levels: Sequence[float], observed_s: FloatArray, *, seed: int = 0
) -> dict[str, Any]:
    """The scores of the module docstring for predicted quantiles (one row a journey) against observations.

    ``crps_each_s`` is each journey's CRPS, for a paired comparison.
    """
    q, y, tau = np.asarray(quantiles_s, dtype=float), np.asarray(observed_s, dtype=float), np.asarray(levels)
    u = y[:, None] - q
    crps = 2.0 * np.mean(u * (tau[None, :] - (u < 0)), axis=1)
    lo80, hi80, lo50, hi50, median = (_at_level(q, levels, a) for a in (0.1, 0.9, 0.25, 0.75, 0.5))
    pit = _cdf_at(q, levels, y)
    sample = _at_level(q, levels, np.random.default_rng(seed).random(len(y)))
    # here, not at the top: every worker imports this module, and scipy.stats would add 0.4 s to its start
    from scipy import stats

    return {
        "crps_s": float(crps.mean()),
        "median_mae_s": float(np.abs(median - y).mean()),
        "median_spearman": float(stats.spearmanr(median, y).statistic) if len(y) > 2 else float("nan"),
        "coverage_80": float(np.mean((lo80 <= y) & (y <= hi80))),
        "coverage_50": float(np.mean((lo50 <= y) & (y <= hi50))),
        "pit_ks": float(stats.kstest(pit, "uniform").statistic),
        "w1_sampled_s": float(stats.wasserstein_distance(sample, y)),
        "crps_each_s": crps,
    }


def point_scores(predicted_s: FloatArray, observed_s: FloatArray) -> dict[str, Any]:
    """The same scores for a point prediction, scored as a point mass (module docstring)."""
    p, y = np.asarray(predicted_s, dtype=float), np.asarray(observed_s, dtype=float)
    hit = p == y
    pit = np.where(y > p, 1.0, np.where(hit, 0.5, 0.0))
    from scipy import stats  # as in distribution_scores

    return {
        "crps_s": float(np.abs(p - y).mean()),
        "coverage_80": float(hit.mean()),
        "coverage_50": float(hit.mean()),
        "pit_ks": float(stats.kstest(pit, "uniform").statistic),
        "w1_sampled_s": float(stats.wasserstein_distance(p, y)),
        "crps_each_s": np.abs(p - y),
    }
