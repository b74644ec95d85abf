"""``bluelight worker``, ``replay`` and ``serve``: the commands that run with Redis and workers."""

from __future__ import annotations

import logging
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

import click

from bluelight.options import (
    chosen_redis_url,
    data_option,
    embedded_url_option,
    read_data,
    workers_option,
)


@click.command()
@click.option("--url", default=None, help="Redis URL (default: REDIS_URL).")
@click.option("--queue", "queues", multiple=True, help="Queue to work (repeatable; default: dispatch).")
@click.option("--burst", is_flag=True, help="Stop when the queues are empty.")
@click.option(
    "--processes",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Workers forked after the data set is read, sharing it (one read, one set-up, one copy in memory).",
)
@data_option
def worker(
    url: str | None, queues: tuple[str, ...], burst: bool, processes: int, data_dir: Path | None
) -> None:
    """Start an RQ worker that serves one data set (kept warm for every job), or a pool of them."""
    from workers.worker import run_worker

    redis_url = chosen_redis_url(url)
    if redis_url is None:
        raise click.UsageError(
            "give --url or set REDIS_URL (a worker needs a Redis it shares with the submitter)"
        )
    run_worker(redis_url, queues=list(queues) or None, data_dir=data_dir, burst=burst, processes=processes)


@click.command()
@click.option("--date", "day", type=click.DateTime(["%Y-%m-%d"]), required=True, help="The day to replay.")
@click.option("--ccg", default=None, help="Only calls in this CCG (e.g. haringey).")
@embedded_url_option
@workers_option(2)
@click.option(
    "--wait/--no-wait", default=True, show_default=True, help="Wait for the results and print a summary."
)
@click.option(
    "--chunk-size", type=click.IntRange(min=1), default=200, show_default=True, help="Calls per worker job."
)
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1), default=1800, show_default=True)
@data_option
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

    ds = read_data(data_dir)
    ds.require_days(day.date(), day.date(), what="replay")
    calls = ds.calls_on(day.date(), ccgs=[ccg] if ccg else None)
    if calls.empty:
        raise click.ClickException(f"no calls on {day.date()}" + (f" in {ccg}" if ccg else ""))
    with ExitStack() as stack:
        redis_url = chosen_redis_url(url)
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
        return submit_calls(
            conn,
            dataset=fingerprint,
            incident_ids=calls["incident_id"].tolist(),
            label=label,
            chunk_size=chunk_size,
        )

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
    from core.study.calls import has_bidder
    from core.study.stats import compare

    cat_a = results[results["category"].isin(["red1", "red2"])]
    bid = cat_a[has_bidder(cat_a)]
    c = compare(bid["historical_travel_s"], bid["winner_travel_s"])
    click.echo(f"data: {ds.meta.label}")
    click.echo("estimator: corrected, neighbourhood: london (docs: the corrected estimator)")
    click.echo(f"calls: {len(results):,}; Category A: {len(cat_a):,} ({len(bid):,} with an idle bidder)")
    click.echo(
        f"Category A mean simulated travel time: historical {c.mean_a_s:,.0f} s, auction {c.mean_b_s:,.0f} s"
    )
    share = float(bid["different"].mean()) if len(bid) else float("nan")
    click.echo(f"auction chose a different vehicle: {share:.1%}")


@click.command()
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on (127.0.0.1: this machine only).",
)
@click.option("--port", type=click.IntRange(1, 65535), default=8050, show_default=True)
@embedded_url_option
@workers_option(None)
@click.option("--tiles", default=None, help="Map tile URL template, or 'off' (default: OpenStreetMap).")
@click.option(
    "--state",
    "state",
    default=None,
    metavar="DIR|off",
    help="Where the embedded Redis keeps live calls, decisions, classes and the API token across restarts "
    "(default: BLUELIGHT_STATE, else the user's data folder; off: nothing kept).",
)
@data_option
def serve(
    host: str,
    port: int,
    url: str | None,
    n_workers: int | None,
    tiles: str | None,
    state: str | None,
    data_dir: Path | None,
) -> None:
    """Run the dashboard (replay, experiments, training); Ctrl-C stops it with its Redis and workers."""
    import dataclasses
    import os
    import signal
    from contextlib import ExitStack

    from dashboard.app import create_app
    from dashboard.settings import DashboardSettings, is_loopback
    from workers.embedded import private_redis, spawn_workers
    from workers.queue import connect

    def stop(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt  # SIGTERM too unwinds the embedded Redis and workers

    def redis_died(code: int) -> None:
        click.echo(
            f"the embedded Redis stopped unexpectedly (exit code {code}) and took every stored result "
            f"with it; stopping. Start `bluelight serve` again.",
            err=True,
        )
        os.kill(os.getpid(), signal.SIGTERM)

    settings = DashboardSettings.from_env()
    if not is_loopback(host):
        settings = dataclasses.replace(settings, login=True)
    if settings.login:
        click.echo(
            f"sign-in is on (--host {host}): add users with `bluelight user create NAME --role "
            "dispatcher|trainer --url REDIS_URL` (the Redis this serve uses)",
            err=True,
        )
    _port_free(host, port)

    if not logging.getLogger().isEnabledFor(logging.INFO):
        logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request unless -v
    if tiles is not None:
        settings = dataclasses.replace(
            settings, tile_url=None if tiles.lower() in ("", "off", "none") else tiles
        )
    ds = read_data(data_dir)
    previous = signal.signal(signal.SIGTERM, stop)
    try:
        with ExitStack() as stack:
            redis_url = chosen_redis_url(url)
            if redis_url is None:
                state_dir = state_folder(state)
                redis_url = stack.enter_context(private_redis(on_exit=redis_died, state_dir=state_dir))
                n = (os.cpu_count() or 1) if n_workers is None else n_workers
                stack.enter_context(spawn_workers(redis_url, n, data_dir=data_dir))
                kept = f"keeping its data in {state_dir}" if state_dir else "keeping nothing across restarts"
                click.echo(f"embedded Redis at {redis_url} with {n} worker(s), {kept}", err=True)
            app = create_app(settings, conn=connect(redis_url), redis_url=redis_url, ds=ds)
            click.echo(f"Bluelight on http://{host}:{port}/ serving {ds.meta.label}; Ctrl-C stops", err=True)
            app.run(host=host, port=port, debug=False)  # returns on Ctrl-C: the web server catches it
    except KeyboardInterrupt:
        pass  # SIGTERM (``stop``), or Ctrl-C before the web server runs
    finally:
        signal.signal(signal.SIGTERM, previous)
    click.echo("stopped", err=True)  # the workers and the embedded Redis too


def state_folder(state: str | None) -> Path | None:
    """``--state``: a folder, ``off`` (None), or by default ``BLUELIGHT_STATE`` or the user's data folder's."""
    from core.io.folders import user_folder

    return user_folder("BLUELIGHT_STATE", "redis", kind="data", chosen=state)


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
