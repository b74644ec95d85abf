"""The trainer's page: a class code to hand out, and the class's trainees with their live scores."""

from __future__ import annotations

from dash import dcc, html

from dashboard import ids
from dashboard.services import Services

__all__ = ["trainer_page"]


def trainer_page(services: Services, code: str | None = None) -> html.Div:
    """Create or enter a class code; the table below follows the trainees' sessions as they answer."""
    return html.Div(
        [
            dcc.Interval(id=ids.TRAINER_POLL, interval=2 * services.settings.poll_ms),
            dcc.Download(id=ids.TRAINER_DOWNLOAD),
            html.H2("Trainer"),
            html.P(
                "Give your trainees a class code: on the Training page they enter it with their name, and their "
                "scores appear here as they answer (time lost against the auction, share matching it). Sessions "
                "without a code stay in the trainee's browser only.",
                className="muted",
            ),
            html.Div(
                [
                    dcc.Input(
                        id=ids.TRAINER_CODE,
                        value=code or "",
                        placeholder="class code",
                        maxLength=6,
                        debounce=True,
                    ),
                    html.Button("New class code", id=ids.TRAINER_NEW, n_clicks=0, className="button"),
                    html.Button("Export CSV", id=ids.TRAINER_EXPORT, n_clicks=0, className="button"),
                ],
                className="buttons",
            ),
            html.Div(id=ids.TRAINER_MESSAGE, className="muted"),
            html.Div(id=ids.TRAINER_TABLE),
        ],
        className="experiments",
    )
