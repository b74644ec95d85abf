"""Replay page callbacks: start a day in the workers, follow its progress, and review the selected call.

The clock runs in the browser (``bluelight.clock`` and ``bluelight.visibleCalls`` in assets/bluelight.js): it
advances the simulated time and shows the calls it has passed without a round trip. Selecting a call (a point on
the map, not a cluster; or a row of the list) is also decided there (``bluelight.selectCall``). The server
answers once per poll with progress, the KPIs and list up to the clock, and the fleet at the clock.
"""

from __future__ import annotations

import math
from datetime import date, datetime, time, timedelta
from typing import Any

import numpy as np
import pandas as pd
from dash import ALL, Input, Output, State, html, no_update
from redis.exceptions import RedisError

from core.clock import LONDON_TZ
from core.closed_loop.replay_world import ClosedLoopWorld
from core.errors import BluelightError
from core.records.calibration import reap_level_at
from core.records.kpis import calls_waiting
from core.study.calls import auction_kpis, category_a_gains
from dashboard import ids
from dashboard.figures import bid_breakdown_figure, stack_sparkline
from dashboard.geojson import bidders_collection, day_calls, fleet_collection, ready_flags
from dashboard.layout.map import LONDON_VIEW
from dashboard.layout.replay import area_outline
from dashboard.layout.review import (
    bid_table,
    call_list,
    day_summary,
    detail_viewport,
    fitting_viewport,
    kpi_panel,
    review_cards,
    route_lines,
    shown_chart,
    world_card,
    world_kpi_panel,
    world_marker,
)
from dashboard.registry import callback, clientside
from dashboard.services import services, user_message

__all__ = ["LIST_LENGTH", "day_so_far", "poll_progress", "show_area", "show_call", "start_day"]

LIST_LENGTH = 15
"""Calls in the "latest calls" list."""
WHOLE_DAY_KEPT = 64
"""Whole-day summaries kept (by run and result count): its bootstrap CI costs about 25 ms, and a playing replay
polls every second."""
_WHOLE_DAY: dict[tuple[str, int, int, int], Any] = {}

NO_WORKER = (
    "No worker is running, so nothing is being evaluated: start one with "
    "`bluelight worker --url {url}` (or run `bluelight serve` without REDIS_URL, which starts its own)."
)
EMPTY = {"type": "FeatureCollection", "features": []}


_RUN_FIELDS: dict[str, type | tuple[type, ...]] = {
    "run_id": str,
    "day": str,
    "area": str,
    "categories": list,
    "total": int,
    "start": int,
    "end": int,
}


def _run_meta(raw: object) -> dict[str, Any] | None:
    """The replay's run as the browser sent it back, if well formed (else None: the browser may hold anything)."""
    if not isinstance(raw, dict) or any(not isinstance(raw.get(k), t) for k, t in _RUN_FIELDS.items()):
        return None
    try:
        date.fromisoformat(raw["day"])
    except ValueError:
        return None
    return raw


MALFORMED_RUN = "The page's replay is malformed: choose the day again."


def _day_bounds(day: date) -> tuple[int, int]:
    """London midnight to midnight of ``day``, in epoch seconds (23 or 25 hours on the clock-change days)."""
    start = datetime.combine(day, time(), LONDON_TZ)
    end = datetime.combine(day + timedelta(days=1), time(), LONDON_TZ)
    return int(start.timestamp()), int(end.timestamp())


