"""The routing engine against REAL journeys: the bundled LFB dwelling fires of 2009 (6,708 first pumps).

Prints, for each profile, the held-out figures of 5 date-block folds (the fixed delay fitted per fold, both with
one delay per time-of-day band and with one constant delay), the noise floor, the cross-validated calibration
(the procedure that made the bundled ``blue-light`` profile, run again from ``blue-light-literature``) with its
time, and the issue's targets beside what was measured.

    python bench/bench_engine_observed.py [--folds 5]

Fire engines are not ambulances and these are records of 2009: the only public London-wide records of blue-light
journeys with a known origin. The bundled ``blue-light`` profile was fitted to these same journeys, so its row in
the first two tables is in-sample; its out-of-sample figures are the calibration's cross-validated ones.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from bluelight.commands.journeys import accuracy_table, spread_table
from core.io import open_engine, read_profile
from core.io.lfb import bundled_lfb_paths, read_lfb_records
from core.routing.accuracy import (
    AccuracyReport,
    cross_validate,
    noise_floor,
    prepare_journeys,
    score_profile,
    travel_times,
)
from core.routing.fit import fit_profile, profile_fit_model
from core.routing.profiles import NetworkProfile
from results import write_result

PROFILES = ("blue-light", "blue-light-literature", "civilian", "straight-line")


def _table(title: str, reports: list[AccuracyReport]) -> None:
    print(f"\n{title}\n{accuracy_table(reports)}")


def _uncertainty(
    fitted: AccuracyReport, line: AccuracyReport, literature: AccuracyReport, observed: np.ndarray
) -> None:
    """Bootstrap 95% CIs (1,000 resamples of journeys, seed 1) of the fitted profile's MAE and rho, and of its gains."""
    rng = np.random.default_rng(1)
    err = {r.name: np.abs(r.predicted_s - observed) for r in (fitted, line, literature)}
    draws = [rng.integers(0, len(observed), len(observed)) for _ in range(1000)]

    def rho(r: AccuracyReport, i: np.ndarray) -> float:
        return float(stats.spearmanr(r.predicted_s[i], observed[i]).statistic)

    def ci(values: list[float]) -> str:
        low, high = np.percentile(values, [2.5, 97.5])
        return f"{low:.3f} to {high:.3f}"

    print("\nbootstrap 95% CIs over journeys (1,000 resamples, seed 1):")
    print(f"  cross-validated MAE {fitted.mae_s:.1f} s: {ci([err[fitted.name][i].mean() for i in draws])}")
    print(f"  cross-validated rho {fitted.spearman:.3f}: {ci([rho(fitted, i) for i in draws])}")
    for other in (line, literature):
        gain = err[other.name] - err[fitted.name]
        print(
            f"  absolute error better than {other.name} by {gain.mean():.1f} s: {ci([gain[i].mean() for i in draws])}"
        )
    print(
        f"  rho above straight-line by {fitted.spearman - line.spearman:.3f}: "
        f"{ci([rho(fitted, i) - rho(line, i) for i in draws])}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folds", type=int, default=5)
    args = ap.parse_args()
    engine = open_engine()
    t0 = time.perf_counter()
    journeys = read_lfb_records(*bundled_lfb_paths()).journeys()
    prepared = prepare_journeys(engine, journeys, folds=args.folds)
    sizes = np.bincount(prepared.folds).tolist()
    print(
        f"REAL DATA: {len(prepared):,} LFB first-pump journeys of 2009, {args.folds} folds of consecutive dates "
        f"(sizes {sizes}); read and snapped in {time.perf_counter() - t0:.1f} s"
    )
    by_delay = {
        d: [score_profile(engine, p, prepared, delay=d) for p in PROFILES] for d in ("band", "constant")
    }
    _table("held-out, fixed delay per time-of-day band (the benchmark command's default):", by_delay["band"])
    _table("held-out, one constant fixed delay (the issue's original measurement):", by_delay["constant"])
    for name in ("blue-light", "blue-light-literature"):
        n, spread = noise_floor(travel_times(engine.router(name), prepared), journeys.observed_s)
        print(f"noise floor ({name} travel < 60 s): {spread:.1f} s over {n:,} journeys")

    base = read_profile("blue-light-literature")
    assert isinstance(base, NetworkProfile)
    t1 = time.perf_counter()
    fitted_cv = cross_validate(
        "blue-light (refitted per fold)", prepared, profile_fit_model(engine, base, prepared, name="cv")
    )
    t2 = time.perf_counter()
    final = fit_profile(engine, base, prepared, np.arange(len(prepared)), name="blue-light")
    t3 = time.perf_counter()
    _table(
        "calibration cross-validated (fitted on 4 folds, scored on the 5th; per-band delays):", [fitted_cv]
    )
    print(
        f"calibration time: cross-validation {t2 - t1:.1f} s + final fit {t3 - t2:.1f} s = {t3 - t1:.1f} s "
        "(target <= 300 s)"
    )
    bundled = read_profile("blue-light")
    assert (
        isinstance(bundled, NetworkProfile)
        and bundled.speed_kph is not None
        and final.profile.speed_kph is not None
    )
    drift = float(np.max(np.abs(final.profile.speed_kph / bundled.speed_kph - 1)))
    print(f"refit vs bundled blue-light speeds: largest relative difference {drift:.2%}")

    line = {d: next(r for r in by_delay[d] if r.name == "straight-line") for d in by_delay}
    _uncertainty(
        fitted_cv,
        line["band"],
        next(r for r in by_delay["band"] if r.name == "blue-light-literature"),
        journeys.observed_s,
    )
    mae = fitted_cv.mae_s
    checks = [
        ("MAE ahead of straight-line (band delays)", mae, line["band"].mae_s, mae < line["band"].mae_s),
        (
            "rho ahead of straight-line (band delays)",
            fitted_cv.spearman,
            line["band"].spearman,
            fitted_cv.spearman > line["band"].spearman,
        ),
        (
            "MAE ahead of straight-line (constant delay)",
            fitted_cv.mae_s,
            line["constant"].mae_s,
            fitted_cv.mae_s < line["constant"].mae_s,
        ),
        (
            "rho ahead of straight-line (constant delay)",
            fitted_cv.spearman,
            line["constant"].spearman,
            fitted_cv.spearman > line["constant"].spearman,
        ),
        ("cross-validated MAE <= 69 s", fitted_cv.mae_s, 69.0, fitted_cv.mae_s <= 69),
        ("cross-validated rho >= 0.65", fitted_cv.spearman, 0.65, fitted_cv.spearman >= 0.65),
        ("stretch: MAE <= 66 s", fitted_cv.mae_s, 66.0, fitted_cv.mae_s <= 66),
        ("stretch: rho >= 0.68", fitted_cv.spearman, 0.68, fitted_cv.spearman >= 0.68),
        ("calibration on the whole set <= 300 s", t3 - t1, 300.0, t3 - t1 <= 300),
    ]
    reports = [*by_delay["band"], fitted_cv]
    print(
        "\nas distributions (issue 35): each fold's spread fitted on its training journeys, scored held-out; "
        "CRPS against the point's (its MAE), with the paired bootstrap CI of the gain:"
    )
    print(spread_table(reports))
    s = fitted_cv.spread
    checks += [
        ("coverage_80 within 0.77-0.83", s["coverage_80"], 0.80, 0.77 <= s["coverage_80"] <= 0.83),
        ("coverage_50 within 0.47-0.53", s["coverage_50"], 0.50, 0.47 <= s["coverage_50"] <= 0.53),
        ("w1_sampled_s <= 15 s", s["w1_sampled_s"], 15.0, s["w1_sampled_s"] <= 15),
        ("CRPS below the point's (its MAE)", s["crps_s"], s["point_crps_s"], s["crps_gain_ci95_s"][0] > 0),
        ("the median's MAE <= the point's", s["median_mae_s"], mae, s["median_mae_s"] <= mae),
        (
            "the median's rho >= the point's",
            s["median_spearman"],
            fitted_cv.spearman,
            s["median_spearman"] >= fitted_cv.spearman,
        ),
    ]
    print(f"\n{'target':46s} {'measured':>9s} {'against':>9s}")
    for what, measured, against, ok in checks:
        print(f"{what:46s} {measured:9.3f} {against:9.3f}  {'met' if ok else 'NOT MET'}")
    write_result(
        "engine_observed",
        "The routing engine on REAL journeys (LFB 2009 first pumps), cross-validated by date blocks",
        [
            {
                "what": what,
                "measured": float(measured),
                "unit": "",
                "target": f"against {against:.4g}",
                "met": bool(ok),
                "n": len(prepared),
            }
            for what, measured, against, ok in checks
        ],
        data=f"REAL DATA: {len(prepared):,} LFB first-pump journeys of 2009, {args.folds} date-block folds",
    )


if __name__ == "__main__":
    main()
