"""The page frame: navigation, the data set's label (SYNTHETIC when it is), the page slot and the credits."""

from __future__ import annotations

from dash import dcc, html

from dashboard import ids
from dashboard.layout.map import DATA_ATTRIBUTION
from dashboard.services import Services

__all__ = ["PAGES", "shell"]

PAGES = {
    "/": "Replay",
    "/experiments": "Experiments",
    "/training": "Training",
    "/live": "Live",
    "/trainer": "Trainer",
}


def shell(services: Services) -> html.Div:
    """Header with the pages and the data source, the current page, and the footer with every credit."""
    meta = services.ds.meta
    badge = html.Span("SYNTHETIC DATA", className="badge synthetic") if meta.synthetic else None
    return html.Div(
        [
            dcc.Location(id=ids.URL),
            html.Header(
                [
                    html.H1("Bluelight"),
                    html.Nav(
                        [dcc.Link(name, href=path, className="nav-link") for path, name in PAGES.items()]
                    ),
                    html.Div(["Data: ", html.Strong(meta.name), " ", badge], className="data-source"),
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