@callback(
    Output(ids.RUN, "data"),
    Output(ids.DAY_CALLS, "data"),
    Output(ids.MESSAGE, "children"),
    Output(ids.STACK_CHART, "figure"),
    Input(ids.DATE, "date"),
    Input(ids.CCG, "value"),
    Input(ids.CATEGORIES, "value"),
)
def start_day(day: str | None, area: str | None, categories: list[str] | None) -> tuple[Any, Any, str, Any]:
    """Submit the chosen day (area, categories) to the workers; send its calls and its stack to the page."""
    if not day:
        return None, None, "", no_update
    s = services()
    try:
        the_day = date.fromisoformat(str(day)[:10])
    except ValueError:
        return None, None, f"{day!r} is not a date such as 2016-01-05", no_update
    if not isinstance(area, str | None) or not (
        categories is None or (isinstance(categories, list) and all(isinstance(c, str) for c in categories))
    ):
        return (
            None,
            None,
            "The area or categories sent by the page are malformed: choose them again.",
            no_update,
        )
    try:
        run, study, calls = s.submit_day(the_day, area or None, categories or None)
        warning = "" if s.workers_running() else NO_WORKER.format(url=s.redis_url)
    except (RedisError, BluelightError) as err:
        return None, None, user_message(err, s.redis_url), no_update
    start, end = _day_bounds(the_day)
    s.prepare_day(start, end)
    meta = {
        "run_id": run.run_id,
        "study_run_id": study.run_id,
        "day": str(the_day),
        "area": area or "",
        "categories": categories or [],
        "total": len(calls),
        "start": start,
        "end": end,
    }
    sent = s.first_dispatch(calls["incident_id"])
    at = pd.date_range(
        pd.Timestamp(start, unit="s", tz="UTC"), pd.Timestamp(end, unit="s", tz="UTC"), freq="5min"
    )
    stack = stack_sparkline(
        at,
        calls_waiting(calls["call_time"], sent, at),
        synthetic=s.ds.meta.synthetic,
        reap_level=reap_level_at(s.ds, at),
    )
    return meta, day_calls(calls, sent), warning, stack


@callback(
    Output(ids.PROGRESS, "value"),
    Output(ids.PROGRESS, "max"),
    Output(ids.PROGRESS_TEXT, "children"),
    Output(ids.READY, "data"),
    Output(ids.MESSAGE, "children", allow_duplicate=True),
    Input(ids.POLL, "n_intervals"),
    Input(ids.RUN, "data"),
    State(ids.READY, "data"),
    State(ids.PROGRESS_TEXT, "children"),
    prevent_initial_call=True,
)
def poll_progress(
    _n: int, run: dict[str, Any] | None, ready: list[int] | None, shown: str | None
) -> tuple[Any, ...]:
    """Progress of the day's evaluation, at once and then each poll; newly evaluated calls stop being pending."""
    if not run:
        return "0", "1", "Choose a day to start.", None, no_update
    run = _run_meta(run)
    if run is None:
        return "0", "1", "Choose a day to start.", None, MALFORMED_RUN
    s = services()
    try:
        p = s.progress(run["run_id"])
        text = f"{p.done:,} of {p.total:,} calls evaluated" + (" ✓" if p.complete else "")
        message = "; ".join(f"A job failed ({job}): {why}" for job, why in p.failures.items())
        if not p.complete and not message and not s.workers_running():
            message = NO_WORKER.format(url=s.redis_url)
        if text == shown and ready is not None and len(ready) == p.total and not message:
            return (no_update,) * 5  # nothing new: send nothing
        flags: Any = no_update
        if ready is None or len(ready) != p.total or sum(ready) != p.done:
            done: list[str] = s.results(run["run_id"])["incident_id"].tolist() if p.done else []
            flags = ready_flags(_run_calls(run)["incident_id"].tolist(), done)
    except RedisError as err:
        return no_update, no_update, no_update, no_update, user_message(err, s.redis_url)
    return str(p.done), str(max(p.total, 1)), text, flags, message


def _run_calls(run: dict[str, Any]) -> pd.DataFrame:
    s = services()
    day = date.fromisoformat(run["day"])
    return s.calls(day, run["area"] or None, run["categories"] or None)


def _clock_time(clock: object, run: dict[str, Any]) -> pd.Timestamp:
    """The replay clock's time (the day's start until it runs, or when the browser sent something else)."""
    t = clock.get("t") if isinstance(clock, dict) else None
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        t = run["start"]
    return pd.Timestamp(float(t), unit="s", tz="UTC")


