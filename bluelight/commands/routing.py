"""``bluelight eta``, ``network`` and ``demo``: the road network and the routing engine."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import click

from bluelight.options import network_option, output_folder, parse_at, road_engine
from core.routing.profiles import PROFILE_NAMES

ATTRIBUTION = (
    "Road network: Ordnance Survey road centre-lines (2001), contains OS data (c) Crown copyright and database "
    "right, with TfL speed limits (2011), Open Government Licence; via the shp2graph R package. Stations: "
    "(c) OpenStreetMap contributors, ODbL 1.0."
)


@click.command()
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
    "--at", "depart", callback=parse_at, help="Departure time, ISO (naive = London time). Default: now."
)
@click.option("--nearest", is_flag=True, help="Only the fastest source for each target.")
@click.option(
    "--quantiles",
    default=None,
    help="Levels such as 0.1,0.5,0.9: add each drive's quantiles (eta_p10_s, ...) from the profile's spread.",
)
@click.option(
    "--within",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Seconds: add the chance of arriving within them (p_within_s), from the profile's spread.",
)
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), help="Output CSV (default: stdout).")
@network_option
def eta(
    sources: Path,
    targets: Path,
    profile: str,
    depart: datetime,
    nearest: bool,
    quantiles: str | None,
    within: float | None,
    out: Path | None,
    network: Path | None,
) -> None:
    """Travel times from every source to every target: target_id,source_id,eta_s,distance_m,snap_m.

    With --quantiles or --within, also how sure the profile is (a profile fitted to real journeys carries its
    spread; the others answer points only, and say so).
    """
    from core.io.points import read_points
    from core.routing.eta import eta_table, with_spread

    levels = None if quantiles is None else _levels(quantiles)
    src, tgt = read_points(sources), read_points(targets)
    if out is not None:
        output_folder(out.parent, force=True)  # one file among others: only the folder must be writable
    engine = road_engine(network)
    router = engine.router(profile)
    table = eta_table(engine, router, src, tgt, depart=depart, nearest=nearest)
    if levels is not None or within is not None:
        spread = router.profile.spread
        if spread is None:
            click.echo(
                f"profile {router.profile.name} has no spread (it was not fitted to real journeys): points only",
                err=True,
            )
        else:
            table = with_spread(table, spread, levels=levels, within_s=within)
    text = table.to_csv(index=False, float_format="%.1f")
    if out is None:
        click.echo(text, nl=False)
    else:
        out.write_text(text)
        click.echo(f"wrote {len(table):,} rows to {out}", err=True)


def _levels(text: str) -> tuple[float, ...]:
    """``--quantiles`` as numbers, checked (sorted, each in (0, 1): :func:`core.routing.spread.check_levels`)."""
    from core.errors import ConfigError
    from core.routing.spread import check_levels

    try:
        values = [float(x) for x in text.split(",")]
    except ValueError as err:
        raise ConfigError(f"--quantiles {text}: not a list of numbers such as 0.1,0.5,0.9") from err
    return check_levels(values)


@click.command("network")
@network_option
def network_info(network: Path | None) -> None:
    """What a road network holds and what its import dropped."""
    from core.io.network import open_network

    net = open_network(network)
    click.echo(
        f"{net.name}: {net.n_nodes:,} nodes, {net.n_arcs:,} arcs, {net.arc_length_m.sum() / 2000:,.0f} km of road"
    )
    click.echo(net.report.summary())


@click.command()
@network_option
def demo(network: Path | None) -> None:
    """Show the routing engine at work: the nearest ambulance station to a few London calls, by profile and hour."""
    from core.io.geography import load_geography
    from core.io.reference import las_stations
    from core.routing.demo import DEMO_CALLS, nearest_stations

    engine = road_engine(network)
    click.echo("Nearest London Ambulance Service station to each call, by profile (minutes:seconds)\n")
    table = nearest_stations(engine, DEMO_CALLS, las_stations(load_geography()))
    click.echo(table.to_string(index=False))
    click.echo(f"\n{ATTRIBUTION}")
