"""The live page's callbacks: follow the event stream, review the selected call, record what was sent.

A poll reads only the events after the last one the page saw (:func:`workers.live.events_after`) and answers with a
``Patch`` of the list: new calls are prepended and calls whose recommendation or sent mark arrived are redrawn in
place; nothing already on the page is sent again. The fleet layer is sent only when a status arrived, and at most
every :data:`FLEET_EVERY_S`.
"""

from __future__ import annotations

import time
from typing import Any

import pandas as pd
from dash import ALL, Input, Output, Patch, State, html, no_update
from dash.exceptions import PreventUpdate
from redis.exceptions import RedisError

from core.clock import LONDON_TZ
from dashboard import ids
from dashboard.figures import bid_breakdown_figure
from dashboard.geojson import bidders_collection, live_fleet_collection, waiting_collection
from dashboard.layout.live import DEFAULT_VIEW, SORTS, STATUSES, live_view, supervisor_panel, waiting_calls
from dashboard.layout.review import (
    bid_table,
    detail_viewport,
    live_cards,
    live_item,
    route_lines,
    shown_chart,
)
from dashboard.registry import callback, clientside
from dashboard.services import services, user_message
from workers import live

__all__ = [
    "FIRST_SHOWN",
    "MAX_SHOWN",
    "WAITING_AMONG",
    "live_poll",
    "mark_sent",
    "show_live_call",
    "supervisor_picture",
]

FIRST_SHOWN = 50
"""Calls a page opened mid-session lists at first (newest)."""
MAX_SHOWN = 200
"""Calls a page lists before it starts again from the newest :data:`FIRST_SHOWN` (the browser stays light)."""
WAITING_AMONG = 200
"""The supervisor's strip looks for waiting calls among this many newest calls."""
FLEET_EVERY_S = 2.0
"""The fleet layer is sent at most this often (every status moves it; 500 markers redrawn each poll would not
leave the browser, nor the web process, time for the calls), seconds."""


def _counts(received: int, statuses: list[Any] | None) -> str:
    text = f"{received:,} call(s) received"
    if statuses is not None:
        free = sum(u.status == "available" for u in statuses)
        text += f" · {len(statuses):,} vehicle(s) reporting, {free:,} available"
    return text


def _problems(found: list[dict[str, Any]]) -> Any:
    """The newest requests the API refused, as the CAD's integrator needs them: when, what, why."""
    if not found:
        return None
    lines = [
        f"{pd.Timestamp(p['at']).tz_convert(LONDON_TZ):%H:%M:%S} {p['status']} {p['path']}: {p['error']}"
        for p in found
    ]
    return html.Details(
        [html.Summary(f"Refused by the API: {len(found)} newest"), html.Pre("\n".join(lines))]
    )


def _view(categories: Any, status: Any, area: Any, sort: Any) -> dict[str, Any]:
    return {
        "categories": sorted(c for c in categories if isinstance(c, str))
        if isinstance(categories, list)
        else [],
        "status": status if status in STATUSES else "all",
        "area": area if isinstance(area, str) and area else None,
        "sort": sort if sort in SORTS else "newest",
    }


