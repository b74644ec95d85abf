"""The live (shadow) page: calls as a CAD sends them, newest first, each with the auction's recommendation."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import dash_leaflet as dl
from dash import dcc, html

from core.io.geography import load_geography
from dashboard import ids
from dashboard.layout.map import base_map, map_legend, point_layer, review_pane
from dashboard.layout.review import bid_chart
from dashboard.services import Services
from workers.live import LiveRecord

__all__ = [
    "DEFAULT_VIEW",
    "SORTS",
    "STATUSES",
    "SUPERVISOR_EVERY_MS",
    "WAITING_CATEGORIES",
    "age_clock",
    "live_page",
    "live_view",
    "supervisor_panel",
    "waiting_calls",
]

SUPERVISOR_EVERY_MS = 2000
"""How often the supervisor's strip is read again (its clocks tick in the browser every second), milliseconds."""
WAITING_CATEGORIES = ("red1", "red2")
"""Category A: the calls whose wait the supervisor watches."""
STATUSES = {
    "all": "any status",
    "waiting": "no vehicle sent yet",
    "recommending": "recommendation pending",
    "sent": "a vehicle sent",
}
"""The live list's status filter: value -> label."""
SORTS = {"newest": "newest first", "oldest": "waiting longest first", "category": "most urgent first"}
"""The live list's orders: value -> label."""
DEFAULT_VIEW: dict[str, Any] = {"categories": [], "status": "all", "area": None, "sort": "newest"}
"""Every call, newest first: the view the page opens with (and the only one it patches instead of redrawing)."""
_URGENCY = {
    c: k
    for k, c in enumerate(("red1", "C1", "red2", "C2", "green1", "green2", "C3", "green3", "green4", "C4"))
}


def live_page(services: Services) -> html.Div:
    """The list of live calls on the left, the fleet as reported on the map, the selected call's review on the right."""
    overlays = [
        point_layer(ids.LIVE_FLEET_LAYER, "vehicleMarker"),
        point_layer(ids.LIVE_WAITING_LAYER, "callMarker"),
        review_pane(
            [dl.LayerGroup(id=ids.LIVE_ROUTES_LAYER), point_layer(ids.LIVE_BIDDERS_LAYER, "vehicleMarker")]
        ),
    ]
    intro = (
        "Calls arrive from the CAD through the API (`POST /api/v1/calls`; `bluelight feed` plays a recorded day "
        "into it). Each gets the auction's recommendation as soon as a worker has it; the fleet is what the "
        "vehicles last reported, and the data set's estimate for those that never did."
    )
    return html.Div(
        [
            dcc.Store(id=ids.LIVE_STATE, data={"last": None, "shown": []}),
            dcc.Store(id=ids.LIVE_CHANGED, data=[]),
            dcc.Store(id=ids.LIVE_SELECTED),
            dcc.Interval(id=ids.LIVE_POLL, interval=services.settings.live_poll_ms),
            dcc.Interval(id=ids.LIVE_SUPERVISOR_POLL, interval=SUPERVISOR_EVERY_MS),
            html.Div(
                [
                    html.H2("Live (shadow)"),
                    dcc.Markdown(intro, className="hint"),
                    html.Div(id=ids.LIVE_COUNTS, className="progress-text"),
                    html.Div(id=ids.LIVE_SUPERVISOR, className="supervisor"),
                    _view_controls(services),
                    html.Div(id=ids.LIVE_PROBLEMS, className="problems"),
                    html.Div(id=ids.LIVE_LIST, className="call-list"),
                ],
                className="controls",
            ),
            html.Div([base_map(ids.LIVE_MAP, services, overlays), map_legend("live")], className="map"),
            html.Div(
                [
                    html.Div("Select a call in the list.", id=ids.LIVE_DETAIL, className="detail"),
                    html.Div(
                        [
                            dcc.Dropdown(
                                id=ids.LIVE_SENT_VEHICLE, placeholder="vehicle sent", clearable=False
                            ),
                            html.Button("Record: sent", id=ids.LIVE_SENT_BUTTON, n_clicks=0),
                            html.Div(id=ids.LIVE_SENT_TEXT, className="hint"),
                        ],
                        className="sent-controls",
                    ),
                    bid_chart(ids.LIVE_BID_CHART),
                    html.Div(id=ids.LIVE_BID_TABLE),
                ],
                className="review",
            ),
        ],
        className="replay live",
    )


def age_clock(age_s: float, stamp: float) -> html.Span:
    """A clock that counts up in the browser from ``age_s`` seconds (assets/bluelight.js ticks it every second).

    ``stamp`` (when the server read the age) tells the browser that a redrawn clock starts again from its new age.
    Its text is the ``data-shown`` attribute, drawn by the stylesheet, so the script never touches what React owns.
    """
    m, sec = divmod(int(max(age_s, 0.0)), 60)
    data: dict[str, Any] = {
        "data-age": f"{age_s:.1f}",
        "data-stamp": f"{stamp:.3f}",
        "data-shown": f"{m}:{sec:02d}",
    }
    return html.Span(className="age-clock", title="counting up", **data)  # the text is data-shown (CSS)


