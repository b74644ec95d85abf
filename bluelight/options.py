"""The options and helpers the ``bluelight`` commands share: data, engine, output folders, simulated days, Redis.

Each checks what it can before a command's work starts (an output folder that cannot be written, a year the
calendar cannot simulate, a string that is not a Redis URL), so long runs never fail at their end.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from typing import Any, TypeVar

import click

from core.clock import LONDON_TZ
from core.study.evaluation import ESTIMATORS, NEIGHBOURHOODS
from core.study.idle import DEFAULT_IDLE_MODEL, IDLE_MODELS

F = TypeVar("F", bound=Callable[..., Any])


def shown(item: str | None) -> str | None:
    """What a progress bar shows of its latest item: the item, as the step told it."""
    return item


def parse_at(_ctx: click.Context, _param: click.Parameter, value: str | None) -> datetime:
    """``--at``: an ISO date-time (London time without an offset), or now."""
    if value is None:
        return datetime.now(LONDON_TZ)
    from core.io.points import parse_time

    try:
        return parse_time(value)
    except ValueError as err:
        msg = f"{value!r} is not an ISO date-time such as 2016-01-04T08:30"
        raise click.BadParameter(msg) from err


network_option = click.option(
    "--network",
    type=click.Path(path_type=Path),
    default=None,
    help="Road network: a .npz artefact, an OSMnx .graphml file or a folder with nodes.csv and edges.csv "
    "(default: the bundled Greater London network).",
)


def road_engine(network: Path | None) -> Any:
    """The routing engine on ``--network`` (default: the bundled Greater London network)."""
    from core.io import open_engine, open_network

    return open_engine(open_network(network))


data_option = click.option(
    "--data",
    "data_dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    envvar="BLUELIGHT_DATA",
    help="Data set folder (generated or a validated export; env BLUELIGHT_DATA). Default: the bundled synthetic "
    "demo week.",
)

idle_model_option = click.option(
    "--idle-model",
    type=click.Choice(IDLE_MODELS),
    default=DEFAULT_IDLE_MODEL,
    show_default=True,
    help="Where idle vehicles are taken to be: home-then-wait (drive home at the route's pace, then wait; closer "
    "to the synthetic truth) or interpolate (the study's: uniformly along the route to the next dispatch).",
)


def estimator_options(f: F) -> F:
    """``--estimator`` and ``--neighbourhood`` (:mod:`core.study.evaluation`): the corrected estimator by default."""
    f = click.option(
        "--neighbourhood",
        type=click.Choice(NEIGHBOURHOODS),
        default="london",
        show_default=True,
        help="Who bids: london, every staffed idle vehicle that could beat the historical one (needs the "
        "vehicles' shifts); study, the idle vehicles within --area-km2 of the call, as the study had it.",
    )(f)
    return click.option(
        "--estimator",
        type=click.Choice(ESTIMATORS),
        default="corrected",
        show_default=True,
        help="corrected: the historical side is the first allocation's first arrival and the auction is held "
        "when it was sent (needs arrival times); study: the vehicle flagged first, the auction at the call time, "
        "to reproduce the study.",
    )(f)


def read_data(data_dir: Path | None) -> Any:
    """``--data``: the data set folder, read and validated (default: the bundled synthetic demo week)."""
    from core.io.dataset import bundled_demo_path, read_dataset

    return read_dataset(data_dir or bundled_demo_path())


YEARS = (1970, 2100)
"""Years a simulation may cover (London's time-zone rules and the calendar are known for them)."""
MAX_DAYS = 3660
"""The longest simulation a command accepts (ten years)."""


def plausible_start(_ctx: click.Context, param: click.Parameter, value: datetime | None) -> datetime | None:
    """A simulation's first day, refused outside :data:`YEARS`."""
    if value is not None and not YEARS[0] <= value.year <= YEARS[1]:
        msg = f"{value.date()} is outside the years {YEARS[0]}-{YEARS[1]} a simulation can cover"
        raise click.BadParameter(msg, param=param)
    return value


def output_folder(out: Path, *, force: bool = False) -> Path:
    """Check a results folder before any work: not a file, creatable, and not a data set unless ``force``.

    Commands call it before their work starts, so that a year's run is never lost to a path it cannot write.
    """
    from core.records.incidents import TABLES

    if out.exists() and not out.is_dir():
        raise click.ClickException(f"--out {out}: a file is in the way (a folder is written there)")
    if not force and out.is_dir() and any(next(out.glob(f"{t}.*"), None) for t in TABLES):
        raise click.ClickException(f"--out {out} holds a data set already; give --force to replace it")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise click.ClickException(f"--out {out}: cannot create the folder ({err.strerror})") from err
    return out


engine_choice = click.Choice(["blue-light", "blue-light-literature", "civilian"])


stations_option = click.option(
    "--stations",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="LFB stations: name,lat,lon (or easting,northing). Default: the bundled LFB stations of 2009.",
)


def weights_of(spec: str) -> dict[str, float]:
    """``--weights``: a preset of the bundled weights file, or a JSON file of the same shape (preset ``study``)."""
    from core.dispatch import read_weights

    return read_weights(path=Path(spec)) if spec.endswith(".json") else read_weights(spec)


def _demo_monday() -> str:
    from core.io import bundled_demo_start

    return bundled_demo_start().isoformat()


def simulated_days(days: int, max_days: int = MAX_DAYS) -> Callable[[F], F]:
    """``--start``, ``--days`` and ``--seed`` of the commands that simulate synthetic days of their own."""

    def add(f: F) -> F:
        f = click.option("--seed", type=int, default=2016, show_default=True)(f)
        f = click.option("--days", type=click.IntRange(1, max_days), default=days, show_default=True)(f)
        return click.option(
            "--start",
            type=click.DateTime(["%Y-%m-%d"]),
            default=_demo_monday,
            show_default="the bundled demo week's Monday",
            callback=plausible_start,
        )(f)

    return add


def out_folder(name: str) -> Callable[[F], F]:
    """``--out``, a results folder defaulting to ``out/<name>``."""
    return click.option(
        "--out",
        type=click.Path(path_type=Path, file_okay=False),
        default=Path("out") / name,
        show_default=True,
    )


def chosen_redis_url(url: str | None) -> str | None:
    """``--url`` or ``REDIS_URL``, checked to be a Redis URL before any work; None for neither."""
    import os

    from workers.queue import check_url

    chosen = url or os.environ.get("REDIS_URL")
    if chosen is not None:
        check_url(chosen)
    return chosen


embedded_url_option = click.option(
    "--url", default=None, help="Redis URL (default: REDIS_URL; neither: an embedded Redis and workers)."
)


def workers_option(default: int | None) -> Callable[[F], F]:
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


seeds_option = click.option(
    "--seeds",
    type=click.IntRange(1, 50),
    default=1,
    show_default=True,
    help="Worlds: seeds --seed, --seed+1, ...; with more than one, each world's figures and their mean over worlds.",
)
"""``--seeds N`` of the controls: N worlds, each one job when run on workers (:mod:`core.study.seeds`)."""


def sweep_options(f: F) -> F:
    """``--url`` and ``--workers`` of the commands whose simulations are a sweep (:mod:`core.simulation.sweep`).

    Neither: every simulation runs in this process. ``--url``: one job each for the workers on that Redis (on
    this machine or others). ``--workers N`` without ``--url``: an embedded Redis and N workers started here.
    """
    f = click.option(
        "--workers",
        "n_workers",
        type=click.IntRange(min=1),
        default=None,
        help="Run the simulations on N workers started here with an embedded Redis (default: in this process).",
    )(f)
    return click.option(
        "--url",
        default=None,
        help="Run the simulations as jobs for the workers on this Redis (default: in this process).",
    )(f)


@contextmanager
def sweep_runner(
    url: str | None, n_workers: int | None, engine: Any, items: int, label: str
) -> Iterator[Any]:
    """The sweep's :data:`~core.simulation.sweep.Mapper` ``--url``/``--workers`` chose, with a bar of ``items`` items.

    Through workers the bar counts items done and says how many are running.
    """
    from contextlib import ExitStack

    from core.simulation.sweep import in_process

    if url is not None and n_workers is not None:
        raise click.UsageError("--url runs on the workers of that Redis, --workers starts its own: give one")
    with ExitStack() as stack:
        bar = stack.enter_context(
            click.progressbar(length=items, label=label, file=sys.stderr, item_show_func=shown)
        )
        if url is None and n_workers is None:
            yield in_process(engine, progress=lambda item: bar.update(1, str(item.get("label", ""))))
            return
        from workers.embedded import private_redis, spawn_workers
        from workers.queue import check_url, connect
        from workers.sweeps import SweepProgress, through_workers

        if url is not None:
            check_url(url)
        else:
            url = stack.enter_context(private_redis())
            stack.enter_context(spawn_workers(url, n_workers or 1))
        seen = [0]

        def show(p: SweepProgress) -> None:
            bar.update(p.done - seen[0], f"{p.running} running")
            seen[0] = p.done

        yield through_workers(connect(url), on_progress=show)
