"""Commands on observed (real) journeys: converting LFB records, benchmarking and calibrating profiles.

Attached to the ``bluelight`` group by :mod:`bluelight.cli`. The numbers these print rest on real data: say so
wherever they are quoted, and that they are fire engines of 2009, not ambulances.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import click

from bluelight.options import engine_choice, output_folder, road_engine, stations_option

REAL_LABEL = "REAL DATA"
"""Shown beside every figure computed from observed journeys (as SYNTHETIC is beside generated ones)."""

LFB_CAVEAT = (
    "London Fire Brigade records: fire engines, not ambulances; the first pump's station is the origin even when "
    "the pump was already on the road"
)
"""Said wherever numbers from LFB records are printed."""

_records_option = click.option(
    "--records",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="LFB incident records (CSV, optionally gzipped): the bundled extract's columns or the London "
    "Datastore's. Default: the bundled LFB dwelling fires of 2009.",
)


def read_records(records: Path | None, stations: Path | None) -> Any:
    """LFB records and stations, the bundled ones where not given; prints what was skipped."""
    from core.io.lfb import bundled_lfb_paths, read_lfb_records

    default_records, default_stations = bundled_lfb_paths()
    recs = read_lfb_records(records or default_records, stations or default_stations)
    click.echo(
        f"{recs.source}: {recs.rows_read:,} rows, {len(recs.fires):,} usable, {len(recs.skipped):,} skipped",
        err=True,
    )
    for line in recs.skipped[:20]:
        click.echo(f"  skipped {line}", err=True)
    if len(recs.skipped) > 20:
        click.echo(f"  ... and {len(recs.skipped) - 20:,} more skipped rows", err=True)
    return recs


@click.group()
def journeys() -> None:
    """Observed journeys (real vehicle journeys) for benchmarking and calibrating the routing engine."""


@journeys.command("lfb")
@_records_option
@stations_option
@click.option(
    "--out", type=click.Path(path_type=Path, dir_okay=False), required=True, help="Journeys CSV to write."
)
def journeys_lfb(records: Path | None, stations: Path | None, out: Path) -> None:
    """Convert LFB incident records into observed journeys (station of the first pump -> fire, attendance time)."""
    from core.io.journeys import write_journeys

    recs = read_records(records, stations)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_journeys(recs.journeys(), out)
    click.echo(f"wrote {len(recs.fires):,} journeys ({REAL_LABEL}, includes=attendance) to {out}")
    click.echo(LFB_CAVEAT)


def accuracy_table(reports: list[Any]) -> str:
    """Held-out figures of profiles as a text table; in-sample rows are starred and explained."""
    cols = ("n", "delay", "bias", "MAE", "RMSE", "medAE", "rho", "W1")
    width = max(24, *(len(r.name) + 2 for r in reports))
    head = f"{'profile':{width}s} " + " ".join(f"{c:>7s}" for c in cols)
    rows = [
        f"{(r.name + (' *' if r.in_sample else '')):{width}s} {r.n:7,d} {r.fixed_delay_s:7.1f} {r.bias_s:7.1f} "
        f"{r.mae_s:7.1f} {r.rmse_s:7.1f} {r.median_abs_s:7.1f} {r.spearman:7.3f} {r.wasserstein_s:7.1f}"
        for r in reports
    ]
    notes = [
        "* fitted to these journeys: in-sample, not a validation (its file holds its cross-validated figures)"
    ]
    return "\n".join([head, *rows, *(notes if any(r.in_sample for r in reports) else [])])


def spread_table(reports: list[Any]) -> str:
    """The same held-out journeys scored as distributions (:mod:`core.routing.spread`) and as points."""
    head = (
        f"{'profile':24s} {'CRPS':>7s} {'point':>7s} {'gain (95% CI)':>21s} {'cov80':>6s} {'cov50':>6s} "
        f"{'PIT KS':>6s} {'W1 smp':>7s} {'medMAE':>7s}"
    )
    rows = []
    for r in reports:
        s = r.spread
        low, high = s["crps_gain_ci95_s"]
        rows.append(
            f"{r.name:24s} {s['crps_s']:7.1f} {s['point_crps_s']:7.1f} "
            f"{s['crps_gain_s']:6.1f} ({low:5.1f} to {high:5.1f}) {s['coverage_80']:6.3f} {s['coverage_50']:6.3f} "
            f"{s['pit_ks']:6.3f} {s['w1_sampled_s']:7.1f} {s['median_mae_s']:7.1f}"
        )
    return "\n".join([head, *rows])


def observed_benchmark(
    observed: Path, profiles: tuple[str, ...], folds: int, out: Path, *, delay: str = "band"
) -> None:
    """``benchmark-engines --observed``: every profile cross-validated on real journeys, with the noise floor."""
    import pandas as pd

    from bluelight.export import write_figure, write_json
    from core.io.journeys import read_journeys
    from core.routing.accuracy import (
        benchmark_document,
        noise_floor,
        prepare_journeys,
        score_profile,
        travel_times,
    )
    from dashboard.figures import observed_benchmark_figure

    output_folder(out)
    engine = road_engine(None)
    prepared = prepare_journeys(engine, read_journeys(observed), folds=folds)
    reports = [score_profile(engine, p, prepared, delay=delay) for p in profiles]
    base = "blue-light" if "blue-light" in profiles else profiles[0]
    floor = noise_floor(travel_times(engine.router(base), prepared), prepared.journeys.observed_s)
    doc = benchmark_document(prepared, reports, floor)
    write_json(out / "summary.json", {"label": REAL_LABEL, "delay_model": delay, **doc})
    table = prepared.journeys.table.assign(distance_km=prepared.crow_m / 1000, fold=prepared.folds)
    for r in reports:
        table[f"{r.name}_s"] = r.predicted_s
    table.to_parquet(out / "journeys.parquet", index=False)
    click.echo(
        f"{REAL_LABEL}: {len(prepared):,} observed journeys from {observed}; {folds} folds of consecutive dates"
    )
    click.echo(
        f"held-out figures (s; delay = fixed delay fitted on the training folds ({delay}), mean over journeys):"
    )
    click.echo(accuracy_table(reports))
    click.echo(
        "as distributions (the spread of each fold's training journeys around their predictions, "
        "core/routing/spread.py): CRPS against the point's (its MAE), coverage of the 10-90% and 25-75% "
        "intervals, PIT's distance from uniform, W1 of one sample a journey, the median's MAE:"
    )
    click.echo(spread_table(reports))
    click.echo(
        f"noise floor: {floor[1]:.1f} s (mean absolute deviation of the {floor[0]:,} journeys {base} puts under 60 s)"
    )
    for r in reports:
        bands = ", ".join(f"{b.band} {b.mae_s:.0f}" for b in r.by_distance.itertuples())
        click.echo(f"MAE by distance, {r.name}: {bands}")
    fig = observed_benchmark_figure(
        prepared.journeys.table["observed_s"],
        {r.name: pd.Series(r.predicted_s) for r in reports},
        pd.Series(prepared.crow_m / 1000),
        title=f"{REAL_LABEL}: observed journeys ({observed.name}) vs held-out predictions",
    )
    files = write_figure(fig, out / "figure")
    click.echo(
        f"wrote {out / 'summary.json'}, {out / 'journeys.parquet'}, " + ", ".join(str(f) for f in files)
    )


@click.command("calibrate-profile")
@click.option(
    "--observed",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="Observed journeys CSV.",
)
@click.option(
    "--base", default="blue-light", show_default=True, help="Network profile to start from (name or JSON)."
)
@click.option(
    "--out", type=click.Path(path_type=Path, dir_okay=False), required=True, help="Profile JSON to write."
)
@click.option("--folds", type=click.IntRange(min=2), default=5, show_default=True, help="Date-block folds.")
@click.option("--name", default=None, help="Name of the fitted profile (default: the file's stem).")
@click.option("--description", default=None, help="What the profile is for (written into the file).")
@click.option(
    "--source",
    "data_source",
    default=None,
    help="Where the journeys come from and their licence (written as the profile's source; default: the file name).",
)
def calibrate_profile(
    observed: Path,
    base: str,
    out: Path,
    folds: int,
    name: str | None,
    description: str | None,
    data_source: str | None,
) -> None:
    """Fit a profile's speeds, time-of-day factors, junction delay and fixed delay to real journeys."""
    from dataclasses import replace

    import numpy as np

    from core.errors import ConfigError
    from core.io.journeys import read_journeys
    from core.io.profiles import write_profile
    from core.routing.accuracy import cross_validate, fixed_delay_model, prepare_journeys, score_profile
    from core.routing.fit import derivation, fit_profile, profile_fit_model
    from core.routing.profiles import NetworkProfile
    from core.routing.spread import fit_residuals

    engine = road_engine(None)
    base_profile = engine.router(base).profile
    if not isinstance(base_profile, NetworkProfile):
        raise ConfigError(f"--base {base}: a calibration needs a network profile, not {base_profile.name}")
    name = name or out.stem
    if not out.parent.is_dir():
        raise click.BadParameter(f"{out.parent} is not a folder", param_hint="--out")
    prepared = prepare_journeys(engine, read_journeys(observed), folds=folds)
    before = score_profile(engine, base_profile, prepared)
    after = cross_validate(name, prepared, profile_fit_model(engine, base_profile, prepared, name=name))
    fitted = fit_profile(engine, base_profile, prepared, np.arange(len(prepared)), name=name)
    click.echo(
        f"{REAL_LABEL}: {len(prepared):,} observed journeys from {observed}; {folds} folds of consecutive dates"
    )
    click.echo(
        "cross-validated (held-out folds, s; fixed delays per time band, fitted on the training folds):"
    )
    click.echo(accuracy_table([before, after]))
    provenance = {
        "data": data_source or observed.name,
        "journeys": len(prepared),
        "journeys_fingerprint": prepared.journeys.fingerprint,
        "folds": folds,
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "method": "core.routing.fit (route, decompose, robust least squares, repeat); scored on held-out date blocks",
        "base": base_profile.name,
        "cross_validated": {before.name: before.summary(), f"{name} (fitted)": after.summary()},
        "parameters": fitted.parameters,
        "fold_parameters": after.details,
        "rounds": fitted.rounds,
        "fit_seconds": round(fitted.seconds, 2),
    }
    everyone = np.arange(len(prepared))
    final = fixed_delay_model(engine.router(fitted.profile), prepared)(everyone)
    spread = fit_residuals(
        final.predict(everyone), prepared.journeys.observed_s, offset_s=final.fixed_delay_s
    )  # the spread of all journeys around the final profile's predictions; scored held-out above
    profile = replace(
        fitted.profile,
        description=description or fitted.profile.description,
        sources=(data_source or f"observed journeys: {observed.name}",),
        spread=spread,
    )
    s = after.spread
    click.echo(
        f"spread (held-out, as distributions): CRPS {s['crps_s']:.1f} s against the point's {s['point_crps_s']:.1f} s, "
        f"10-90% interval holds {s['coverage_80']:.1%}, 25-75% {s['coverage_50']:.1%}, "
        f"W1 of one sample a journey {s['w1_sampled_s']:.1f} s"
    )
    write_profile(profile, out, derivation=derivation(fitted), provenance=provenance)
    click.echo(f"wrote {out} (fitted in {fitted.seconds:.1f} s on all {len(prepared):,} journeys)")


