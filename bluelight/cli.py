"""``bluelight``: one click group; each subcommand is a short function whose docstring is its help.

Domain errors (:class:`core.errors.BluelightError`) become a one-line message and exit code 1 here, at the edge,
and nowhere else. Options fall back to ``BLUELIGHT_*`` environment variables.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any, TypeVar

import click

from core.auctions.mechanisms import ONE_CALL_MECHANISMS, ONE_CALL_NOTE
from core.errors import BluelightError
from core.experiments import CONDITIONS
from core.idle import DEFAULT_IDLE_MODEL, IDLE_MODELS
from core.profiles import LONDON_TZ, PROFILE_NAMES

ATTRIBUTION = (
    "Road network: Ordnance Survey road centre-lines (2001), contains OS data (c) Crown copyright and database "
    "right, with TfL speed limits (2011), Open Government Licence; via the shp2graph R package. Stations: "
    "(c) OpenStreetMap contributors, ODbL 1.0."
)


F = TypeVar("F", bound=Callable[..., Any])


class _Group(click.Group):
    """Turns a :class:`BluelightError` into ``Error: <message>`` and exit code 1."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except BluelightError as err:
            raise click.ClickException(str(err)) from err


@click.group(
    cls=_Group, context_settings={"auto_envvar_prefix": "BLUELIGHT", "help_option_names": ["-h", "--help"]}
)
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug) on stderr.")
def main(verbose: int) -> None:
    """Bluelight: market-based ambulance dispatch on the London road network."""
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(
        level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stderr
    )


def _parse_at(_ctx: click.Context, _param: click.Parameter, value: str | None) -> datetime:
    if value is None:
        return datetime.now(LONDON_TZ)
    from core.io.points import parse_time

    try:
        return parse_time(value)
    except ValueError as err:
        msg = f"{value!r} is not an ISO date-time such as 2016-01-04T08:30"
        raise click.BadParameter(msg) from err


_network_option = click.option(
    "--network",
    type=click.Path(path_type=Path),
    default=None,
    help="Road network: a .npz artefact, an OSMnx .graphml file or a folder with nodes.csv and edges.csv "
    "(default: the bundled Greater London network).",
)


def _engine(network: Path | None) -> Any:
    from core.io.network import open_network
    from core.routing import RoutingEngine

    return RoutingEngine(open_network(network))


@main.command()
@click.option(
    "--from",
    "sources",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="CSV of starting points: id,lat,lon.",
)
@click.option(
    "--to",
    "targets",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="CSV of destinations: id,lat,lon and optionally time (ISO; overrides --at for that row).",
)
@click.option(
    "--profile",
    default="blue-light",
    show_default=True,
    help=f"{' | '.join(PROFILE_NAMES)}, or a profile JSON file.",
)
@click.option(
    "--at", "depart", callback=_parse_at, help="Departure time, ISO (naive = London time). Default: now."
)
@click.option("--nearest", is_flag=True, help="Only the fastest source for each target.")
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), help="Output CSV (default: stdout).")
@_network_option
def eta(
    sources: Path,
    targets: Path,
    profile: str,
    depart: datetime,
    nearest: bool,
    out: Path | None,
    network: Path | None,
) -> None:
    """Travel times from every source to every target: target_id,source_id,eta_s,distance_m,snap_m."""
    from core.eta import eta_table
    from core.io.points import read_points

    src, tgt = read_points(sources), read_points(targets)
    if out is not None:
        _output_folder(out.parent, force=True)  # one file among others: only the folder must be writable
    engine = _engine(network)
    table = eta_table(engine, engine.router(profile), src, tgt, depart=depart, nearest=nearest)
    text = table.to_csv(index=False, float_format="%.1f")
    if out is None:
        click.echo(text, nl=False)
    else:
        out.write_text(text)
        click.echo(f"wrote {len(table):,} rows to {out}", err=True)


_data_option = click.option(
    "--data",
    "data_dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    envvar="BLUELIGHT_DATA",
    help="Data set folder (generated or a validated export; env BLUELIGHT_DATA). Default: the bundled synthetic "
    "demo week.",
)

