"""``bluelight generate``, ``validate`` and ``calibrate-report``: making and checking data sets."""

from __future__ import annotations

import sys
from contextlib import ExitStack
from datetime import datetime, timedelta
from pathlib import Path

import click

from bluelight.options import (
    MAX_DAYS,
    YEARS,
    data_option,
    output_folder,
    plausible_start,
    read_data,
)


@click.command()
@click.option(
    "--year",
    type=click.IntRange(*YEARS),
    default=2016,
    show_default=True,
    help="Year to generate (all of it by default).",
)
@click.option(
    "--out", type=click.Path(path_type=Path, file_okay=False), required=True, help="Folder to write."
)
@click.option("--force", is_flag=True, help="Replace a data set already in --out.")
@click.option(
    "--seed", type=int, default=2016, show_default=True, help="Random seed (recorded in dataset.json)."
)
@click.option(
    "--start",
    type=click.DateTime(["%Y-%m-%d"]),
    default=None,
    callback=plausible_start,
    help="First day (YYYY-MM-DD).",
)
@click.option("--days", type=click.IntRange(1, MAX_DAYS), default=None, help="Number of days from --start.")
@click.option("--format", "fmt", type=click.Choice(["parquet", "csv"]), default="parquet", show_default=True)
@click.option(
    "--scenario",
    default=None,
    metavar="NAME",
    help="A what-if of the calibration file (heatwave: demand and handovers times its factors).",
)
@click.option(
    "--median-week",
    is_flag=True,
    help="Only the week of --year whose Category A volume is the median one (the demo week's rule).",
)
@click.option(
    "--engine-error",
    is_flag=True,
    help="Draw each blue-light drive from the real journeys' spread around the engine's time (the blue-light "
    "profile's, fitted to LFB fire engines of 2009) instead of mean-one lognormal noise.",
)
@click.option(
    "--controls/--no-controls",
    default=True,
    show_default=True,
    help="Also simulate, beside the data set on a second core, the worlds experiment's controls read (kept in "
    "BLUELIGHT_WORLDS), so that the first experiment on it reads them back instead.",
)
def generate(
    year: int,
    out: Path,
    force: bool,
    seed: int,
    start: datetime | None,
    days: int | None,
    fmt: str,
    scenario: str | None,
    median_week: bool,
    engine_error: bool,
    controls: bool,
) -> None:
    """Generate a synthetic London data set (SYNTHETIC, calibrated to published 2016 figures)."""
    from datetime import date

    from bluelight.ahead import not_made, worlds_beside
    from core.errors import ConfigError
    from core.io import open_engine
    from core.io.dataset import write_dataset
    from core.simulation.synth import generate_dataset, read_synth_config
    from core.simulation.synth.demo_week import median_week as choose_week
    from core.simulation.synth.generate import span_of
    from core.simulation.synth.kept import worlds_folder

    if (start is None) != (days is None):
        raise click.UsageError("give --start and --days together (or neither, for the whole --year)")
    if median_week and start is not None:
        raise click.UsageError("--median-week chooses the week itself: leave out --start and --days")
    try:
        config = read_synth_config().with_scenario(scenario)
    except ConfigError as err:
        raise click.BadParameter(str(err), param_hint="--scenario") from err
    output_folder(out, force=force)
    first = start.date() if start else date(year, 1, 1)
    n_days = days or (date(year + 1, 1, 1) - first).days
    if median_week:
        week = choose_week(year, seed, config)
        first, n_days = week.start, 7
        weeks = week.year_weeks.values()
        click.echo(
            f"the median week of {year} (seed {seed}): {first:%d %b} to {first + timedelta(days=6):%d %b}, "
            f"{week.category_a:,} Category A calls; the year's {len(weeks)} weeks: median {week.median:,.0f}, "
            f"{min(weeks):,}-{max(weeks):,}. Chosen by volume, not by waits"
        )
    travel_error = "blue-light" if engine_error else None
    span = span_of(start=first, days=n_days, seed=seed, scenario=scenario, travel_error=travel_error)
    keep = worlds_folder()
    with ExitStack() as stack:
        twin, fate = worlds_beside(stack, span, keep) if controls else (None, not_made("--no-controls"))
        engine = open_engine()
        expected = int(config.demand.incidents_per_day * config.demand.factor * n_days)
        with click.progressbar(length=expected, label=f"simulating {n_days} days", file=sys.stderr) as bar:
            ds = generate_dataset(engine, **span, progress=bar.update)
        write_dataset(ds, out, fmt=fmt)
        click.echo(
            f"wrote {len(ds.incidents):,} incidents and {len(ds.responses):,} responses to {out} (SYNTHETIC, seed "
            f"{seed})"
        )
        if twin is not None:
            click.echo("control worlds: finishing beside it ...", err=True)
            fate = (
                f"simulated beside it and kept in {keep}; experiment's controls read them back"
                if twin.wait()
                else not_made("their process failed: its error is above")
            )
    click.echo(f"control worlds: {fate}")


