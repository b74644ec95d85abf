"""``bluelight generate``, ``validate`` and ``calibrate-report``: making and checking data sets."""

from __future__ import annotations

import sys
from datetime import datetime
from pathlib import Path

import click

from bluelight.cli import main
from bluelight.options import (
    MAX_DAYS,
    YEARS,
    data_option,
    output_folder,
    plausible_start,
    read_data,
)


@main.command()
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
@click.option("--start", type=click.DateTime(["%Y-%m-%d"]), default=None, callback=plausible_start,
              help="First day (YYYY-MM-DD).")  # fmt: skip
@click.option("--days", type=click.IntRange(1, MAX_DAYS), default=None, help="Number of days from --start.")
@click.option("--format", "fmt", type=click.Choice(["parquet", "csv"]), default="parquet", show_default=True)
def generate(
    year: int, out: Path, force: bool, seed: int, start: datetime | None, days: int | None, fmt: str
) -> None:
    """Generate a synthetic London data set (SYNTHETIC, calibrated to published 2016 figures)."""
    from datetime import date

    from core.io.dataset import write_dataset
    from core.io.network import load_london
    from core.routing import RoutingEngine
    from core.synth import generate_dataset, read_synth_config

    if (start is None) != (days is None):
        raise click.UsageError("give --start and --days together (or neither, for the whole --year)")
    output_folder(out, force=force)
    first = start.date() if start else date(year, 1, 1)
    n_days = days or (date(year + 1, 1, 1) - first).days
    engine = RoutingEngine(load_london())
    expected = int(read_synth_config().demand.incidents_per_day * n_days)
    with click.progressbar(length=expected, label=f"simulating {n_days} days", file=sys.stderr) as bar:
        ds = generate_dataset(engine, start=first, days=n_days, seed=seed, progress=bar.update)
    write_dataset(ds, out, fmt=fmt)
    click.echo(
        f"wrote {len(ds.incidents):,} incidents and {len(ds.responses):,} responses to {out} (SYNTHETIC, seed {seed})"
    )


@main.command()
@click.argument("data_dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--max-problems", type=click.IntRange(min=1), default=1000, show_default=True)
def validate(data_dir: Path, max_problems: int) -> None:
    """Check a data set folder; list every problem with its file, row and field (exit 1 if any)."""
    from core.errors import DataError
    from core.io.dataset import read_dataset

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


@main.command("calibrate-report")
@data_option
def calibrate_report(data_dir: Path | None) -> None:
    """A data set's figures beside the published ones (incidents/day, category mix, Category A times, ...)."""
    from core.calibration import calibration_report

    ds = read_data(data_dir)
    click.echo(f"{ds.meta.label}: {len(ds.days())} days\n")
    click.echo(f"{'figure':34s} {'data set':>10s} {'published':>10s}  source")
    for row in calibration_report(ds):
        click.echo(
            f"{row.figure:34s} {row.text(row.value):>10s} {row.text(row.published):>10s}  {row.source}"
        )
