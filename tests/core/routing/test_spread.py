"""The engine's spread: residual quantiles fitted by band of the prediction, and their scores (issue 35)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.errors import ConfigError
from core.routing.spread import (
    LEVELS,
    ResidualModel,
    check_levels,
    distribution_scores,
    fit_residuals,
    point_scores,
)


def journeys(n: int, seed: int, *, spread: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Predictions of 60-1,200 s and observations around them, normal with a sd of 10% of the prediction + 20 s."""
    rng = np.random.default_rng(seed)
    predicted = rng.uniform(60, 1200, n)
    return predicted, predicted + rng.normal(0.0, spread * (20 + 0.1 * predicted))


def test_known_quantiles_are_recovered() -> None:
    """Drawn from a known distribution whose spread grows with the journey, the fitted quantiles find it."""
    predicted, observed = journeys(60_000, 1)
    model = fit_residuals(predicted, observed)
    assert len(model.n) == 6 and sum(model.n) == 60_000
    at = np.array([150.0, 600.0, 1100.0])
    got = model.quantiles(at, [0.1, 0.5, 0.9])
    z = 1.2816  # the normal's 90th centile
    band_mid = np.array([(lo + hi) / 2 for lo, hi in _band_ranges(model, at)])
    sd = 20 + 0.1 * band_mid  # the model is constant within a band: compare at the band's middle
    want = np.stack([at - z * sd, at, at + z * sd], axis=1)
    # within a tenth of the band's own sd plus the in-band variation of the truth
    tolerance = (
        0.1 * sd[:, None] + 0.1 * z * np.array([hi - lo for lo, hi in _band_ranges(model, at)])[:, None] / 2
    )
    assert np.all(np.abs(got - want) <= tolerance)


def _band_ranges(model: ResidualModel, at: np.ndarray) -> list[tuple[float, float]]:
    edges = [60.0, *model.edges_s, 1200.0]
    return [(edges[b], edges[b + 1]) for b in model.band_of(at)]


def test_held_out_journeys_are_calibrated_and_a_halved_spread_is_not() -> None:
    """The PIT of held-out journeys is uniform for the true spread; fitted to half of it, the test sees it."""
    train_p, train_y = journeys(20_000, 2)
    test_p, test_y = journeys(5_000, 3)
    right = fit_residuals(train_p, train_y)
    good = distribution_scores(right.quantiles(test_p), right.levels, test_y)
    assert good["pit_ks"] < 0.03
    assert 0.77 <= good["coverage_80"] <= 0.83 and 0.47 <= good["coverage_50"] <= 0.53
    narrow = fit_residuals(*journeys(20_000, 2, spread=0.5))
    bad = distribution_scores(narrow.quantiles(test_p), narrow.levels, test_y)
    assert bad["pit_ks"] > 0.1 and bad["coverage_80"] < 0.6
    assert bad["crps_s"] > good["crps_s"]


def test_a_distribution_beats_its_point_and_a_point_is_a_point_mass() -> None:
    p, y = journeys(5_000, 4)
    model = fit_residuals(*journeys(20_000, 5))
    dist, point = distribution_scores(model.quantiles(p), model.levels, y), point_scores(p, y)
    assert point["crps_s"] == pytest.approx(np.abs(p - y).mean())  # a point's CRPS is its absolute error
    assert point["coverage_80"] == 0.0 and point["pit_ks"] > 0.4
    assert dist["crps_s"] < point["crps_s"]
    assert dist["w1_sampled_s"] < point["w1_sampled_s"]
    assert dist["median_mae_s"] == pytest.approx(point["crps_s"], rel=0.02)  # the median is the point here


def test_the_chance_of_arriving_in_time_rises_with_the_time_allowed() -> None:
    model = fit_residuals(*journeys(20_000, 6))
    chances = [float(model.within(np.array([480.0]), limit)[0]) for limit in (300, 420, 480, 540, 700)]
    assert chances == sorted(chances) and chances[0] < 0.05 and 0.4 < chances[2] < 0.6 and chances[-1] > 0.95


def test_a_drive_is_looked_up_beside_the_fixed_delay_its_journeys_carried() -> None:
    """Fitted on journeys with 150 s of turnout in them, a drive timed at 330 s spreads as those of 480 s did."""
    predicted, observed = journeys(20_000, 6)
    plain, with_delay = fit_residuals(predicted, observed), fit_residuals(predicted, observed, offset_s=150.0)
    drive = with_delay.travel_quantiles(np.array([330.0]), [0.1, 0.5, 0.9])
    np.testing.assert_allclose(drive + 150.0, plain.quantiles(np.array([480.0]), [0.1, 0.5, 0.9]))
    assert ResidualModel.from_dict(with_delay.to_dict(), "x").offset_s == 150.0


def test_a_stored_model_reads_back_and_a_broken_one_is_refused() -> None:
    model = fit_residuals(*journeys(5_000, 7))
    assert ResidualModel.from_dict(model.to_dict(), "p.json, field 'spread'") == model
    doc = model.to_dict()
    doc["residual_s"] = doc["residual_s"][:-1]
    with pytest.raises(ConfigError, match=re.escape("p.json, field 'spread': 5 bands need 4 edges")):
        ResidualModel.from_dict(doc, "p.json, field 'spread'")
    doc = model.to_dict()
    doc["residual_s"][0] = doc["residual_s"][0][::-1]
    with pytest.raises(ConfigError, match="must not decrease"):
        ResidualModel.from_dict(doc, "p.json, field 'spread'")
    with pytest.raises(ConfigError, match="not a residual model"):
        ResidualModel.from_dict({"levels": [0.5]}, "p.json, field 'spread'")


def test_few_journeys_make_fewer_bands() -> None:
    model = fit_residuals(*journeys(450, 8))
    assert len(model.n) == 2 and sum(model.n) == 450
    assert dataclasses.replace(model).levels == LEVELS


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), max_size=12))
def test_any_quantile_list_gives_sorted_quantiles_or_our_error(levels: list[float]) -> None:
    model = fit_residuals(*journeys(1_000, 9))
    try:
        checked = check_levels(levels)
    except ConfigError as err:
        assert str(err).startswith("--quantiles ")
        return
    q = model.quantiles(np.array([100.0, 500.0, 1000.0]), checked)
    assert q.shape == (3, len(checked)) and np.all(np.diff(q, axis=1) >= 0) and np.all(q >= 0)
