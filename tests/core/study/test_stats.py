from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from core.study.stats import bootstrap_mean_ci, compare, wasserstein

A = np.array([396.0, 512, 288, 441, 605, 350, 377, 468, 290, 520])
B = np.array([205.0, 180, 240, 150, 310, 199, 220, 160, 175, 260])


def test_t_tests_match_scipy_on_fixed_data() -> None:
    c = compare(A, B)
    paired = sps.ttest_rel(A, B)
    welch = sps.ttest_ind(A, B, equal_var=False)
    assert (c.paired_t, c.paired_p) == pytest.approx((paired.statistic, paired.pvalue))
    assert (c.welch_t, c.welch_p) == pytest.approx((welch.statistic, welch.pvalue))
    assert c.n == 10 and c.mean_a_s == pytest.approx(A.mean()) and c.mean_b_s == pytest.approx(B.mean())
    # hand-checked: (4247 - 2099) / 10 = 214.8 s
    assert c.mean_a_s - c.mean_b_s == pytest.approx(214.8)


def test_the_studys_test_and_the_signed_rank_test_match_scipy() -> None:
    c = compare(A, B)
    student = sps.ttest_ind(A, B)  # pooled variances: what the study's t and p pairs back-solve to
    assert (c.student_t, c.student_p) == pytest.approx((student.statistic, student.pvalue), rel=1e-9)
    assert c.wilcoxon_p == pytest.approx(sps.wilcoxon(A - B).pvalue)
    low, high = sps.ttest_rel(A, B).confidence_interval(0.95)
    assert c.paired_ci95_s == pytest.approx((low, high))
    assert c.paired_ci95_s[0] < c.mean_difference_s < c.paired_ci95_s[1]


def test_the_bootstrap_ci_is_seeded_and_shrinks_with_more_calls() -> None:
    rng = np.random.default_rng(5)
    small, large = rng.normal(150, 80, 100), rng.normal(150, 80, 10_000)
    assert bootstrap_mean_ci(small, seed=1) == bootstrap_mean_ci(small, seed=1)
    assert bootstrap_mean_ci(small, seed=1) != bootstrap_mean_ci(small, seed=2)
    lo, hi = bootstrap_mean_ci(small, seed=1)
    assert lo < small.mean() < hi
    width_small, (lo_l, hi_l) = hi - lo, bootstrap_mean_ci(large, seed=1)
    assert hi_l - lo_l < width_small / 5  # about 1/sqrt(100) as wide
    # the percentile interval agrees with the t interval on near-normal data
    t_low, t_high = sps.ttest_1samp(large, 0).confidence_interval(0.95)
    assert (lo_l, hi_l) == pytest.approx((t_low, t_high), abs=0.3)
    assert np.isnan(bootstrap_mean_ci([1.0])[0])


def test_pairs_with_missing_values_are_dropped() -> None:
    c = compare(np.r_[A, np.nan, 100], np.r_[B, 50, np.inf])
    assert c.n == 10 and c.paired_t == pytest.approx(sps.ttest_rel(A, B).statistic)
    assert np.isnan(compare([1.0], [2.0]).paired_p)


def test_wasserstein_matches_scipy_and_a_hand_case() -> None:
    assert wasserstein(A, B) == pytest.approx(sps.wasserstein_distance(A, B))
    assert wasserstein([0.0, 10.0], [5.0, 15.0]) == pytest.approx(5.0)  # every unit of mass moves 5
    assert wasserstein([1.0, np.nan], [1.0]) == 0.0


def test_auction_kpis_over_category_a_calls_with_a_bidder() -> None:
    import pandas as pd

    from core.study.calls import auction_kpis

    results = pd.DataFrame(
        {
            "category": ["red1", "red2", "red2", "green3"],
            "historical_travel_s": [600.0, 300.0, 900.0, 100.0],
            "winner_travel_s": [200.0, 400.0, float("inf"), 50.0],
            "n_bidders": [3, 2, 0, 4],
            "different": [True, False, True, True],
        }
    )
    k = auction_kpis(results)
    assert (k.calls, k.category_a, k.with_bidder) == (4, 3, 2)
    assert k.historical.mean_s == 450.0 and k.auction.mean_s == 300.0
    assert k.historical.within_target == 0.5 and k.auction.within_target == 1.0
    assert k.share_different == 0.5
    assert auction_kpis(results.iloc[:0]).calls == 0


def test_the_bootstrap_is_the_same_whatever_its_batches(monkeypatch: pytest.MonkeyPatch) -> None:
    import core.bootstrap

    x = np.random.default_rng(3).normal(300, 60, 4_001)
    whole = bootstrap_mean_ci(x, seed=4)
    monkeypatch.setattr(
        core.bootstrap, "DRAWS_AT_ONCE", 4_001 * 7
    )  # 7 resamples a batch, not all 2,000 at once
    assert bootstrap_mean_ci(x, seed=4) == whole
