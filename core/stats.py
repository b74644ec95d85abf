"""Statistics for comparing response times: two-tailed t-tests and the Wasserstein distance.

Which t-test: the historical and the auction time of an experiment belong to the same calls, so the primary test
is the *paired* two-tailed t-test (``scipy.stats.ttest_rel``); Welch's unequal-variance test
(``ttest_ind(equal_var=False)``) is reported beside it because it is what comparing two samples of means, as the
study's tables do, amounts to. Both use only pairs where both times are finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import stats

__all__ = ["Comparison", "compare", "wasserstein"]


@dataclass(frozen=True)
class Comparison:
    """Historical vs auction response times over the same calls."""

    n: int
    mean_a_s: float
    mean_b_s: float
    paired_t: float
    paired_p: float
    welch_t: float
    welch_p: float
    paired_ci95_s: tuple[float, float] = (float("nan"), float("nan"))
    """95% confidence interval of the mean of ``a - b`` (Student's t on the paired differences)."""


def compare(a: npt.ArrayLike, b: npt.ArrayLike) -> Comparison:
    """Two-tailed paired and Welch t-tests of ``a`` against ``b`` (module docstring).

    >>> c = compare([400, 420, 380, 410], [200, 190, 230, 180])
    >>> c.n, round(c.mean_a_s), round(c.mean_b_s), c.paired_p < 0.01
    (4, 402, 200, True)
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2:
        nan = float("nan")
        return Comparison(len(x), float(np.mean(x)) if len(x) else nan, float(np.mean(y)) if len(y) else nan,
                          nan, nan, nan, nan)  # fmt: skip
    paired = stats.ttest_rel(x, y)
    welch = stats.ttest_ind(x, y, equal_var=False)
    ci = paired.confidence_interval(0.95)
    return Comparison(
        n=len(x),
        mean_a_s=float(x.mean()),
        mean_b_s=float(y.mean()),
        paired_t=float(paired.statistic),
        paired_p=float(paired.pvalue),
        welch_t=float(welch.statistic),
        welch_p=float(welch.pvalue),
        paired_ci95_s=(float(ci.low), float(ci.high)),
    )


def wasserstein(observed: npt.ArrayLike, estimated: npt.ArrayLike) -> float:
    """The first Wasserstein (earth mover's) distance between two samples, in their unit (seconds)."""
    x, y = np.asarray(observed, dtype=float), np.asarray(estimated, dtype=float)
    return float(stats.wasserstein_distance(x[np.isfinite(x)], y[np.isfinite(y)]))