_idle_model_option = click.option(
    "--idle-model",
    type=click.Choice(IDLE_MODELS),
    default=DEFAULT_IDLE_MODEL,
    show_default=True,
    help="Where idle vehicles are taken to be: home-then-wait (drive home at the route's pace, then wait; closer "
    "to the synthetic truth) or interpolate (the study's: uniformly along the route to the next dispatch).",
)


def _dataset(data_dir: Path | None) -> Any:
    from core.io.dataset import bundled_demo_path, read_dataset

    return read_dataset(data_dir or bundled_demo_path())


YEARS = (1970, 2100)
"""Years a simulation may cover (London's time-zone rules and the calendar are known for them)."""
MAX_DAYS = 3660
"""The longest simulation a command accepts (ten years)."""


def _plausible_start(_ctx: click.Context, param: click.Parameter, value: datetime | None) -> datetime | None:
    if value is not None and not YEARS[0] <= value.year <= YEARS[1]:
        msg = f"{value.date()} is outside the years {YEARS[0]}-{YEARS[1]} a simulation can cover"
        raise click.BadParameter(msg, param=param)
    return value


def _output_folder(out: Path, *, force: bool = False) -> Path:
    """Check a results folder before any work: not a file, creatable, and not a data set unless ``force``.

    Commands call it before their work starts, so that a year's run is never lost to a path it cannot write.
    """
    from core.incidents import TABLES

    if out.exists() and not out.is_dir():
        raise click.ClickException(f"--out {out}: a file is in the way (a folder is written there)")
    if not force and out.is_dir() and any(next(out.glob(f"{t}.*"), None) for t in TABLES):
        raise click.ClickException(f"--out {out} holds a data set already; give --force to replace it")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise click.ClickException(f"--out {out}: cannot create the folder ({err.strerror})") from err
    return out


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
@click.option("--start", type=click.DateTime(["%Y-%m-%d"]), default=None, callback=_plausible_start,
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
    _output_folder(out, force=force)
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
@_data_option
def calibrate_report(data_dir: Path | None) -> None:
    """A data set's figures beside the published ones (incidents/day, category mix, Category A times, ...)."""
    from core.calibration import calibration_report

    ds = _dataset(data_dir)
    click.echo(f"{ds.meta.label}: {len(ds.days())} days\n")
    click.echo(f"{'figure':34s} {'data set':>10s} {'published':>10s}  source")
    for row in calibration_report(ds):
        click.echo(
            f"{row.figure:34s} {row.text(row.value):>10s} {row.text(row.published):>10s}  {row.source}"
        )


_engine_choice = click.Choice(["blue-light", "blue-light-literature", "civilian"])


_stations_option = click.option(
    "--stations",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="LFB stations: name,lat,lon (or easting,northing). Default: the bundled LFB stations of 2009.",
)


def _weights(spec: str) -> dict[str, float]:
    """``--weights``: a preset of the bundled weights file, or a JSON file of the same shape (preset ``study``)."""
    from core.auctions import read_weights

    return read_weights(path=Path(spec)) if spec.endswith(".json") else read_weights(spec)


@main.command()
@click.option(
    "--condition",
    type=click.Choice(list(CONDITIONS)),
    default=None,
    help="Period x place: one month / twelve months / the first week x Haringey / all CCGs.",
)
@click.option(
    "--observed-lfb",
    "observed_lfb",
    is_flag=False,
    flag_value="",
    default=None,
    type=str,
    metavar="[RECORDS]",
    help="Instead of a condition, REAL DATA: was each fire's first pump sent from the station with the fastest "
    "engine ETA? LFB records (default: the bundled dwelling fires of 2009); every station assumed available.",
)
@_stations_option
@click.option(
    "--sample",
    type=click.IntRange(min=1),
    default=100,
    show_default=True,
    help="Category A calls sampled (the study: 100).",
)
@click.option("--all", "all_calls", is_flag=True, help="Every Category A call in range instead of a sample.")
@click.option("--engine", type=_engine_choice, default="blue-light", show_default=True)
@click.option(
    "--mechanism",
    type=click.Choice(list(ONE_CALL_MECHANISMS)),
    default="ssi",
    show_default=True,
    help="ssi: the auction; closest: the nearest idle vehicle by straight line; historical: the dispatcher's. "
    + ONE_CALL_NOTE,
)
@click.option(
    "--weights",
    default="study",
    show_default=True,
    help="Bid weights: a preset of core/data/auctions/weights.json (study, balanced) or a JSON file.",
)
@click.option(
    "--area-km2",
    type=click.FloatRange(min=0.1),
    default=20.0,
    show_default=True,
    help="Neighbourhood of a call in which idle vehicles bid.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@_idle_model_option
@click.option(
    "--oracle",
    is_flag=True,
    help="SYNTHETIC data only: also time the auction's winner from its true simulated position (the data set is "
    "generated again from its seed); the difference is the estimation bias.",
)
@click.option(
    "--bias/--no-bias",
    default=True,
    show_default=True,
    help="On Bluelight's synthetic data: also run the negative control on the same calls (the method's own bias).",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Results folder (default: out/experiments/<condition>_<engine>_<mechanism>_seed<seed>).",
)
@_data_option
def experiment(
    condition: str | None,
    observed_lfb: str | None,
    stations: Path | None,
    sample: int,
    all_calls: bool,
    engine: str,
    mechanism: str,
    weights: str,
    area_km2: float,
    seed: int,
    idle_model: str,
    oracle: bool,
    bias: bool,
    out: Path | None,
    data_dir: Path | None,
) -> None:
    """Run one of the study's conditions: historical vs auction, t-tests, share of different vehicles, figures.

    On synthetic data the method's own bias on the same calls (the negative control) is measured beside it.
    """
    from bluelight.export import write_figure, write_json
    from core.evaluation import CallEvaluator
    from core.experiments import CONDITIONS, run_experiment
    from core.synth import truth_of
    from dashboard.figures import experiment_figure

    if (condition is None) == (observed_lfb is None):
        raise click.UsageError("give --condition or --observed-lfb (one of them)")
    if observed_lfb is not None:
        from bluelight.cli_journeys import lfb_experiment

        lfb_experiment(Path(observed_lfb) if observed_lfb else None, stations, engine, mechanism, _weights(weights),
                       out)  # fmt: skip
        return
    assert condition is not None
    ds = _dataset(data_dir)
    w = _weights(weights)
    if oracle and not ds.meta.synthetic:
        raise click.UsageError(
            f"--oracle needs synthetic data (where the truth is known); {ds.meta.label} is not"
        )
    road = _engine(None)
    options: dict[str, Any] = {
        "profile": engine,
        "mechanism": mechanism,
        "weights": w,
        "area_km2": area_km2,
        "idle_model": idle_model,
    }
    out = _output_folder(out or Path("out") / "experiments" / f"{condition}_{engine}_{mechanism}_seed{seed}")
    evaluator = CallEvaluator(ds, road, truth=truth_of(ds, road) if oracle else None, **options)
    result = run_experiment(evaluator, CONDITIONS[condition], sample=None if all_calls else sample, seed=seed,
                            engine=engine)  # fmt: skip
    result.calls.to_parquet(out / "calls.parquet", index=False)
    summary = {"data": ds.meta.label, "synthetic": ds.meta.synthetic, "condition": condition, "engine": engine,
               "mechanism": mechanism, "weights": w, "area_km2": area_km2, "idle_model": idle_model, "seed": seed,
               **result.figures()}  # fmt: skip
    bias_lines = _method_bias(ds, road, result, seed, options, summary) if bias and ds.meta.synthetic else []
    write_json(out / "summary.json", summary)
    fig = experiment_figure(result.calls, title=f"{condition}, {engine}, {mechanism}: historical vs auction",
                            synthetic=ds.meta.synthetic)  # fmt: skip
    files = write_figure(fig, out / "figure")
    click.echo(f"data: {ds.meta.label}")
    click.echo(result.summary())
    for line in bias_lines:
        click.echo(line)
    click.echo(f"wrote {out / 'calls.parquet'}, {out / 'summary.json'}, " + ", ".join(str(f) for f in files))


def _method_bias(
    ds: Any, road: Any, result: Any, seed: int, options: dict[str, Any], summary: dict[str, Any]
) -> list[str]:
    """Run the negative control on the experiment's calls; add its figures to ``summary``; the lines to print."""
    from core.errors import DataError
    from core.negative_control import beyond_bias, bias_for

    try:
        control = bias_for(ds, road, result.calls["incident_id"].tolist(), seed=seed, **options)
    except DataError as err:
        summary["method_bias_s"] = None
        return [f"method bias: not measured ({err})"]
    c = control.result.comparison
    left = beyond_bias(result, control)
    summary.update(method_bias_s=c.mean_difference_s, method_bias_ci95_s=c.mean_difference_ci95_s,
                   method_bias_n=c.n, gain_beyond_bias=left)  # fmt: skip
    (b0, b1), (g0, g1) = c.mean_difference_ci95_s, left["ci95_s"]
    return [
        f"method bias (SYNTHETIC negative control: the same calls, the truly fastest vehicle sent, evaluated the "
        f"same way): {c.mean_difference_s:,.1f} s (95% CI {b0:,.1f} to {b1:,.1f}, {c.n:,} compared calls)",
        f"gain beyond the bias, call by call over {left['n']:,} calls compared in both: {left['mean_s']:,.1f} s "
        f"(95% CI {g0:,.1f} to {g1:,.1f}); a finding about synthetic data and its dispatcher model, not about LAS",
    ]


@main.command("benchmark-engines")
@click.option(
    "--observed",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Observed journeys CSV (real data, e.g. from `bluelight journeys lfb`): cross-validated accuracy of "
    "each profile. Without it: the study's benchmark on the data set's own (synthetic) journeys.",
)
@click.option(
    "--profile",
    "profiles",
    multiple=True,
    help="Profile to score (repeatable; name or JSON). Default with --observed: blue-light, "
    "blue-light-literature, civilian, straight-line; without: blue-light, civilian.",
)
@click.option(
    "--folds", type=click.IntRange(min=2), default=5, show_default=True, help="Date-block folds (--observed)."
)
@click.option(
    "--delay",
    type=click.Choice(["band", "constant"]),
    default="band",
    show_default=True,
    help="--observed: the fixed delay (call handling + turnout) fitted per time-of-day band, or one for all hours.",
)
@click.option("--journeys", type=click.IntRange(min=2), default=2000, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=Path("out") / "benchmark-engines",
    show_default=True,
)
@_data_option
def benchmark_engines_command(
    observed: Path | None,
    profiles: tuple[str, ...],
    folds: int,
    delay: str,
    journeys: int,
    seed: int,
    out: Path,
    data_dir: Path | None,
) -> None:
    """Observed travel times vs each engine's estimate: real journeys (--observed) or the data set's own."""
    if observed is not None:
        from bluelight.cli_journeys import observed_benchmark

        observed_benchmark(observed, profiles or OBSERVED_PROFILES, folds, out, delay=delay)
        return
    from bluelight.export import write_figure
    from core.experiments import benchmark_engines
    from dashboard.figures import engine_benchmark_figure

    ds = _dataset(data_dir)
    _output_folder(out)
    bench = benchmark_engines(
        ds, _engine(None), n=journeys, seed=seed, profiles=profiles or ("blue-light", "civilian")
    )
    bench.journeys.to_parquet(out / "journeys.parquet", index=False)
    click.echo(f"data: {ds.meta.label}; {len(bench.journeys):,} random Category A journeys (seed {seed})")
    click.echo(f"{'':24s} {'mean (s)':>9s} {'Wasserstein (s)':>16s}")
    for name, mean, dist in bench.rows():
        click.echo(f"{name:24s} {mean:9.0f} {dist:16.1f}")
    click.echo(
        "study (LAS 2016): observed 426 s; emergency engine 441 s (40.9); civilian engine 768 s (336.4)"
    )
    files = write_figure(engine_benchmark_figure(bench.journeys, title="Observed vs estimated travel times",
                                                 synthetic=ds.meta.synthetic), out / "figure")  # fmt: skip
    click.echo(f"wrote {out / 'journeys.parquet'}, " + ", ".join(str(f) for f in files))


OBSERVED_PROFILES = ("blue-light", "blue-light-literature", "civilian", "straight-line")
"""The profiles ``benchmark-engines --observed`` scores by default."""


def _simulated_days(days: int, max_days: int = MAX_DAYS) -> Callable[[F], F]:
    """``--start``, ``--days`` and ``--seed`` of the commands that simulate synthetic days of their own."""

    def add(f: F) -> F:
        f = click.option("--seed", type=int, default=2016, show_default=True)(f)
        f = click.option("--days", type=click.IntRange(1, max_days), default=days, show_default=True)(f)
        return click.option("--start", type=click.DateTime(["%Y-%m-%d"]), default="2016-01-04", show_default=True,
                            callback=_plausible_start)(f)  # fmt: skip

    return add


def _out_folder(name: str) -> Callable[[F], F]:
    """``--out``, a results folder defaulting to ``out/<name>``."""
    return click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=Path("out") / name,
                        show_default=True)  # fmt: skip


@main.command("negative-control")
@_simulated_days(1, 366)
@_out_folder("negative-control")
@click.option(
    "--plan-types",
    is_flag=True,
    help="Hold the dispatcher to the vehicle types of each call's plan (default: the fastest of either type first).",
)
@_idle_model_option
def negative_control_command(
    start: datetime, days: int, seed: int, out: Path, plan_types: bool, idle_model: str
) -> None:
    """SYNTHETIC: the gain the study's method reports when the dispatcher already sent the truly fastest vehicle."""
    from bluelight.export import write_json
    from core.negative_control import run_negative_control

    _output_folder(out)
    control = run_negative_control(
        _engine(None), start=start.date(), days=days, seed=seed, plan_types=plan_types, idle_model=idle_model
    )
    f = control.figures()
    control.result.calls.to_parquet(out / "calls.parquet", index=False)
    write_json(out / "summary.json", {"data": control.data.meta.label, "synthetic": True, "start": str(start.date()),
                                      "days": days, "seed": seed, **f})  # fmt: skip
    click.echo(f"data: {control.data.meta.label}")
    click.echo(control.result.summary())
    low, high = f["method_bias_ci95_s"]
    click.echo(
        f"method bias: {f['method_bias_s']:,.1f} s (bootstrap 95% CI {low:,.1f} to {high:,.1f}) over "
        f"{f['n_with_bidders']:,} compared calls: the gain the study's method ({idle_model} idle positions) "
        f"reports against a dispatcher that sent the truly fastest vehicle "
        + ("of the type its plan asked for" if plan_types else "of either type")
    )
    click.echo("idle positions, estimated vs true, every idle vehicle at sampled call times (m):")
    for model, e in f["idle_position_error_m"].items():
        click.echo(f"  {model:15s} n {e['n']:,}: median {e['p50']:,.0f}, mean {e['mean']:,.0f}, "
                   f"p90 {e['p90']:,.0f}, p99 {e['p99']:,.0f}")  # fmt: skip
    click.echo(f"  closer to the truth: {f['closer_idle_model']}")
    click.echo(f"wrote {out / 'calls.parquet'}, {out / 'summary.json'}")


@main.command("sensitivity")
@_simulated_days(7, 31)
@_out_folder("sensitivity")
def sensitivity_command(start: datetime, days: int, seed: int, out: Path) -> None:
    """SYNTHETIC: the gain with its CI as each assumption of the dispatcher model and the method is changed."""
    from bluelight.export import write_figure, write_json
    from core.experiments import share_text
    from core.sensitivity import run_sensitivity, settings
    from dashboard.figures import sensitivity_figure

    _output_folder(out)
    sweep = settings()
    with click.progressbar(length=len(sweep), label="settings", file=sys.stderr,
                           item_show_func=lambda s: s) as bar:  # fmt: skip

        def step(s: Any) -> None:
            bar.update(1, f"{s.assumption}: {s.value}")

        table = run_sensitivity(
            _engine(None), start=start.date(), days=days, seed=seed, sweep=sweep, progress=step
        )
    table.to_csv(out / "sensitivity.csv", index=False, float_format="%.4g")
    write_json(out / "summary.json", {"synthetic": True, "start": str(start.date()), "days": days, "seed": seed,
                                      "rows": table.to_dict(orient="records")})  # fmt: skip
    files = write_figure(sensitivity_figure(table, title=f"Gain by assumption, {start.date()} + {days} days"),
                         out / "figure")  # fmt: skip
    click.echo(f"SYNTHETIC: {days} days from {start.date()}, seed {seed}; every Category A call; gain = mean "
               f"historical - auction simulated travel time over the calls with a bidder (95% CI)")  # fmt: skip
    click.echo(
        f"{'assumption':26s} {'value':60s} {'compared':>8s} {'hist (s)':>8s} {'gain (s)':>8s} {'95% CI':>16s} "
        f"{'other type':>10s}"
    )
    for row in table.to_dict(orient="records"):
        ci = f"{row['gain_ci95_low_s']:.0f} to {row['gain_ci95_high_s']:.0f}"
        click.echo(f"{row['assumption']:26s} {row['value']:60s} {row['n_with_bidders']:8,d} "
                   f"{row['historical_mean_s']:8.0f} {row['gain_s']:8.1f} {ci:>16s} "
                   f"{share_text(row['other_type_share_of_gain']):>10s}")  # fmt: skip
    click.echo("the synthetic gain is a function of these assumptions; the negative-control row is the method's own "
               "bias; 'other type': the share of the gain where the winner's type differs from the historical "
               "vehicle's")  # fmt: skip
    click.echo(
        f"wrote {out / 'sensitivity.csv'}, {out / 'summary.json'}, " + ", ".join(str(f) for f in files)
    )


@main.command("closed-loop")
@_simulated_days(1)
@click.option(
    "--mechanism",
    type=click.Choice([m for m in ONE_CALL_MECHANISMS if m != "historical"]),
    default="ssi",
    show_default=True,
    help=ONE_CALL_NOTE,
)
@click.option("--weights", default="study", show_default=True, help="Bid weights preset or JSON file.")
@click.option(
    "--conveyance-auction",
    is_flag=True,
    help="In the closed loop hospitals also bid for each conveyed patient (core/data/auctions/conveyance.json).",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Also write both simulated data sets here (historical/ and closed-loop/).",
)
def closed_loop_command(
    start: datetime,
    days: int,
    seed: int,
    mechanism: str,
    weights: str,
    conveyance_auction: bool,
    out: Path | None,
) -> None:
    """Historical vs independent auction (the study) vs closed-loop auction on the same synthetic calls."""
    from core.auctions.conveyance import read_conveyance_model
    from core.closed_loop import run_closed_loop
    from core.io.dataset import write_dataset

    w = _weights(weights)
    conveyance = read_conveyance_model() if conveyance_auction else None
    if out is not None:
        _output_folder(out)
    result = run_closed_loop(
        _engine(None),
        start=start.date(),
        days=days,
        seed=seed,
        weights=w,
        mechanism=mechanism,
        conveyance=conveyance,
    )
    click.echo(
        f"SYNTHETIC calls: {days} day(s) from {start.date()}, seed {seed}; mechanism {mechanism}, weights {weights}"
    )
    click.echo(result.table())
    if out is not None:
        write_dataset(result.historical_data, out / "historical")
        write_dataset(result.closed_loop_data, out / "closed-loop")
        click.echo(f"wrote {out / 'historical'} and {out / 'closed-loop'}")


def _redis_url(url: str | None) -> str | None:
    """``--url`` or ``REDIS_URL``, checked to be a Redis URL before any work; None for neither."""
    import os

    from workers.queue import check_url

    chosen = url or os.environ.get("REDIS_URL")
    if chosen is not None:
        check_url(chosen)
    return chosen


_embedded_url_option = click.option(
    "--url", default=None, help="Redis URL (default: REDIS_URL; neither: an embedded Redis and workers)."
)


def _workers_option(default: int | None) -> Callable[[F], F]:
    """``--workers N``: the worker processes started with the embedded Redis."""
    return click.option(
        "--workers",
        "n_workers",
        type=click.IntRange(min=1 if default else 0),
        default=default,
        show_default=default is not None,
        help="Worker processes to start with the embedded Redis"
        + ("." if default else " (default: the number of cores)."),
    )


@main.command()
@click.option("--url", default=None, help="Redis URL (default: REDIS_URL).")
@click.option("--queue", "queues", multiple=True, help="Queue to work (repeatable; default: dispatch).")
@click.option("--burst", is_flag=True, help="Stop when the queues are empty.")
@_data_option
def worker(url: str | None, queues: tuple[str, ...], burst: bool, data_dir: Path | None) -> None:
    """Start an RQ worker that serves one data set (kept warm for every job)."""
    from workers.worker import run_worker

    redis_url = _redis_url(url)
    if redis_url is None:
        raise click.UsageError(
            "give --url or set REDIS_URL (a worker needs a Redis it shares with the submitter)"
        )
    run_worker(redis_url, queues=list(queues) or None, data_dir=data_dir, burst=burst)


@main.command()
@click.option("--date", "day", type=click.DateTime(["%Y-%m-%d"]), required=True, help="The day to replay.")
@click.option("--ccg", default=None, help="Only calls in this CCG (e.g. haringey).")
@_embedded_url_option
@_workers_option(2)
@click.option(
    "--wait/--no-wait", default=True, show_default=True, help="Wait for the results and print a summary."
)
@click.option("--chunk-size", type=click.IntRange(min=1), default=50, show_default=True)
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1), default=1800, show_default=True)
@_data_option
def replay(
    day: datetime,
    ccg: str | None,
    url: str | None,
    n_workers: int,
    wait: bool,
    chunk_size: int,
    timeout_s: float,
    data_dir: Path | None,
) -> None:
    """Evaluate every call of a day in the workers (historical vs auction) and print the day's summary."""
    from contextlib import ExitStack

    from workers.embedded import private_redis, spawn_workers

    ds = _dataset(data_dir)
    ds.require_days(day.date(), day.date(), what="replay")
    calls = ds.calls_on(day.date(), ccgs=[ccg] if ccg else None)
    if calls.empty:
        raise click.ClickException(f"no calls on {day.date()}" + (f" in {ccg}" if ccg else ""))
    with ExitStack() as stack:
        redis_url = _redis_url(url)
        if redis_url is None:
            redis_url = stack.enter_context(private_redis())
            stack.enter_context(spawn_workers(redis_url, n_workers, data_dir=data_dir))
            click.echo(f"embedded Redis at {redis_url} with {n_workers} worker(s)", err=True)
        _replay(redis_url, ds, ds.fingerprint(), calls, day, ccg, chunk_size, wait, timeout_s)


