"""The live (shadow) page: calls as a CAD sends them, newest first, each with the auction's recommendation."""

from __future__ import annotations

import dash_leaflet as dl
from dash import dcc, html

from dashboard import ids
from dashboard.layout.map import base_map, point_layer, review_pane
from dashboard.layout.review import bid_chart
from dashboard.services import Services

__all__ = ["live_page"]


def live_page(services: Services) -> html.Div:
    """The list of live calls on the left, the fleet as reported on the map, the selected call's review on the right."""
    overlays = [
        point_layer(ids.LIVE_FLEET_LAYER, "vehicleMarker"),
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
            html.Div(
                [
                    html.H2("Live (shadow)"),
                    dcc.Markdown(intro, className="hint"),
                    html.Div(id=ids.LIVE_COUNTS, className="progress-text"),
                    html.Div(id=ids.LIVE_PROBLEMS, className="problems"),
                    html.Div(id=ids.LIVE_LIST, className="call-list"),
                ],
                className="controls",
            ),
            html.Div(base_map(ids.LIVE_MAP, services, overlays), className="map"),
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
