"""The page frame: navigation, the data set's label (SYNTHETIC when it is), the page slot and the credits."""

from __future__ import annotations

from dash import dcc, html

from dashboard import ids
from dashboard.access import LOGOUT_URL
from dashboard.layout.map import DATA_ATTRIBUTION
from dashboard.services import Services
from workers.users import User

__all__ = ["PAGES", "shell"]

PAGES = {
    "/": "Replay",
    "/experiments": "Experiments",
    "/training": "Training",
    "/live": "Live",
    "/trainer": "Trainer",
}


def shell(services: Services, who: User | None = None) -> html.Div:
    """Header with the pages and the data source, the current page, and the footer with every credit.

    ``who`` is the signed-in user, when the dashboard needs one: the header says who, and offers to sign out; a
    dispatcher is not offered the trainer's page.
    """
    meta = services.ds.meta
    badge = html.Span("SYNTHETIC DATA", className="badge synthetic") if meta.synthetic else None
    pages = {p: n for p, n in PAGES.items() if who is None or who.role == "trainer" or p != "/trainer"}
    account = (
        html.Div(
            [f"{who.name} ({who.role}) · ", html.A("Sign out", href=LOGOUT_URL)], className="data-source"
        )
        if who is not None
        else None
    )
    return html.Div(
        [
            dcc.Location(
                id=ids.URL, refresh="callback-nav"
            ),  # a callback may set ?date=&area= without a reload
            html.Header(
                [
                    html.H1("Bluelight"),
                    html.Nav(
                        [dcc.Link(name, href=path, className="nav-link") for path, name in pages.items()]
                    ),
                    html.Div(["Data: ", html.Strong(meta.name), " ", badge], className="data-source"),
                    account,
                ],
                className="header",
            ),
            html.Main(id=ids.PAGE),
            html.Footer(
                [
                    html.Span("Simulated travel times: Bluelight's routing engine, not observed journeys. "),
                    dcc.Markdown(DATA_ATTRIBUTION.replace("&copy;", "©"), className="credits"),
                ],
                className="footer",
            ),
        ]
    )