@callback(
    Output(ids.KPIS, "children"),
    Output(ids.CALL_LIST, "children"),
    Output(ids.FLEET_LAYER, "data"),
    Output(ids.VIEW_KEY, "data"),
    Input(ids.POLL, "n_intervals"),
    Input(ids.RUN, "data"),
    State(ids.CLOCK, "data"),
    State(ids.SELECTED, "data"),
    State(ids.VIEW_KEY, "data"),
    State(ids.WORLD_READY, "data"),
    prevent_initial_call=True,
)
def day_so_far(
    _n: int,
    run: dict[str, Any] | None,
    clock: dict[str, Any] | None,
    selected: str | None,
    drawn: dict[str, Any] | None,
    world_ready: Any,
) -> tuple[Any, ...]:
    """KPIs of the calls the clock has passed, the latest of them as a list, and the fleet at the clock.

    With a closed-loop world ready (``world_ready``, its run id) the fleet is the world's, and the KPIs set the
    world beside the record. Each is sent only when what it shows has changed since the last poll (``drawn``), so
    a paused page costs nothing and a list being clicked is not redrawn under the pointer.
    """
    run = _run_meta(run) if run else None
    if run is None:
        return "", "", EMPTY, None
    s = services()
    now = _clock_time(clock, run)
    try:
        results = s.results(run["run_id"])
        study = s.results(run["study_run_id"]) if isinstance(run.get("study_run_id"), str) else None
    except RedisError:
        return (no_update,) * 4  # poll_progress says what is wrong
    world = _world(world_ready)
    key = {
        "run": run["run_id"],
        "t": now.value,
        "done": len(results),
        "study_done": 0 if study is None else len(study),
        "selected": selected,
        "world": world_ready if world else None,
    }
    last = drawn or {}
    if key == last:
        return (no_update,) * 4
    calls = _run_calls(run)
    passed = calls[calls["call_time"] <= now]
    latest = passed.iloc[::-1].head(LIST_LENGTH)
    so_far = results[results["call_time"] <= now] if len(results) else results
    moved = (last.get("run"), last.get("t"), last.get("world")) != (key["run"], key["t"], key["world"])
    fleet = fleet_collection((world.fleet if world else s.fleet()).at(now)) if moved else no_update
    study_so_far = None if study is None or not len(study) else auction_kpis(study[study["call_time"] <= now])
    relation = s.engine_error("blue-light")

    def real_gain(of: pd.DataFrame) -> float | None:
        gains = category_a_gains(of) if len(of) else np.zeros(0)
        return float(relation.expected(gains).mean()) if len(gains) else None

    clock_at = now.tz_convert(LONDON_TZ).strftime("%H:%M")
    kpis: list[Any] = [
        html.H4(f"So far (to {clock_at})"),
        kpi_panel(auction_kpis(so_far), study_so_far, real_gain_s=real_gain(so_far))
        if len(so_far)
        else html.P(
            "No evaluated call before the clock yet: press Play, or jump to a time.", className="muted"
        ),
    ]
    if world:
        kpis.append(world_kpi_panel(world.kpis(passed), world.config))
    # the whole day changes only as results arrive, not with the clock: made once per result count, not per poll
    whole_key = (run["run_id"], key["done"], key["study_done"], len(calls))
    whole = _WHOLE_DAY.get(whole_key)
    if whole is None:
        whole = day_summary(results, study, real_gain(results), total=len(calls))
        if len(_WHOLE_DAY) >= WHOLE_DAY_KEPT:
            _WHOLE_DAY.clear()
        _WHOLE_DAY[whole_key] = whole
    kpis += [html.H4("The whole day"), whole]
    return kpis, call_list(latest, results, selected), fleet, key


def _world(world_ready: object) -> ClosedLoopWorld | None:
    """The closed-loop world the page says is ready, if it is (None: draw the record)."""
    if not isinstance(world_ready, str):
        return None
    try:
        return services().world(world_ready)
    except RedisError:
        return None


