"""The replay page: pick a day, play it on the map, and review any call's historical and auction choice."""

from __future__ import annotations

import functools
from datetime import timedelta
from typing import Any

import dash_leaflet as dl
from dash import dcc, html

from core.io.geography import ccg_outlines, load_geography
from core.records.geography import CCG_SECTOR, SECTORS, area_ccgs
from dashboard import ids
from dashboard.figures import empty_figure
from dashboard.layout.map import base_map, map_legend, point_layer, review_pane
from dashboard.layout.review import bid_chart
from dashboard.services import Services

__all__ = ["SPEEDS", "WORLDS", "area_options", "area_outline", "date_picker", "replay_page", "world_options"]

SPEEDS = [1, 10, 60, 600, 3600]
"""Replay speeds offered (simulated seconds per real second); the slider's value is an index into this."""


WORLDS = {
    "closest": "nearest available, one call at a time",
    "ssi": "the study's auction, one call at a time",
    "ssi/60s": "SSI decision epochs every 60 s",
    "ssi/60s+auction": "SSI epochs and the move-up auction",
    "ssi/60s+compliance": "SSI epochs and the compliance table",
}
"""The closed-loop worlds the replay offers (configurations of :mod:`core.closed_loop.comparison`) and how they read."""


def world_options(synthetic: bool) -> list[dict[str, object]]:
    """The record, then each closed-loop world: offered only on synthetic data (the world is simulated from it)."""
    why = "" if synthetic else " (synthetic data sets only)"
    worlds = [
        {"label": f"Closed loop (SYNTHETIC): {text}{why}", "value": name, "disabled": not synthetic}
        for name, text in WORLDS.items()
    ]
    return [{"label": "The record (idle positions estimated)", "value": ""}, *worlds]


@functools.lru_cache(maxsize=64)
def area_outline(area: str | None) -> dict[str, Any]:
    """The chosen area's CCGs (a CCG, or every CCG of a sector) as GeoJSON; none for all London.

    Kept per area (a few dozen exist): the outlines file is read once for each, not on every choice.
    """
    outlines = ccg_outlines()
    wanted = set(area_ccgs(area) or [])
    return {
        "type": "FeatureCollection",
        "features": [f for f in outlines["features"] if f["properties"]["ccg"] in wanted],
    }


def area_options() -> list[dict[str, str]]:
    """All London, each LAS sector, then each CCG."""
    sectors = [{"label": f"{name} sector", "value": f"sector:{code}"} for code, name in SECTORS.items()]
    geo = load_geography()
    ccgs = [{"label": f"{geo.name_of(c)} CCG", "value": c} for c in sorted(CCG_SECTOR, key=geo.name_of)]
    return [{"label": "All London", "value": ""}, *sectors, *ccgs]


def date_picker(component_id: str, services: Services, day: str | None) -> dcc.DatePickerSingle:
    """A date picker that offers only the days present in the data set."""
    days = services.ds.days()
    have = set(days)
    span = (days[-1] - days[0]).days + 1
    gaps = [str(d) for d in (days[0] + timedelta(days=k) for k in range(span)) if d not in have]
    return dcc.DatePickerSingle(
        id=component_id,
        min_date_allowed=str(days[0]),
        max_date_allowed=str(days[-1]),
        disabled_days=gaps,
        date=day,
        initial_visible_month=str(days[0]),
        placeholder="Choose a day",
        display_format="D MMM YYYY",
        first_day_of_week=1,
    )