def _replay(
    redis_url: str,
    ds: Any,
    fingerprint: str,
    calls: Any,
    day: datetime,
    ccg: str | None,
    chunk_size: int,
    wait: bool,
    timeout_s: float,
) -> None:
    from workers.queue import connect, submit_calls
    from workers.queue import wait as wait_for
    from workers.results import read_results

    conn = connect(redis_url)
    label = f"replay {day.date()}" + (f" {ccg}" if ccg else "")

    def submit() -> Any:
        return submit_calls(conn, dataset=fingerprint, incident_ids=calls["incident_id"].tolist(), label=label,
                            chunk_size=chunk_size)  # fmt: skip

    run = submit()

    click.echo(
        f"run {run.run_id}: {len(calls):,} calls in {len(run.job_ids)} job(s); {run.enqueued} enqueued now"
    )
    if not wait:
        return
    with click.progressbar(length=len(calls), label="evaluating", file=sys.stderr) as bar:
        seen = [0]

        def show(progress: Any) -> None:
            bar.update(progress.done - seen[0])
            seen[0] = progress.done
            if progress.failures:
                raise click.ClickException("; ".join(f"{j}: {r}" for j, r in progress.failures.items()))

        if not wait_for(conn, run.run_id, timeout_s=timeout_s, on_progress=show, resubmit=submit):
            raise click.ClickException(
                f"run {run.run_id} not complete after {timeout_s:.0f} s; is a worker running?"
            )
    _print_day_summary(read_results(conn, run.run_id), ds)