@callback(
    Output(ids.LIVE_LIST, "children"),
    Output(ids.LIVE_STATE, "data"),
    Output(ids.LIVE_CHANGED, "data"),
    Output(ids.LIVE_FLEET_LAYER, "data"),
    Output(ids.LIVE_COUNTS, "children"),
    Output(ids.LIVE_PROBLEMS, "children"),
    Input(ids.LIVE_POLL, "n_intervals"),
    Input(ids.LIVE_FILTER_CATEGORY, "value"),
    Input(ids.LIVE_FILTER_STATUS, "value"),
    Input(ids.LIVE_FILTER_AREA, "value"),
    Input(ids.LIVE_SORT, "value"),
    State(ids.LIVE_STATE, "data"),
)
def live_poll(
    _n: int | None,
    categories: list[str] | None = None,
    status: str | None = None,
    area: str | None = None,
    sort: str | None = None,
    state: dict[str, Any] | None = None,
) -> tuple[Any, ...]:
    """New calls prepended, changed ones redrawn, the fleet when it moved (module docstring).

    A view other than every call newest first (:data:`~dashboard.layout.live.DEFAULT_VIEW`) is drawn again whole,
    from the newest :data:`MAX_SHOWN` calls, whenever a call arrives or changes.
    """
    s = services()
    state = state or {"last": None, "shown": []}
    view = _view(categories, status, area, sort)
    default = view == DEFAULT_VIEW
    try:
        if (
            state["last"] is None
            or len(state["shown"]) > MAX_SHOWN
            or state.get("view", DEFAULT_VIEW) != view
        ):
            return _draw(s, view)
        events = live.events_after(s.conn, state["last"])
        fleet_due = bool(state.get("fleet_due")) or any(kind == "status" for _, kind, _ in events)
        send_fleet = fleet_due and time.time() - float(state.get("fleet_at", 0.0)) >= FLEET_EVERY_S
        if not events and not send_fleet:
            raise PreventUpdate
        new = list(dict.fromkeys(i for _, kind, i in events if kind == "call"))
        changed = list(dict.fromkeys(i for _, kind, i in events if kind in ("recommendation", "sent")))
        if not default and (new or changed):
            drawn = _draw(s, view)
            return (*drawn[:2], changed or no_update, *drawn[3:])
        refused = any(kind == "problem" for _, kind, _ in events)
        listed: list[str] = state["shown"]
        position = {iid: k for k, iid in enumerate(listed)}
        redraw = [i for i in changed if i in position and i not in new]
        records = s.live([*redraw, *new], detail=False)
        patch = Patch()
        for iid in redraw:
            if (r := records[iid]) is not None:
                patch[position[iid]] = live_item(r)
        for iid in new:
            if (r := records[iid]) is not None:
                patch.prepend(live_item(r))
        moved_to = live.latest_statuses(s.conn) if send_fleet else None
        fleet = live_fleet_collection(moved_to) if moved_to is not None else no_update
        counts = _counts(live.received(s.conn), moved_to) if new or moved_to is not None else no_update
        problems = _problems(live.problems(s.conn)) if refused else no_update
        state = {
            "last": events[-1][0] if events else state["last"],
            "shown": [*reversed(new), *listed],
            "fleet_at": time.time() if send_fleet else state.get("fleet_at", 0.0),
            "fleet_due": fleet_due and not send_fleet,
            "view": view,
        }
        return patch if (new or redraw) else no_update, state, changed or no_update, fleet, counts, problems
    except PreventUpdate:
        raise
    except Exception as err:  # a lost Redis becomes a message, never a traceback
        return no_update, no_update, no_update, no_update, user_message(err, s.redis_url), no_update


def _draw(s: Any, view: dict[str, Any]) -> tuple[Any, ...]:
    """The whole list under ``view``, the fleet, the counts and the problems (a page's first poll, a new view)."""
    last = live.last_event(s.conn) or "0-0"  # read before the calls (an event in between is seen next time)
    newest = live.arrivals(s.conn, FIRST_SHOWN if view == DEFAULT_VIEW else MAX_SHOWN)
    records = s.live(newest, detail=False)
    listed = live_view([r for r in (records[i] for i in newest) if r is not None], view)
    statuses = live.latest_statuses(s.conn)
    items: list[Any] = [live_item(r) for r in listed]
    if not items and view != DEFAULT_VIEW:
        items = [html.P(f"No call of the newest {MAX_SHOWN} matches this view.", className="hint")]
    return (
        items,
        {
            "last": last,
            "shown": [r.call.incident_id for r in listed],
            "fleet_at": time.time(),
            "fleet_due": False,
            "view": view,
        },
        [],
        live_fleet_collection(statuses),
        _counts(live.received(s.conn), statuses),
        _problems(live.problems(s.conn)),
    )


@callback(
    Output(ids.LIVE_SUPERVISOR, "children"),
    Output(ids.LIVE_WAITING_LAYER, "data"),
    Input(ids.LIVE_SUPERVISOR_POLL, "n_intervals"),
)
def supervisor_picture(_n: int | None) -> tuple[Any, Any]:
    """The supervisor's strip: the feed's heartbeat, an incomplete fleet, the waiting Category A calls, mapped."""
    s = services()
    try:
        records = [
            r for r in s.live(live.arrivals(s.conn, WAITING_AMONG), detail=False).values() if r is not None
        ]
        waiting = waiting_calls(records)
        panel = supervisor_panel(
            waiting,
            reporting=len(set(live.reporting(s.conn)) & s.fleet_ids),
            fleet=len(s.fleet_ids),
            last_age_s=live.last_event_age_s(s.conn),
            now=time.time(),
        )
    except RedisError as err:
        return user_message(err, s.redis_url), no_update
    return panel, waiting_collection(r.call for r in records if r.sent is None)  # every category on the map


