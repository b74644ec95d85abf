"""The trainer's page: a class code to hand out, and the class's trainees with their live scores."""

from __future__ import annotations

from dash import dcc, html

from core.live.training import MAX_LENGTH
from core.records.categories import CATEGORY_A
from dashboard import ids
from dashboard.layout.replay import area_options, date_picker
from dashboard.services import Services

__all__ = ["trainer_page"]


def trainer_page(services: Services, code: str | None = None) -> html.Div:
    """Create a class (its calls set) or enter a code; the table and the debrief follow the trainees as they answer."""
    days = services.ds.days()
    categories = sorted(services.ds.incidents["category"].astype(str).unique())
    category_a = [c.value for c in CATEGORY_A if c.value in categories]
    return html.Div(
        [
            dcc.Interval(id=ids.TRAINER_POLL, interval=2 * services.settings.poll_ms),
            dcc.Download(id=ids.TRAINER_DOWNLOAD),
            html.H2("Trainer"),
            html.P(
                "Give your trainees a class code: on the Training page they enter it with their name, and their "
                "scores appear here as they answer (against the auction, simulated; share matching it). Sessions "
                "without a code stay in the trainee's browser only.",
                className="muted",
            ),
            html.H3("A new class"),
            html.P(
                "Every trainee of the class answers the same calls, in the same order: those of the day, area and "
                "categories set here, drawn with the seed (the same seed draws the same calls again).",
                className="muted",
            ),
            html.Div(
                [
                    html.Div([html.Label("Day"), date_picker(ids.TRAINER_DATE, services, str(days[0]))]),
                    html.Div(
                        [
                            html.Label("Area"),
                            dcc.Dropdown(
                                id=ids.TRAINER_AREA, options=area_options(), value="", clearable=False
                            ),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Categories"),
                            dcc.Checklist(
                                id=ids.TRAINER_CATEGORIES, options=categories, value=category_a, inline=True
                            ),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Calls"),
                            dcc.Input(
                                id=ids.TRAINER_LENGTH, type="number", min=1, max=MAX_LENGTH, step=1, value=5
                            ),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Seed"),
                            dcc.Input(
                                id=ids.TRAINER_SEED, type="number", min=0, step=1, placeholder="random"
                            ),
                        ]
                    ),
                ],
                className="exp-controls",
            ),
            html.Div(
                [
                    html.Button("New class", id=ids.TRAINER_NEW, n_clicks=0, className="button"),
                    dcc.Input(
                        id=ids.TRAINER_CODE,
                        value=code or "",
                        placeholder="or enter a class code",
                        maxLength=6,
                        debounce=True,
                    ),
                    html.Button("Export CSV", id=ids.TRAINER_EXPORT, n_clicks=0, className="button"),
                    html.Button(
                        "Debrief as HTML", id=ids.TRAINER_DEBRIEF_EXPORT, n_clicks=0, className="button"
                    ),
                    dcc.Download(id=ids.TRAINER_DEBRIEF_DOWNLOAD),
                ],
                className="buttons",
            ),
            html.Div(id=ids.TRAINER_MESSAGE, className="muted"),
            html.Div(id=ids.TRAINER_TABLE),
            html.H3("Debrief, call by call"),
            html.Div(id=ids.TRAINER_DEBRIEF, className="debrief"),
        ],
        className="experiments",
    )