def _print_day_summary(results: Any, ds: Any) -> None:
    from core.evaluation import has_bidder
    from core.stats import compare

    cat_a = results[results["category"].isin(["red1", "red2"])]
    bid = cat_a[has_bidder(cat_a)]
    c = compare(bid["historical_travel_s"], bid["winner_travel_s"])
    click.echo(f"data: {ds.meta.label}")
    click.echo(f"calls: {len(results):,}; Category A: {len(cat_a):,} ({len(bid):,} with an idle bidder)")
    click.echo(
        f"Category A mean simulated travel time: historical {c.mean_a_s:,.0f} s, auction {c.mean_b_s:,.0f} s"
    )
    share = float(bid["different"].mean()) if len(bid) else float("nan")
    click.echo(f"auction chose a different vehicle: {share:.1%}")


@main.command()
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on (127.0.0.1: this machine only).",
)
@click.option("--port", type=click.IntRange(1, 65535), default=8050, show_default=True)
@_embedded_url_option
@_workers_option(None)
@click.option("--tiles", default=None, help="Map tile URL template, or 'off' (default: OpenStreetMap).")
@_data_option
def serve(
    host: str, port: int, url: str | None, n_workers: int | None, tiles: str | None, data_dir: Path | None
) -> None:
    """Run the dashboard (replay, experiments, training); Ctrl-C stops it with its Redis and workers."""
    import dataclasses
    import os
    import signal
    from contextlib import ExitStack

    from dashboard.app import create_app
    from dashboard.settings import DashboardSettings
    from workers.embedded import private_redis, spawn_workers
    from workers.queue import connect

    def stop(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt  # SIGTERM too unwinds the embedded Redis and workers

    def redis_died(code: int) -> None:
        click.echo(f"the embedded Redis stopped unexpectedly (exit code {code}) and took every stored result "
                   f"with it; stopping. Start `bluelight serve` again.", err=True)  # fmt: skip
        os.kill(os.getpid(), signal.SIGTERM)

    if host not in ("127.0.0.1", "localhost", "::1"):
        click.echo(f"warning: --host {host}: the dashboard has no login; anyone who can reach this machine on "
                   f"port {port} can use it", err=True)  # fmt: skip
    _port_free(host, port)

    if not logging.getLogger().isEnabledFor(logging.INFO):
        logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request unless -v
    settings = DashboardSettings.from_env()
    if tiles is not None:
        settings = dataclasses.replace(
            settings, tile_url=None if tiles.lower() in ("", "off", "none") else tiles
        )
    ds = _dataset(data_dir)
    previous = signal.signal(signal.SIGTERM, stop)
    try:
        with ExitStack() as stack:
            redis_url = _redis_url(url)
            if redis_url is None:
                redis_url = stack.enter_context(private_redis(on_exit=redis_died))
                n = (os.cpu_count() or 1) if n_workers is None else n_workers
                stack.enter_context(spawn_workers(redis_url, n, data_dir=data_dir))
                click.echo(f"embedded Redis at {redis_url} with {n} worker(s)", err=True)
            app = create_app(settings, conn=connect(redis_url), redis_url=redis_url, ds=ds)
            click.echo(f"Bluelight on http://{host}:{port}/ serving {ds.meta.label}; Ctrl-C stops", err=True)
            app.run(host=host, port=port, debug=False)
    except KeyboardInterrupt:
        click.echo("stopped", err=True)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _port_free(host: str, port: int) -> None:
    """Refuse a port something already listens on, before anything starts (and before "running on")."""
    import socket

    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as werkzeug does: TIME_WAIT is not "in use"
        try:
            s.bind((host, port))
        except OSError as err:
            msg = (
                f"--port {port}: cannot listen on {host}:{port} ({err.strerror}); is another server using it?"
            )
            raise click.ClickException(msg) from err


@main.command("network")
@_network_option
def network_info(network: Path | None) -> None:
    """What a road network holds and what its import dropped."""
    from core.io.network import open_network

    net = open_network(network)
    click.echo(
        f"{net.name}: {net.n_nodes:,} nodes, {net.n_arcs:,} arcs, {net.arc_length_m.sum() / 2000:,.0f} km of road"
    )
    click.echo(net.report.summary())


@main.command()
@_network_option
def demo(network: Path | None) -> None:
    """Show the routing engine at work: the nearest ambulance station to a few London calls, by profile and hour."""
    from core.demo import DEMO_CALLS, nearest_stations

    engine = _engine(network)
    click.echo("Nearest London Ambulance Service station to each call, by profile (minutes:seconds)\n")
    table = nearest_stations(engine, DEMO_CALLS)
    click.echo(table.to_string(index=False))
    click.echo(f"\n{ATTRIBUTION}")


from bluelight import cli_journeys  # noqa: E402,F401  (attaches the observed-journeys commands to main)