def lfb_experiment(
    records: Path | None,
    stations: Path | None,
    profile: str,
    mechanism: str,
    weights: dict[str, float],
    out: Path | None,
) -> None:
    """``experiment --observed-lfb``: the study's question on real dispatches (``fastest_station_calls``)."""
    from bluelight.export import write_figure, write_json
    from core.io.lfb import LFB_ATTRIBUTION
    from core.study.experiments import (
        LFB_CONDITION,
        LFB_NAMES,
        LFB_WHAT,
        experiment_result,
        fastest_station_calls,
        own_ground_split,
    )
    from core.study.rank_check import expected_real_gain, rank_check
    from dashboard.figures import experiment_figure

    recs = read_records(records, stations)
    out = output_folder(out or Path("out") / "experiments" / f"{LFB_CONDITION.lower()}_{profile}_{mechanism}")
    calls = fastest_station_calls(
        road_engine(None), recs.fires, recs.stations, profile=profile, mechanism=mechanism, weights=weights
    )
    what = LFB_WHAT if records is None else f"fires (REAL DATA, {recs.source})"
    result = experiment_result(
        calls, LFB_CONDITION, engine=profile, mechanism=mechanism, seed=0, what=what, unit="station"
    )
    parts = own_ground_split(result)
    relation = rank_check(road_engine(None), recs, profile=profile).relation
    real = expected_real_gain(result.compared_gain().to_numpy(float), relation)
    calls.to_parquet(out / "calls.parquet", index=False)
    summary = {
        "label": REAL_LABEL,
        "data": recs.source,
        "condition": LFB_CONDITION,
        "engine": profile,
        "mechanism": mechanism,
        "weights": weights,
        "skipped_rows": len(recs.skipped),
        "attribution": LFB_ATTRIBUTION,
        "assumption": "every station available at every call (the records hold no pump availability)",
        "estimator": "the first pump to arrive (the records' own), timed at the call by the engine",
        "expected_real_gain_s": {**real, "in_sample": True},
        **result.figures(),
        "split": {k: v.figures() for k, v in parts.items()},
    }
    write_json(out / "summary.json", summary)
    fig = experiment_figure(
        calls,
        title=f"{REAL_LABEL}: {recs.source}, first pump's station vs fastest station ({profile})",
        synthetic=False,
        names=LFB_NAMES,
    )
    files = write_figure(fig, out / "figure")
    click.echo(result.summary())
    low, high = real["ci95_s"]
    click.echo(
        f"expected real gain: {real['mean_s']:,.1f} s (95% CI {low:,.1f} to {high:,.1f}), the engine's gain through "
        f"its error on {relation.n:,} pairs of stations of these same records (in-sample: `bluelight rank-check`)"
    )
    click.echo(
        "assumed: every station available at every call (the records say nothing of pump availability)"
    )
    click.echo(LFB_CAVEAT)
    for part, r in parts.items():
        c = r.comparison
        click.echo(
            f"  {part}: {len(r.calls):,} fires, a different station for {r.share_different:.1%}; historical "
            f"{c.mean_a_s:,.0f} s vs fastest {c.mean_b_s:,.0f} s, paired t = {c.paired_t:.2f}, "
            f"p = {c.paired_p:.3g}, 95% CI of the difference {c.paired_ci95_s[0]:,.1f} to {c.paired_ci95_s[1]:,.1f} s"
        )
    click.echo(f"wrote {out / 'calls.parquet'}, {out / 'summary.json'}, " + ", ".join(str(f) for f in files))


