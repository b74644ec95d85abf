"""Calibration and its cross-validation: known speeds recovered, folds kept apart, too little data refused."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from core.clock import HOURS_PER_WEEK
from core.errors import CalibrationError
from core.io import read_profile
from core.routing.accuracy import (
    FittedModel,
    PreparedJourneys,
    cross_validate,
    fixed_delay_model,
    noise_floor,
    prepare_journeys,
    score_profile,
    travel_times,
)
from core.routing.engine import RoutingEngine
from core.routing.fit import fit_profile, profile_fit_model
from core.routing.journeys import ObservedJourneys
from core.routing.network import ROAD_CLASSES
from core.routing.profiles import TIME_BANDS, NetworkProfile, time_band_of_hour

# a made-up "true" profile: speeds per class, a junction delay and slower weekday PM peaks
TRUE_SPEED_KPH = np.array([80.0, 60.0, 50.0, 40.0])
TRUE_JUNCTION_S = 2.0
TRUE_PM_PEAK = 1.25  # travel takes 25% longer in the weekday PM peak
TRUE_DELAY_S = 100.0


def _true_profile() -> NetworkProfile:
    multiplier = np.where(time_band_of_hour() == TIME_BANDS.index("weekday_pm_peak"), TRUE_PM_PEAK, 1.0)
    return NetworkProfile(
        name="truth",
        description="test",
        speed_kph=TRUE_SPEED_KPH,
        junction_delay_s=TRUE_JUNCTION_S,
        offroad_speed_kph=10.0,
        hour_factor=np.tile(1 / multiplier, (len(ROAD_CLASSES), 1)).reshape(
            len(ROAD_CLASSES), HOURS_PER_WEEK
        ),
    )


def _synthetic_journeys(engine: RoutingEngine, n: int, *, noise_s: float, seed: int) -> PreparedJourneys:
    """Journeys between random London road nodes whose "observed" times the true profile drove, plus a delay."""
    rng = np.random.default_rng(seed)
    net = engine.net
    a = rng.integers(0, net.n_nodes, n)
    b = np.array([rng.choice(net.nodes_within_m(net.node_lat[i], net.node_lon[i], 4000)) for i in a])
    # a third in the weekday PM peak, a third at night, a third at any time: every band the test reads has data
    kind = np.arange(n) % 3
    minute = np.where(kind == 0, rng.integers(16 * 60, 19 * 60, n), rng.integers(0, 24 * 60, n))
    minute = np.where(kind == 1, rng.integers(0, 6 * 60, n), minute)
    day = rng.integers(0, 60, n)
    day = np.where(
        kind == 0, day // 7 * 7 + day % 5, day
    )  # 2009-03-02 is a Monday: PM-peak days are weekdays
    hours = pd.to_timedelta(minute, unit="min")
    days = pd.to_datetime("2009-03-02") + pd.to_timedelta(day, unit="D")
    depart = pd.Series(days + hours).dt.tz_localize(
        "Europe/London", nonexistent="shift_forward", ambiguous=False
    )
    depart = depart.dt.tz_convert("UTC")
    table = pd.DataFrame(
        {
            "journey_id": [f"j{i}" for i in range(n)],
            "origin_lat": net.node_lat[a],
            "origin_lon": net.node_lon[a],
            "dest_lat": net.node_lat[b],
            "dest_lon": net.node_lon[b],
            "depart_time": depart,
            "observed_s": 1.0,
            "includes": "attendance",
        }
    )
    prepared = prepare_journeys(engine, ObservedJourneys(table, "synthetic"), folds=4)
    truth = travel_times(engine.router(_true_profile()), prepared)
    observed = truth + TRUE_DELAY_S + rng.normal(0, noise_s, n) if noise_s else truth + TRUE_DELAY_S
    table["observed_s"] = np.maximum(observed, 1.0)
    return prepare_journeys(engine, ObservedJourneys(table, "synthetic"), folds=4)


def test_a_calibration_recovers_known_speeds(engine: RoutingEngine) -> None:
    prepared = _synthetic_journeys(engine, 1500, noise_s=5.0, seed=1)
    base = read_profile("blue-light-literature")
    assert isinstance(base, NetworkProfile)
    fit = fit_profile(engine, base, prepared, np.arange(len(prepared)), name="recovered")
    assert fit.profile.speed_kph is not None
    # motorways are rare on short London journeys: judge the three classes the journeys actually use
    np.testing.assert_allclose(fit.profile.speed_kph[1:], TRUE_SPEED_KPH[1:], rtol=0.05)
    assert fit.profile.junction_delay_s == pytest.approx(TRUE_JUNCTION_S, abs=0.4)
    pm = fit.parameters["time_band_multiplier"]["weekday_pm_peak"]
    assert pm == pytest.approx(TRUE_PM_PEAK, abs=0.05)
    assert fit.parameters["time_band_multiplier"]["night"] == pytest.approx(1.0, abs=0.05)
    assert fit.fixed_delay_s == pytest.approx(TRUE_DELAY_S, abs=8)
    # the fitted profile predicts the journeys about as well as the noise allows, the base profile does not
    fitted = cross_validate("fitted", prepared, profile_fit_model(engine, base, prepared, name="fitted"))
    literature = score_profile(engine, base, prepared)
    assert fitted.mae_s < 8 < literature.mae_s


def test_too_few_journeys_are_refused(engine: RoutingEngine) -> None:
    prepared = _synthetic_journeys(engine, 60, noise_s=0.0, seed=2)
    base = read_profile("blue-light-literature")
    assert isinstance(base, NetworkProfile)
    with pytest.raises(
        CalibrationError, match=r"60 journeys are too few to fit \d+ parameters.*nothing was fitted"
    ):
        fit_profile(engine, base, prepared, np.arange(len(prepared)))


def test_no_journey_is_scored_by_a_model_fitted_on_it(engine: RoutingEngine) -> None:
    prepared = _synthetic_journeys(engine, 200, noise_s=20.0, seed=3)
    seen: list[tuple[set[int], set[int]]] = []

    def spy(train: np.ndarray) -> FittedModel:
        fitted_on = {int(i) for i in train}

        def predict(rows: np.ndarray) -> np.ndarray:
            seen.append((fitted_on, {int(i) for i in rows}))
            return np.full(len(rows), 300.0)

        return FittedModel(0.0, predict)

    report = cross_validate("spy", prepared, spy)
    # each fold's model also predicts its own training rows, for the spread around them (core.routing.spread)
    spread_fits = [(f, rows) for f, rows in seen if rows == f]
    seen = [(f, rows) for f, rows in seen if rows != f]
    assert len(seen) == len(spread_fits) == prepared.k == 4
    scored = [i for _, rows in seen for i in rows]
    assert sorted(scored) == list(range(len(prepared)))  # every journey scored exactly once
    for fitted_on, rows in seen:
        assert not fitted_on & rows  # never by a model fitted on it
        days = {prepared.depart[i].date() for i in rows}
        assert not days & {prepared.depart[i].date() for i in fitted_on}  # nor on its days
    assert report.mae_s == pytest.approx(np.abs(300.0 - prepared.journeys.observed_s).mean())


def test_the_fixed_delay_is_fitted_on_the_training_folds_only(engine: RoutingEngine) -> None:
    prepared = _synthetic_journeys(engine, 400, noise_s=0.0, seed=4)
    router = engine.router(_true_profile())
    fold0 = prepared.folds == 0
    shifted = prepared.journeys.table.assign(
        observed_s=np.where(fold0, prepared.journeys.observed_s + 500, prepared.journeys.observed_s)
    )
    moved = PreparedJourneys(**{**prepared.__dict__, "journeys": ObservedJourneys(shifted, "shifted")})
    report = cross_validate("truth", moved, fixed_delay_model(router, moved, delay="constant"))
    # fold 0's own +500 s never reaches the delay it is scored with; the other folds' delays include it
    assert report.fold_delays_s[0] == pytest.approx(TRUE_DELAY_S, abs=1)
    assert all(
        d > TRUE_DELAY_S + 1 or d == pytest.approx(TRUE_DELAY_S, abs=1) for d in report.fold_delays_s[1:]
    )
    errors = report.predicted_s - moved.journeys.observed_s
    assert np.abs(errors[fold0]).mean() == pytest.approx(500, abs=2)


def test_band_delays_and_the_noise_floor(engine: RoutingEngine) -> None:
    prepared = _synthetic_journeys(engine, 1200, noise_s=0.0, seed=5)
    night = prepared.band == TIME_BANDS.index("night")
    table = prepared.journeys.table.assign(observed_s=prepared.journeys.observed_s + 60 * night)
    moved = PreparedJourneys(**{**prepared.__dict__, "journeys": ObservedJourneys(table, "night")})
    router = engine.router(_true_profile())
    band = cross_validate("band", moved, fixed_delay_model(router, moved, delay="band"))
    constant = cross_validate("constant", moved, fixed_delay_model(router, moved, delay="constant"))
    assert band.mae_s < 1 < constant.mae_s  # slower night turnout is a delay, not a slower engine
    travel = travel_times(router, moved)
    n, spread = noise_floor(travel, moved.journeys.observed_s)
    short = moved.journeys.observed_s[travel < 60]
    assert n == len(short) and spread == pytest.approx(np.mean(np.abs(short - np.median(short))))


def test_a_fit_that_does_not_converge_says_so(engine: RoutingEngine, monkeypatch: pytest.MonkeyPatch) -> None:
    prepared = _synthetic_journeys(engine, 300, noise_s=5.0, seed=6)
    base = read_profile("blue-light-literature")
    assert isinstance(base, NetworkProfile)

    class Stalled:  # what scipy returns when it runs out of evaluations
        success = False
        message = "The maximum number of function evaluations is exceeded."
        x = np.zeros(1)

    monkeypatch.setattr("core.routing.fit.optimize.least_squares", lambda *a, **k: Stalled())
    with pytest.raises(CalibrationError, match=r"did not converge .*maximum number.*nothing was fitted"):
        fit_profile(engine, base, prepared, np.arange(len(prepared)))