def _waiting_line(record: LiveRecord, now: float, shared: dict[str, int]) -> html.Div:
    call, rec = record.call, record.recommendation
    since = record.received_at if record.received_at is not None else call.call_time.timestamp()
    if not record.ready:
        advice: list[Any] = ["recommendation pending"]
    elif rec is None:
        advice = ["no vehicle free"]
    else:
        advice = [f"recommended {rec['vehicle_id']}"]
        if shared.get(rec["vehicle_id"], 0) > 1:
            advice.append(
                html.Span(
                    f" ⚠ also recommended for {shared[rec['vehicle_id']] - 1} other waiting call(s)",
                    className="badge double",
                    title="One vehicle cannot answer both: dispatching it to one changes the other's best choice.",
                )
            )
    return html.Div(
        [
            html.Span(call.category, className=f"badge cat {call.category}"),
            f" {call.incident_id} · waiting ",
            age_clock(now - since, now),
            " · ",
            *advice,
        ],
        className="waiting-call",
    )


def waiting_calls(records: list[LiveRecord]) -> list[LiveRecord]:
    """The Category A calls still waiting, longest first.

    A call waits until a vehicle is marked sent on the live page or a CAD status names it (``incident_id``).
    """
    return sorted(
        (r for r in records if r.call.category in WAITING_CATEGORIES and r.sent is None),
        key=lambda r: r.received_at if r.received_at is not None else r.call.call_time.timestamp(),
    )


def supervisor_panel(
    waiting: list[LiveRecord], *, reporting: int, fleet: int, last_age_s: float | None, now: float
) -> list[Any]:
    """The feed's heartbeat, a banner while the fleet picture is incomplete, and the :func:`waiting_calls`.

    A vehicle recommended for two waiting calls is flagged on both: it cannot answer both.
    """
    beat: list[Any] = (
        ["Feed: no message yet"]
        if last_age_s is None
        else ["Feed: last message ", age_clock(last_age_s, now), " ago"]
    )
    out: list[Any] = [html.Div(beat, className="heartbeat")]
    if reporting < fleet:
        out.append(
            html.Div(
                f"Fleet picture incomplete: {reporting:,} of {fleet:,} vehicles have reported; the others are "
                "placed by the data set's estimate.",
                className="banner warning",
                role="status",
            )
        )
    shared: dict[str, int] = {}
    for r in waiting:
        if r.recommendation is not None:
            shared[r.recommendation["vehicle_id"]] = shared.get(r.recommendation["vehicle_id"], 0) + 1
    head = f"Category A waiting: {len(waiting)}" if waiting else "No Category A call waiting"
    out.append(
        html.Div([html.Strong(head), *(_waiting_line(r, now, shared) for r in waiting)], className="waiting")
    )
    return out


def _view_controls(services: Services) -> html.Div:
    """Filter the live list by category, status and area, and sort it."""
    cats = [str(c) for c in services.ds.incidents["category"].astype(str).unique()]
    cats.sort(key=lambda c: _URGENCY.get(c, 99))
    geo = load_geography()
    areas = sorted(zip(geo.ccg_names, geo.ccg_codes, strict=True))
    return html.Div(
        [
            dcc.Dropdown(
                id=ids.LIVE_FILTER_CATEGORY,
                options=[{"label": c, "value": c} for c in cats],
                multi=True,
                placeholder="every category",
            ),
            dcc.Dropdown(
                id=ids.LIVE_FILTER_STATUS,
                options=[{"label": v, "value": k} for k, v in STATUSES.items()],
                value="all",
                clearable=False,
            ),
            dcc.Dropdown(
                id=ids.LIVE_FILTER_AREA,
                options=[{"label": name, "value": code} for name, code in areas],
                placeholder="all London",
            ),
            dcc.Dropdown(
                id=ids.LIVE_SORT,
                options=[{"label": v, "value": k} for k, v in SORTS.items()],
                value="newest",
                clearable=False,
            ),
        ],
        className="live-view",
    )


def live_view(records: list[LiveRecord], view: dict[str, Any]) -> list[LiveRecord]:
    """The records (newest first) the live list shows under ``view`` (:data:`DEFAULT_VIEW`'s keys), in its order."""
    cats, status, area = set(view.get("categories") or []), view.get("status") or "all", view.get("area")
    keeps: dict[str, Callable[[LiveRecord], bool]] = {
        "all": lambda r: True,
        "waiting": lambda r: r.sent is None,
        "recommending": lambda r: not r.ready,
        "sent": lambda r: r.sent is not None,
    }
    keep = keeps[status]
    shown = [
        r
        for r in records
        if (not cats or r.call.category in cats) and (not area or r.call.ccg == area) and keep(r)
    ]
    if view.get("sort") == "oldest":
        shown.reverse()
    elif view.get("sort") == "category":
        shown.sort(key=lambda r: _URGENCY.get(r.call.category, 99))  # stable: newest first within a category
    return shown
