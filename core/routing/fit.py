"""Calibrating a network profile to observed journeys.

The fitted model of a journey ``j`` along its route (the arcs the profile's own router takes):

``predicted_j = d[band_j]·attendance_j + m[band_j]·Σ_class km_j,class·pace_class + δ·junctions_j + q·offroad_m_j``

- ``pace_class`` (s/km): one speed per road class, *not* tied to the speed limit. On LFB journeys a speed
  proportional to the limit ranks journeys worse than one speed per class (20 mph zones hardly slow a fire
  engine, and a 40 mph road is not a third faster than a 30 mph one under blue lights). Motorways are held at
  least as fast as A roads (their pace is the A-road pace × a ratio in [0.5, 1]): London journeys use so little
  motorway (about 2% of the LFB route length) that a free motorway speed is fitted to noise;
- ``m[band]``: a multiplier per time-of-day band (:data:`core.routing.profiles.TIME_BANDS`; ``weekday_day`` is 1),
  fitted only where the training journeys hold at least :data:`core.routing.profiles.MIN_BAND_JOURNEYS` of the band;
  other bands keep 1;
- ``δ`` (s): the time lost at each junction passed (a node joining three or more roads), so that a route
  through many side streets costs more than its length alone says;
- ``q`` (s/m): the off-road legs between each point and its nearest road node (1 / the off-road speed);
- ``d[band]`` (s): the fixed delay of attendance journeys (call handling + turnout), one per band as ``m`` is,
  fitted but never part of the profile. Turnout is slower at night (crews rest), and a fit without a delay per
  band puts that into night-time *driving* speeds.

Because the route depends on the speeds, the fit alternates: route every training journey with the current
profile, decompose each route into km per class and junctions, fit the parameters (a robust least-squares fit,
``soft_l1`` with a 10 s scale, close to least absolute error since MAE is the target), build the profile, and
route again, until no parameter moves by more than 0.5% (at most :data:`MAX_ROUNDS` rounds).

The fitted profile is written with its provenance (data, folds, date, cross-validated figures) by the CLI.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from core.arrays import FloatArray, IntArray
from core.errors import CalibrationError
from core.routing.accuracy import Fit, FittedModel, PreparedJourneys, travel_times
from core.routing.engine import NetworkRouter, RoutingEngine
from core.routing.network import ROAD_CLASSES
from core.routing.profiles import MIN_BAND_JOURNEYS, TIME_BANDS, NetworkProfile, time_band_of_hour

__all__ = [
    "MAX_ROUNDS",
    "ProfileFit",
    "derivation",
    "fit_profile",
    "profile_fit_model",
]

logger = logging.getLogger(__name__)


MAX_ROUNDS = 5
"""Route-and-fit rounds at most (the fit usually settles in 2-3)."""

MIN_JOURNEYS_PER_PARAMETER = 20
"""Fewer training journeys than this per free parameter is too few to fit (the fit refuses)."""

_PACE_BOUNDS_S_PER_KM = (3600 / 150, 3600 / 5)  # 5-150 km/h
_OFFROAD_BOUNDS_S_PER_M = (3.6 / 60, 3.6 / 2)  # 2-60 km/h
_JUNCTION_BOUNDS_S = (0.0, 30.0)
_DELAY_BOUNDS_S = (0.0, 900.0)
_BAND_BOUNDS = (0.5, 2.0)
_MOTORWAY_RATIO_BOUNDS = (0.5, 1.0)  # motorway pace / A-road pace: motorways at least as fast as A roads


@dataclass(frozen=True)
class _Routes:
    """Each journey's route under one profile, decomposed into what the model prices."""

    km: FloatArray  # (n, n_classes)
    junctions: FloatArray  # (n,)


def _decompose(router: NetworkRouter, prepared: PreparedJourneys, rows: IntArray) -> _Routes:
    net = router.net
    junction = net.node_is_junction
    km = np.zeros((len(rows), len(ROAD_CLASSES)))
    junctions = np.zeros(len(rows))
    o, d, when = prepared.origin, prepared.dest, prepared.depart
    for k, i in enumerate(rows):
        arcs = router.path_arcs(o[int(i)], d[int(i)], depart=when[int(i)])
        np.add.at(km[k], net.arc_class[arcs], net.arc_length_m[arcs] / 1000)
        junctions[k] = junction[net.arc_head[arcs]].sum()
    return _Routes(km, junctions)