@click.command("rank-check")
@_records_option
@stations_option
@click.option("--engine", "profile", type=engine_choice, default="blue-light", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the slope's bootstrap CI.")
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=Path("out") / "rank-check",
    show_default=True,
)
def rank_check_command(
    records: Path | None, stations: Path | None, profile: str, seed: int, out: Path
) -> None:
    """REAL DATA: how often the engine ranks the first-arriving of two fire stations faster, and by how much."""
    from bluelight.export import write_json
    from core.study.rank_check import rank_check

    recs = read_records(records, stations)
    output_folder(out)
    check = rank_check(road_engine(None), recs, profile=profile, seed=seed)
    f = check.figures()
    check.pairs.to_csv(out / "pairs.csv", index=False, float_format="%.1f")
    write_json(out / "summary.json", {"label": REAL_LABEL, "data": recs.source, "engine": profile, **f})
    rel = f["relation"]
    low, high = rel["slope_ci95"]
    click.echo(
        f"{REAL_LABEL}: {f['pairs']:,} fires whose first two pumps came from different stations ({recs.source})"
    )
    click.echo(
        f"the {profile} engine ranks the first-arriving station faster in {f['ranking_accuracy']:.1%} of them; "
        f"{f['ranking_accuracy_gap_over_60s']:.1%} of the {f['pairs_gap_over_60s']:,} where its two times are "
        "more than 60 s apart"
    )
    click.echo(
        f"where it prefers the other station ({f['pairs_wrong']:,} fires) it claims a saving of "
        f"{f['claimed_saving_when_wrong_s']:,.0f} s; that pump in fact arrived "
        f"{f['observed_loss_when_wrong_s']:,.0f} s later"
    )
    click.echo(
        f"observed gap / predicted gap: {rel['slope']:.3f} (95% CI {low:.3f} to {high:.3f}); isotonic fit at "
        + ", ".join(f"{x} s: {y:.0f} s" for x, y in rel["isotonic"].items() if float(x) > 0)
    )
    click.echo(LFB_CAVEAT)
    click.echo(f"wrote {out / 'pairs.csv'}, {out / 'summary.json'}")