def _controls(services: Services, day: str | None, area: str) -> html.Div:
    categories = sorted(services.ds.incidents["category"].dropna().unique())
    setup = html.Details(
        [
            html.Summary("Day, area, categories, fleet"),
            html.Label("Day"),
            date_picker(ids.DATE, services, day),
            html.Label("Area"),
            dcc.Dropdown(id=ids.CCG, options=area_options(), value=area, clearable=False),
            html.Label("Categories"),
            dcc.Checklist(id=ids.CATEGORIES, options=categories, value=categories, inline=True),
            html.Label("Fleet on the map"),
            dcc.Dropdown(
                id=ids.WORLD,
                options=world_options(services.ds.meta.synthetic),
                value="",
                clearable=False,
                searchable=False,
            ),
            html.Div(id=ids.WORLD_TEXT, className="muted"),
        ],
        open=True,
        className="setup",
    )
    return html.Div(
        [
            setup,  # folds away, on a small screen, to leave the clock and the figures room
            html.Div(
                [
                    html.Button("▶ Play", id=ids.PLAY, n_clicks=0, className="button"),
                    html.Button("Next call ›", id=ids.STEP, n_clicks=0, className="button"),
                ],
                className="buttons",
            ),
            html.Label("Speed"),
            dcc.Slider(
                id=ids.SPEED,
                min=0,
                max=len(SPEEDS) - 1,
                step=1,
                value=3,
                marks={k: f"{s}×" for k, s in enumerate(SPEEDS)},
                allow_direct_input=False,
            ),
            html.Div("--:--:--", id=ids.CLOCK_TEXT, className="clock"),
            html.Label("Jump to"),
            dcc.Slider(id=ids.JUMP, min=0, max=1, step=60, value=0, marks=None, updatemode="mouseup"),
            dcc.Graph(
                id=ids.STACK_CHART,
                figure=empty_figure("Choose a day: its waiting calls are drawn here", height=110),
                config={"displayModeBar": False, "staticPlot": False},
                className="stack-chart",
            ),
            html.Progress(id=ids.PROGRESS, value="0", max="1", className="progress"),
            html.Div("Choose a day to start.", id=ids.PROGRESS_TEXT, className="muted"),
            html.Div(id=ids.MESSAGE, className="message", role="alert"),
            html.H3("The day so far"),
            html.Div(id=ids.KPIS, className="kpis"),
            html.H3("Latest calls"),
            html.Div(id=ids.CALL_LIST, className="call-list"),
        ],
        className="controls",
    )


def _detail() -> html.Div:
    return html.Div(
        [
            html.Div("Select a call on the map or in the list.", id=ids.DETAIL, className="detail"),
            bid_chart(ids.BID_CHART),
            html.Div(id=ids.BID_TABLE),
        ],
        className="review",
    )


def replay_page(
    services: Services, day: str | None = None, area: str = "", call: str | None = None
) -> html.Div:
    """Controls on the left, the map in the middle, the selected call's review on the right.

    ``day``, ``area`` (a value of :func:`area_options`) and the selected ``call`` come from the URL
    (``/?date=…&area=…&call=…``), which follows the page's choices, so a view can be shared.
    """
    overlays = [
        dl.GeoJSON(
            id=ids.AREA_LAYER,
            interactive=False,
            style={
                "color": "#08306b",
                "weight": 3,
                "fill": True,
                "fillOpacity": 0.04,
                "className": "area-outline",
            },
        ),
        point_layer(ids.FLEET_LAYER, "vehicleMarker"),
        point_layer(
            ids.CALLS_LAYER,
            "callMarker",
            cluster=True,
            zoomToBoundsOnClick=True,
            superClusterOptions={"radius": 60, "maxZoom": 14},
        ),
        review_pane([dl.LayerGroup(id=ids.ROUTES_LAYER), point_layer(ids.BIDDERS_LAYER, "vehicleMarker")]),
    ]
    return html.Div(
        [
            dcc.Store(id=ids.RUN),
            dcc.Store(id=ids.DAY_CALLS),
            dcc.Store(id=ids.READY),
            dcc.Store(id=ids.SELECTED, data=call),
            dcc.Store(id=ids.WORLD_RUN),
            dcc.Store(id=ids.WORLD_READY),
            dcc.Store(id=ids.VIEW_KEY),
            dcc.Store(id=ids.CLOCK, data={"t": None, "playing": False, "speed": SPEEDS[3], "wall": None}),
            dcc.Interval(id=ids.TICK, interval=250),
            dcc.Interval(id=ids.POLL, interval=services.settings.poll_ms),
            _controls(services, day, area),
            html.Div([base_map(ids.MAP, services, overlays), map_legend("replay")], className="map"),
            _detail(),
        ],
        className="replay",
    )