clientside(
    "selectCall",
    Output(ids.LIVE_SELECTED, "data"),
    Input({"type": ids.LIVE_ITEM, "index": ALL}, "n_clicks"),
    prevent_initial_call=True,
)


@callback(
    Output(ids.LIVE_DETAIL, "children"),
    Output(ids.LIVE_BID_TABLE, "children"),
    Output(ids.LIVE_ROUTES_LAYER, "children"),
    Output(ids.LIVE_BIDDERS_LAYER, "data"),
    Output(ids.LIVE_MAP, "viewport"),
    Output(ids.LIVE_SENT_VEHICLE, "options"),
    Output(ids.LIVE_BID_CHART, "figure"),
    Output(ids.LIVE_BID_CHART, "style"),
    Input(ids.LIVE_SELECTED, "data"),
    Input(ids.LIVE_CHANGED, "data"),
    prevent_initial_call=True,
)
def show_live_call(incident_id: str | None, changed: list[str] | None) -> tuple[Any, ...]:
    """The selected call's review: recommendation and runners-up, what was sent, routes, bidders and the bids."""
    if not incident_id:
        raise PreventUpdate
    from dash import ctx

    selected = f"{ids.LIVE_SELECTED}.data" in ctx.triggered_prop_ids  # also when merged with a poll's changes
    if not selected and incident_id not in (changed or []):
        raise PreventUpdate
    s = services()
    hidden = {"display": "none"}
    try:
        record = s.live([incident_id])[incident_id]
    except RedisError as err:
        return user_message(err, s.redis_url), None, [], no_update, no_update, [], no_update, hidden
    if record is None:
        return f"No live call {incident_id}.", None, [], no_update, no_update, [], no_update, hidden
    if record.detail is None:
        return f"{incident_id}: recommending…", None, [], no_update, no_update, [], no_update, hidden
    d = record.detail
    vehicles = [
        {"label": f"{b['vehicle_id']} ({b['vehicle_type']})", "value": b["vehicle_id"]} for b in d["bidders"]
    ]
    others = sorted(set(s.fleet_ids) - {b["vehicle_id"] for b in d["bidders"]})
    vehicles += [{"label": v, "value": v} for v in others]
    return (
        live_cards(d, record.sent),
        bid_table(d),
        route_lines(d),
        bidders_collection(d),
        detail_viewport(d),
        vehicles,
        chart := bid_breakdown_figure(d),
        shown_chart(chart, show=bool(d["bidders"])),
    )


@callback(
    Output(ids.LIVE_SENT_TEXT, "children"),
    Input(ids.LIVE_SENT_BUTTON, "n_clicks"),
    State(ids.LIVE_SELECTED, "data"),
    State(ids.LIVE_SENT_VEHICLE, "value"),
    prevent_initial_call=True,
)
def mark_sent(_n: int, incident_id: str | None, vehicle_id: str | None) -> str:
    """Record the vehicle the dispatcher sent to the selected call (the comparison with the recommendation)."""
    if not incident_id or not vehicle_id:
        return "Select a call and the vehicle sent first."
    s = services()
    if vehicle_id not in s.fleet_ids:
        return f"{vehicle_id} is not a vehicle of the fleet."
    record = s.live([incident_id], detail=False)[incident_id]
    if record is None:
        return f"No live call {incident_id}."
    live.mark_sent(s.conn, incident_id, vehicle_id, pd.Timestamp.now(tz="UTC"))
    rec = record.recommendation
    if rec is None:
        return f"Recorded: {vehicle_id} sent to {incident_id} (no recommendation to compare with)."
    verdict = (
        "as recommended" if rec["vehicle_id"] == vehicle_id else f"the recommendation was {rec['vehicle_id']}"
    )
    return f"Recorded: {vehicle_id} sent to {incident_id}, {verdict}."
