"""The training page: a call and the idle vehicles near it, the trainee's pick, then the answers and the score."""

from __future__ import annotations

import dash_leaflet as dl
from dash import dcc, html

from dashboard import ids
from dashboard.access import signed_in
from dashboard.layout.map import base_map, map_legend, point_layer, review_pane
from dashboard.layout.replay import date_picker
from dashboard.services import Services

__all__ = ["training_page"]


def training_page(services: Services) -> html.Div:
    """Session controls and score on the left, the map in the middle, the question and its answer on the right."""
    who = signed_in()
    overlays = [
        review_pane(
            [
                dl.LayerGroup(id=ids.TRAIN_ROUTES_LAYER),
                dl.LayerGroup(id=ids.TRAIN_CALL_LAYER),
                point_layer(ids.TRAIN_VEHICLES_LAYER, "vehicleMarker"),
            ]
        )
    ]
    first_day = str(services.ds.days()[0])
    return html.Div(
        [
            dcc.Store(id=ids.TRAIN_SESSION, storage_type="session"),
            dcc.Store(id=ids.TRAIN_ASKED),
            dcc.Interval(id=ids.TRAIN_POLL, interval=services.settings.poll_ms),
            dcc.Download(id=ids.TRAIN_DOWNLOAD),
            html.Div(
                [
                    html.H3("Training"),
                    html.P(
                        "You see a call and the idle vehicles near it. Pick the one to send; then you see the "
                        "auction's choice, what was sent on the day, and the three simulated travel times.",
                        className="muted",
                    ),
                    html.Label("Day"),
                    date_picker(ids.TRAIN_DATE, services, first_day),
                    html.Div(
                        [
                            html.Button("New session", id=ids.TRAIN_START, n_clicks=0, className="button"),
                            html.Button("Export CSV", id=ids.TRAIN_EXPORT, n_clicks=0, className="button"),
                        ],
                        className="buttons",
                    ),
                    html.H3("Score"),
                    html.Div("No session yet.", id=ids.TRAIN_SCORE),
                    html.H3("Class (optional)"),
                    html.P(
                        "With your trainer's code and your name, your scores appear on the trainer's page; a new "
                        "session then asks the class's calls, the same for everyone, whatever day is chosen here.",
                        className="muted",
                    ),
                    dcc.Input(id=ids.TRAIN_CLASS, placeholder="class code", maxLength=6, debounce=True),
                    dcc.Input(
                        id=ids.TRAIN_NAME,
                        placeholder="your name",
                        maxLength=40,
                        debounce=True,
                        value=who.name if who else None,
                        disabled=who is not None,  # signed in: the trainee is the user
                    ),
                    html.Div(id=ids.TRAIN_SHARED, className="muted"),
                ],
                className="controls",
            ),
            html.Div([base_map(ids.TRAIN_MAP, services, overlays), map_legend("training")], className="map"),
            html.Div(
                [
                    html.Div("Choose a day and start a session.", id=ids.TRAIN_PROMPT),
                    dcc.RadioItems(id=ids.TRAIN_CHOICE, options=[], className="choices"),
                    html.Div(
                        [
                            html.Button(
                                "Dispatch",
                                id=ids.TRAIN_DISPATCH,
                                n_clicks=0,
                                className="button",
                                disabled=True,
                            ),
                            html.Button(
                                "Next call ›",
                                id=ids.TRAIN_NEXT,
                                n_clicks=0,
                                className="button",
                                disabled=True,
                            ),
                        ],
                        className="buttons",
                    ),
                    html.Div(id=ids.TRAIN_REVEAL),
                ],
                className="review",
            ),
        ],
        className="training",
    )