def _folder(positional: Path | None, option: Path | None, *, required: bool) -> Path | None:
    """The data set folder, given as the argument or as ``--data`` (not both, unless they agree)."""
    if positional is not None and option is not None and positional != option:
        raise click.UsageError(f"give the data set once: {positional} (argument) or --data {option}")
    folder = positional or option
    if folder is None and required:
        raise click.UsageError("give the data set folder (as the argument or --data)")
    return folder


_data_argument = click.argument(
    "positional", metavar="[DATA_DIR]", required=False, type=click.Path(path_type=Path, file_okay=False)
)


@click.command()
@_data_argument
@data_option
@click.option("--max-problems", type=click.IntRange(min=1), default=1000, show_default=True)
def validate(positional: Path | None, data_dir: Path | None, max_problems: int) -> None:
    """Check a data set folder (DATA_DIR or --data); list every problem with its file, row and field (exit 1 if any)."""
    from core.errors import DataError
    from core.io.dataset import read_dataset

    data_dir = _folder(positional, data_dir, required=True)
    assert data_dir is not None
    try:
        ds = read_dataset(data_dir, max_problems=max_problems)
    except DataError as err:
        click.echo(str(err), err=True)
        sys.exit(1)
    click.echo(
        f"{data_dir}: valid. {ds.meta.label}: {len(ds.incidents):,} incidents, {len(ds.responses):,} responses, "
        f"{len(ds.vehicles):,} vehicles, {len(ds.stations):,} stations, {len(ds.hospitals):,} hospitals, "
        f"{len(ds.days()):,} days"
    )


@click.command("calibrate-report")
@_data_argument
@data_option
@click.option(
    "--json",
    "json_path",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Also write the report as JSON here, and the stack plot beside it (NAME_waiting.html).",
)
def calibrate_report(positional: Path | None, data_dir: Path | None, json_path: Path | None) -> None:
    """A data set's figures beside the published ones, per category, and the stack of waiting calls by hour.

    Every category's mean, 90th centile and share within target (on the category's own clock) is set beside LAS's
    AmbSYS figures (a stated proxy); then the calibration targets, each with its published value and residual.
    """
    from bluelight.export import write_figure, write_json
    from core.records.calibration import calibration_document, calibration_report
    from dashboard.figures import waiting_calls_figure

    if json_path is not None:
        output_folder(json_path.parent, force=True)
    ds = read_data(_folder(positional, data_dir, required=False))
    click.echo(f"{ds.meta.label}: {len(ds.days())} days\n")
    click.echo(f"{'figure':34s} {'data set':>10s} {'published':>10s}  source")
    for row in calibration_report(ds):
        click.echo(
            f"{row.figure:34s} {row.text(row.value):>10s} {row.text(row.published):>10s}  {row.source}"
        )
    doc = calibration_document(ds)
    click.echo(
        f"\n{'category':9s} {'n':>8s} {'mean (s)':>9s} {'p90 (s)':>8s} {'within':>7s}   published proxy "
        f"(mean / p90 s)"
    )
    for cat, c in doc["categories"].items():
        pub = c["published"]
        shown = (
            ""
            if pub is None
            else f"{pub['proxy']}: {pub['mean_s']:,.0f} / {pub['p90_s']:,.0f} ({pub['source']})"
        )
        click.echo(
            f"{cat:9s} {c['n']:8,d} {c['mean_s']:9,.0f} {c['p90_s']:8,.0f} {c['within_target']:7.1%}   {shown}"
        )
    stack = doc["waiting_calls_by_hour"]
    click.echo("\ncalls waiting for a first vehicle, mean by hour of day (London time):")
    click.echo("  " + " ".join(f"{h:02d}:{w:4.1f}" for h, w in enumerate(stack)))
    if doc["reap_level_by_hour"] is not None:
        click.echo("REAP level in force, mean by hour of day (London time):")
        click.echo("  " + " ".join(f"{h:02d}:{w:4.1f}" for h, w in enumerate(doc["reap_level_by_hour"])))
    click.echo(f"\n{'target':44s} {'published':>10s} {'data set':>10s} {'residual':>9s} {'':>6s}  source")
    for t in doc["targets"]:
        share = t["target"].startswith(("Category A", "transport")) or "utilisation" in t["target"]
        fmt = "{:.1%}" if share else ("{:.2f}" if "per incident" in t["target"] else "{:,.0f}")
        cells = [
            "n/a" if v is None else fmt.format(v) for v in (t["published"], t["synthetic"], t["residual"])
        ]
        rel = "" if t["relative"] is None or share else f"{t['relative']:+.0%}"
        click.echo(
            f"{t['target']:44s} {cells[0]:>10s} {cells[1]:>10s} {cells[2]:>9s} {rel:>6s}  {t['source']}"
        )
    if json_path is not None:
        write_json(json_path, doc)
        stem = json_path.with_name(json_path.stem + "_waiting")
        files = write_figure(
            waiting_calls_figure(
                stack, title=f"Calls waiting by hour, {ds.meta.label}", synthetic=ds.meta.synthetic
            ),
            stem,
        )
        click.echo(f"wrote {json_path}, " + ", ".join(str(f) for f in files))
