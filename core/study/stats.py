"""Statistics for comparing response times: t-tests, the signed-rank test, a bootstrap CI, Wasserstein distance.

Which test: the historical and the auction time of an experiment belong to the same calls, so the primary test
is the *paired* two-tailed t-test (``scipy.stats.ttest_rel``). Beside it:

- Student's pooled two-sample t-test (``ttest_ind``, equal variances): the study's. Its t and p pairs back-solve
  to about 198 degrees of freedom, i.e. 100 + 100 calls compared as two independent samples;
- Welch's unequal-variance two-sample test (``ttest_ind(equal_var=False)``);
- the Wilcoxon signed-rank test (``wilcoxon``) on the paired differences, which assumes no normality;
- a bootstrap 95% CI of the mean difference (percentile method, resampling calls, seeded) and the t-based one.

All use only pairs where both times are finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import stats

from core.bootstrap import BOOTSTRAP_RESAMPLES, bootstrap_mean_ci

__all__ = ["BOOTSTRAP_RESAMPLES", "Comparison", "bootstrap_mean_ci", "compare", "wasserstein"]

_NAN = float("nan")


@dataclass(frozen=True)
class Comparison:
    """Historical (a) vs auction (b) response times over the same calls, seconds."""

    n: int
    mean_a_s: float
    mean_b_s: float
    paired_t: float
    paired_p: float
    welch_t: float
    welch_p: float
    paired_ci95_s: tuple[float, float] = (_NAN, _NAN)
    """95% confidence interval of the mean of ``a - b`` (Student's t on the paired differences)."""
    student_t: float = _NAN
    student_p: float = _NAN
    wilcoxon_p: float = _NAN
    mean_difference_ci95_s: tuple[float, float] = (_NAN, _NAN)
    """Bootstrap (percentile) 95% confidence interval of the mean of ``a - b``."""

    @property
    def mean_difference_s(self) -> float:
        """Mean of ``a - b``: the auction's mean gain."""
        return self.mean_a_s - self.mean_b_s


def compare(a: npt.ArrayLike, b: npt.ArrayLike, *, seed: int = 0) -> Comparison:
    """Paired, Student and Welch two-tailed t-tests, the signed-rank test and CIs of ``a`` against ``b``.

    >>> c = compare([400, 420, 380, 410], [200, 190, 230, 180])
    >>> c.n, round(c.mean_a_s), round(c.mean_b_s), c.paired_p < 0.01, c.student_p < 0.01
    (4, 402, 200, True, True)
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2:
        return Comparison(
            len(x),
            float(np.mean(x)) if len(x) else _NAN,
            float(np.mean(y)) if len(y) else _NAN,
            _NAN,
            _NAN,
            _NAN,
            _NAN,
        )
    paired = stats.ttest_rel(x, y)
    welch = stats.ttest_ind(x, y, equal_var=False)
    student = stats.ttest_ind(x, y)
    ci = paired.confidence_interval(0.95)
    d = x - y
    return Comparison(
        n=len(x),
        mean_a_s=float(x.mean()),
        mean_b_s=float(y.mean()),
        paired_t=float(paired.statistic),
        paired_p=float(paired.pvalue),
        welch_t=float(welch.statistic),
        welch_p=float(welch.pvalue),
        paired_ci95_s=(float(ci.low), float(ci.high)),
        student_t=float(student.statistic),
        student_p=float(student.pvalue),
        wilcoxon_p=float(stats.wilcoxon(d).pvalue) if np.any(d != 0) else 1.0,
        mean_difference_ci95_s=bootstrap_mean_ci(d, seed=seed),
    )


def wasserstein(observed: npt.ArrayLike, estimated: npt.ArrayLike) -> float:
    """The first Wasserstein (earth mover's) distance between two samples, in their unit (seconds)."""
    x, y = np.asarray(observed, dtype=float), np.asarray(estimated, dtype=float)
    return float(stats.wasserstein_distance(x[np.isfinite(x)], y[np.isfinite(y)]))