@dataclass(frozen=True)
class ProfileFit:
    """A profile fitted to journeys, its fixed delay and the fit's parameters (for the provenance)."""

    profile: NetworkProfile
    band_delay_s: FloatArray
    """The fixed delay of attendance journeys (call handling + turnout) in each of
    :data:`~core.routing.profiles.TIME_BANDS`."""
    fixed_delay_s: float
    """Its mean over the fitted attendance journeys."""
    parameters: dict[str, Any]
    n: int
    rounds: int
    seconds: float


def _build(
    base: NetworkProfile, name: str, pace: FloatArray, delta: float, q: float, m: FloatArray
) -> NetworkProfile:
    hour_factor = np.tile(1.0 / m[time_band_of_hour()], (len(ROAD_CLASSES), 1))
    return NetworkProfile(
        name=name,
        description=f"Fitted to observed journeys (first routes from {base.name}); see 'provenance'.",
        speed_kph=3600.0 / pace,
        limit_factor=None,
        junction_delay_s=delta,
        offroad_speed_kph=3.6 / q,
        hour_factor=hour_factor,
        sources=base.sources,
    )


def fit_profile(
    engine: RoutingEngine,
    base: NetworkProfile,
    prepared: PreparedJourneys,
    rows: IntArray,
    *,
    name: str = "fitted",
) -> ProfileFit:
    """Fit a profile to the journeys at ``rows`` (module docstring); the base profile gives the first routes.

    Raises
    ------
    CalibrationError
        Too few journeys for the parameters, or a fit that does not converge.
    """
    started = time.perf_counter()
    observed = prepared.journeys.observed_s[rows]
    attendance = prepared.journeys.is_attendance[rows].astype(float)
    offroad = prepared.origin.snap_m[rows] + prepared.dest.snap_m[rows]
    band = prepared.band[rows]
    counts = np.bincount(band, minlength=len(TIME_BANDS))
    free_bands = [b for b in range(1, len(TIME_BANDS)) if counts[b] >= MIN_BAND_JOURNEYS]
    with_delay = bool(attendance.any())
    n_classes = len(ROAD_CLASSES)
    n_delays = (1 + len(free_bands)) if with_delay else 0
    # the parameter vector, as (bounds, starting value): delays, motorway ratio, A/B/minor paces, junction
    # delay, off-road pace, band multipliers (unpack reads it in this order)
    spec = (
        [(_DELAY_BOUNDS_S, 120.0)] * n_delays
        + [(_MOTORWAY_RATIO_BOUNDS, 0.9)]
        + [(_PACE_BOUNDS_S_PER_KM, 60.0)] * (n_classes - 1)
        + [(_JUNCTION_BOUNDS_S, 1.0), (_OFFROAD_BOUNDS_S_PER_M, 0.36)]
        + [(_BAND_BOUNDS, 1.0)] * len(free_bands)
    )
    n_params = len(spec)
    if len(rows) < MIN_JOURNEYS_PER_PARAMETER * n_params:
        msg = (
            f"{len(rows):,} journeys are too few to fit {n_params} parameters "
            f"(at least {MIN_JOURNEYS_PER_PARAMETER * n_params:,} needed); nothing was fitted"
        )
        raise CalibrationError(msg)

    def unpack(x: FloatArray) -> tuple[FloatArray, FloatArray, float, float, FloatArray]:
        d = np.zeros(len(TIME_BANDS))
        if with_delay:  # the reference band's delay, then one per free band
            d[:] = x[0]
            d[free_bands] = x[1 : 1 + len(free_bands)]
        k = n_delays
        ratio, rest = x[k], x[k + 1 : k + n_classes]  # motorway pace = A-road pace x ratio
        pace = np.concatenate([[rest[0] * ratio], rest])
        delta, q = x[k + n_classes], x[k + n_classes + 1]
        m = np.ones(len(TIME_BANDS))
        m[free_bands] = x[k + n_classes + 2 :]
        return d, pace, float(delta), float(q), m

    lower = [bounds[0] for bounds, _ in spec]
    upper = [bounds[1] for bounds, _ in spec]
    x = np.array([start for _, start in spec])
    profile: NetworkProfile = base
    rounds = 0
    for rounds in range(1, MAX_ROUNDS + 1):
        router = engine.router(profile, keep=profile is base)
        assert isinstance(router, NetworkRouter)
        routes = _decompose(router, prepared, rows)

        def residual(x: FloatArray, routes: _Routes = routes) -> FloatArray:
            d, pace, delta, q, m = unpack(x)
            return np.asarray(
                d[band] * attendance
                + m[band] * (routes.km @ pace)
                + delta * routes.junctions
                + q * offroad
                - observed
            )

        result = optimize.least_squares(residual, x, bounds=(lower, upper), loss="soft_l1", f_scale=10.0)
        if not result.success:
            msg = f"the profile fit did not converge ({result.message}); nothing was fitted"
            raise CalibrationError(msg)
        moved = float(np.max(np.abs(result.x - x) / np.maximum(np.abs(x), 1e-9)))
        x = result.x
        d, pace, delta, q, m = unpack(x)
        profile = _build(base, name, pace, delta, q, m)
        logger.info("profile fit round %d: largest relative change %.4f", rounds, moved)
        if moved < 0.005:
            break
    at_bound = [i for i, v in enumerate(x) if np.isclose(v, lower[i]) or np.isclose(v, upper[i])]
    parameters: dict[str, Any] = {
        "fixed_delay_s": {TIME_BANDS[b]: round(float(d[b]), 2) for b in range(len(TIME_BANDS))},
        "speed_kph": {c: round(3600.0 / p, 2) for c, p in zip(ROAD_CLASSES, pace, strict=True)},
        "junction_delay_s": round(delta, 3),
        "offroad_speed_kph": round(3.6 / q, 2),
        "time_band_multiplier": {TIME_BANDS[b]: round(float(m[b]), 4) for b in range(len(TIME_BANDS))},
        "time_band_journeys": {TIME_BANDS[b]: int(counts[b]) for b in range(len(TIME_BANDS))},
        "parameters_at_bounds": len(at_bound),
    }
    mean_delay = float(d[band][attendance > 0].mean()) if with_delay else 0.0
    return ProfileFit(profile, d, mean_delay, parameters, len(rows), rounds, time.perf_counter() - started)


