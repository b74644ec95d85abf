"""``bluelight feed``: a recorded day played into the live API, as a CAD would send it."""

from __future__ import annotations

import json
import sys
from datetime import datetime
from pathlib import Path

import click

from bluelight.options import data_option, read_data


@click.command()
@data_option
@click.option("--date", "day", type=click.DateTime(["%Y-%m-%d"]), required=True, help="The day to play.")
@click.option(
    "--speed",
    type=click.FloatRange(min=0.01),
    default=10.0,
    show_default=True,
    help="Times real time (10: a day in 2.4 hours).",
)
@click.option(
    "--from",
    "start_hour",
    type=click.FloatRange(0, 24),
    default=0.0,
    show_default=True,
    help="Start at this local hour of the day.",
)
@click.option(
    "--hours",
    type=click.FloatRange(min=0.01, max=24),
    default=24.0,
    show_default=True,
    help="How many hours of the day to play.",
)
@click.option("--url", default="http://127.0.0.1:8050", show_default=True, help="The dashboard's address.")
@click.option(
    "--token",
    envvar="BLUELIGHT_API_TOKEN",
    required=True,
    help="The API's token (env BLUELIGHT_API_TOKEN; `bluelight serve` prints a generated one).",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Also write the summary and every call's latency here.",
)
def feed(
    data_dir: Path | None,
    day: datetime,
    speed: float,
    start_hour: float,
    hours: float,
    url: str,
    token: str,
    json_out: Path | None,
) -> None:
    """Play a recorded day's calls and vehicle statuses into the live API; report each recommendation's latency."""
    from bluelight.feed import play, timeline

    ds = read_data(data_dir)
    messages = timeline(ds, day.date(), start_hour=start_hour, hours=hours)
    if not messages:
        raise click.ClickException(
            f"no calls on {day:%Y-%m-%d} from {start_hour:g} h for {hours:g} h in {ds.meta.label}"
        )
    calls = sum(m.incident_id is not None for m in messages)
    span = (messages[-1].time - messages[0].time).total_seconds()
    click.echo(
        f"{ds.meta.label}: {calls:,} calls and {len(messages) - calls:,} statuses over {span / 3600:.2f} h, "
        f"played in {span / speed / 60:.1f} min at ×{speed:g} into {url}",
        err=True,
    )
    with click.progressbar(length=len(messages), label="feeding", file=sys.stderr) as bar:
        report = play(messages, url=url, token=token, speed=speed, on_sent=bar.update)
    p = report.percentiles()
    rate = report.sent / report.wall_s if report.wall_s else float("nan")
    click.echo(
        f"sent {report.sent:,} messages in {report.wall_s:.1f} s ({rate:.2f}/s), {report.calls:,} calls; "
        f"worst lag behind schedule {report.lag_s:.2f} s; {report.retries} retries"
    )
    if p:
        click.echo(
            "POST to readable recommendation: "
            + ", ".join(f"{k} {v * 1000:,.0f} ms" for k, v in p.items())
            + f" (n = {len(report.latency_s):,}; polled every 20 ms)"
        )
    if report.unanswered:
        click.echo(
            f"{len(report.unanswered)} call(s) had no recommendation in time: {', '.join(report.unanswered[:5])}"
        )
    for path, why in report.refused[:10]:
        click.echo(f"refused {path}: {why}", err=True)
    if len(report.refused) > 10:
        click.echo(f"… and {len(report.refused) - 10:,} more refused", err=True)
    if json_out is not None:
        summary = {
            "sent": report.sent,
            "calls": report.calls,
            "wall_s": report.wall_s,
            "lag_s": report.lag_s,
            "retries": report.retries,
            "percentiles_s": p,
            "latency_s": report.latency_s,
            "unanswered": report.unanswered,
            "refused": report.refused,
            "speed": speed,
        }
        json_out.write_text(json.dumps(summary, indent=1))
    if report.unanswered or report.refused:
        raise SystemExit(1)
