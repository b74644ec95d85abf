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

from core.errors import BluelightError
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


# the commands by topic attach themselves to ``main``
from bluelight import cli_data, cli_experiments, cli_journeys, cli_workers  # noqa: E402,F401
