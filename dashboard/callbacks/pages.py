"""Which page the URL shows (the app routes itself: no auto-discovered ``pages`` package)."""

from __future__ import annotations

import re
from typing import Any
from urllib.parse import parse_qs

from dash import Input, Output, State, html

from core.live.shadow import ID_PATTERN
from dashboard import ids
from dashboard.access import allows
from dashboard.layout.experiments import experiments_page
from dashboard.layout.live import live_page
from dashboard.layout.replay import area_options, replay_page
from dashboard.layout.trainer import trainer_page
from dashboard.layout.training import training_page
from dashboard.registry import callback
from dashboard.services import services

__all__ = ["display_page"]

ID = re.compile(ID_PATTERN)


@callback(Output(ids.PAGE, "children"), Input(ids.URL, "pathname"), State(ids.URL, "search"))
def display_page(pathname: str | None, search: str | None) -> Any:
    """The page of a path.

    ``/`` the replay (``?date=YYYY-MM-DD`` opens that day, ``&area=`` an area: a CCG such as ``haringey`` or a
    sector such as ``sector:NE``, ``&call=`` a call to review), ``/experiments``, ``/training``, ``/live``, and
    ``/trainer`` (``?code=`` opens a class).
    """
    query = parse_qs((search or "").lstrip("?"))
    day = query.get("date", [None])[0]
    s = services()
    if pathname in (None, "", "/"):
        area = query.get("area", [""])[0]
        known_area = area if area in {o["value"] for o in area_options()} else ""
        call = query.get("call", [None])[0]
        known_call = (
            call if call and ID.match(call) else None
        )  # shown once its evaluation is in, if it is the day's
        return replay_page(s, day if day and _known_day(day) else None, known_area, known_call)
    if pathname == "/experiments":
        return experiments_page(s)
    if pathname == "/training":
        return training_page(s)
    if pathname == "/live":
        return live_page(s)
    if pathname == "/trainer":
        if not allows("trainer"):
            return html.Div(
                [html.H2("Trainers only"), html.P("The trainer's page needs a trainer's sign-in.")],
                className="experiments",
            )
        return trainer_page(s, query.get("code", [None])[0])
    return html.Div(
        [html.H2("Page not found"), html.P(f"There is no page {pathname}.")], className="experiments"
    )


def _known_day(day: str) -> bool:
    return day in {str(d) for d in services().ds.days()}