@callback(
    Output(ids.DETAIL, "children"),
    Output(ids.ROUTES_LAYER, "children"),
    Output(ids.BIDDERS_LAYER, "data"),
    Output(ids.BID_CHART, "figure"),
    Output(ids.BID_CHART, "style"),
    Output(ids.BID_TABLE, "children"),
    Output(ids.MAP, "viewport"),
    Input(ids.SELECTED, "data"),
    Input(ids.PROGRESS, "value"),
    Input(ids.WORLD_READY, "data"),
    State(ids.RUN, "data"),
    prevent_initial_call=True,
)
def show_call(
    incident_id: str | None, _progress: str | None, world_ready: Any, run: dict[str, Any] | None
) -> tuple[Any, ...]:
    """The selected call side by side, its routes and bidders on the map, its bid chart and table.

    With a closed-loop world ready, also what the world sent (a card, and its first vehicle on the map).
    """
    hidden = {"display": "none"}
    if not incident_id or not run:
        return "Select a call on the map or in the list.", [], EMPTY, no_update, hidden, "", no_update
    if (
        not isinstance(incident_id, str)
        or not isinstance(run, dict)
        or not isinstance(run.get("run_id"), str)
    ):
        return f"{incident_id!r} is not a call of this replay.", [], EMPTY, no_update, hidden, "", no_update
    s = services()
    try:
        detail = s.detail(run["run_id"], incident_id)
    except RedisError as err:
        return user_message(err, s.redis_url), [], EMPTY, no_update, hidden, "", no_update
    if detail is None:
        return (
            f"{incident_id}: pending (its evaluation is not ready yet).",
            [],
            EMPTY,
            no_update,
            hidden,
            "",
            no_update,
        )
    world = _world(world_ready)
    cards, lines, sent = review_cards(detail), route_lines(detail), []
    if world:
        jobs = world.jobs_of(incident_id)  # once: a week's responses are scanned for it
        cards = html.Div([cards, world_card(world, incident_id, jobs)])
        sent = world_marker(jobs)
    return (
        cards,
        lines + sent,
        bidders_collection(detail),
        chart := bid_breakdown_figure(detail),
        shown_chart(chart),
        bid_table(detail),
        detail_viewport(detail, also=[m.center for m in sent]),
    )


@callback(
    Output(ids.AREA_LAYER, "data"),
    Output(ids.MAP, "viewport", allow_duplicate=True),
    Input(ids.CCG, "value"),
    prevent_initial_call="initial_duplicate",
)
def show_area(area: str | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Outline the chosen area and zoom the map to it (all London: no outline, the whole city)."""
    outline = area_outline(area if isinstance(area, str) else "")
    geometries = [f["geometry"] for f in outline["features"]]
    polygons = [
        p
        for g in geometries
        for p in (g["coordinates"] if g["type"] == "MultiPolygon" else [g["coordinates"]])
    ]
    points = [[lat, lon] for polygon in polygons for ring in polygon for lon, lat in ring]
    if not points:
        return outline, {**LONDON_VIEW, "transition": "setView"}
    return outline, fitting_viewport(points, min_zoom=9)


clientside(  # the URL follows the day, the area and the selected call, so that a view can be shared
    "shareView",
    Output(ids.URL, "search"),
    Input(ids.DATE, "date"),
    Input(ids.CCG, "value"),
    Input(ids.SELECTED, "data"),
    prevent_initial_call=True,
)
clientside(
    "clock",
    Output(ids.CLOCK, "data"),
    Output(ids.PLAY, "children"),
    Input(ids.TICK, "n_intervals"),
    Input(ids.PLAY, "n_clicks"),
    Input(ids.STEP, "n_clicks"),
    Input(ids.SPEED, "value"),
    Input(ids.RUN, "data"),
    Input(ids.JUMP, "value"),
    State(ids.CLOCK, "data"),
    State(ids.DAY_CALLS, "data"),
)
clientside(  # the timeline spans the day, its marks every 3 hours in London time
    "timeline",
    Output(ids.JUMP, "min"),
    Output(ids.JUMP, "max"),
    Output(ids.JUMP, "marks"),
    Input(ids.RUN, "data"),
)
clientside(  # in the browser: a selection costs no round trip before the one that fetches the call
    "selectCall",
    Output(ids.SELECTED, "data"),
    Input(ids.CALLS_LAYER, "clickData"),
    Input({"type": ids.CALL_ITEM, "index": ALL}, "n_clicks"),
    prevent_initial_call=True,
)
clientside(
    "visibleCalls",
    Output(ids.CALLS_LAYER, "data"),
    Output(ids.CLOCK_TEXT, "children"),
    Output(ids.JUMP, "value"),
    Input(ids.CLOCK, "data"),
    Input(ids.DAY_CALLS, "data"),
    Input(ids.READY, "data"),
)