def profile_fit_model(
    engine: RoutingEngine, base: NetworkProfile, prepared: PreparedJourneys, *, name: str
) -> Fit:
    """A fit function for :func:`core.routing.accuracy.cross_validate`: calibrate on the training rows only."""
    attendance = prepared.journeys.is_attendance

    def fit(train: IntArray) -> FittedModel:
        fitted = fit_profile(engine, base, prepared, train, name=name)
        router = engine.router(fitted.profile, keep=False)

        def predict(rows: IntArray) -> FloatArray:
            delay = fitted.band_delay_s[prepared.band[rows]] * attendance[rows]
            return travel_times(router, prepared, rows) + delay

        return FittedModel(
            fitted.fixed_delay_s, predict, {"parameters": fitted.parameters, "rounds": fitted.rounds}
        )

    return fit


def derivation(fit: ProfileFit) -> list[str]:
    """How each number of a fitted profile came about, in words, for the profile file."""
    p = fit.parameters
    speeds = ", ".join(f"{c} {v:.1f}" for c, v in p["speed_kph"].items())
    bands = ", ".join(f"{b} {v:.3f}" for b, v in p["time_band_multiplier"].items())
    delays = ", ".join(f"{b} {v:.0f}" for b, v in p["fixed_delay_s"].items())
    return [
        "Arc time = length / (speed_kph[class] x hour_of_week_factor[class][day][hour]) + junction_delay_s at each "
        "arc ending in a junction (3 or more neighbouring nodes); no speed-limit cap (limit_factor null).",
        f"Fitted by core.routing.fit on {fit.n:,} observed journeys in {fit.rounds} route-and-fit rounds: robust "
        "least squares (soft_l1, 10 s scale) of observed time on km per road class, junctions passed and "
        "off-road metres along each journey's own route, with a fixed delay and a travel-time multiplier per "
        "time-of-day band (core.routing.fit.TIME_BANDS).",
        f"Speeds at factor 1 (km/h): {speeds}; motorways held at least as fast as A roads.",
        f"Junction delay {p['junction_delay_s']:.2f} s; off-road speed {p['offroad_speed_kph']:.1f} km/h "
        "(a value at its 60 km/h bound means the snapping legs carried no measurable time: the destinations are "
        "rounded to a 50 m grid).",
        f"Travel-time multipliers by band (hour factors are their inverses): {bands}.",
        f"Fixed delays by band (s), not part of the profile (call handling + turnout of the observed service): "
        f"{delays}. Travel times from this profile exclude them.",
        f"{p['parameters_at_bounds']} parameter(s) ended at a bound of their range.",
    ]
