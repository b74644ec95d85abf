"""A bootstrap confidence interval of a mean: plain numpy, so that every layer may use it.

:mod:`core.study.stats` gives it beside the t-tests; the routing engine's accuracy report uses it for the paired
CRPS gain (:mod:`core.routing.accuracy`), below the study in the layering (``tests/test_layering.py``).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["BOOTSTRAP_RESAMPLES", "DRAWS_AT_ONCE", "bootstrap_mean_ci"]

BOOTSTRAP_RESAMPLES = 2000
"""Resamples of a bootstrap confidence interval."""

_NAN = float("nan")

DRAWS_AT_ONCE = 8_000_000
"""Bootstrap draws made at once (:func:`bootstrap_mean_ci`): 128 MB of indices and as much of values."""


def bootstrap_mean_ci(
    values: npt.ArrayLike, *, seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float]:
    """Percentile bootstrap 95% CI of the mean of ``values`` (NaN, NaN with fewer than 2 values).

    Resampled in batches of 8 million draws (about 130 MB), so that a year of calls (440,000) needs no more; the
    draws, and so the interval, are the same whatever the batch.

    >>> lo, hi = bootstrap_mean_ci(np.arange(100.0), seed=1)
    >>> 43 < lo < 49.5 < hi < 56
    True
    """
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return _NAN, _NAN
    rng = np.random.default_rng(seed)
    batch = max(1, min(resamples, DRAWS_AT_ONCE // len(x)))
    means = np.empty(resamples)
    for start in range(0, resamples, batch):
        k = min(batch, resamples - start)
        means[start : start + k] = x[rng.integers(0, len(x), size=(k, len(x)))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)
