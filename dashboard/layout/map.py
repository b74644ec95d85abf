"""The London base map shared by the replay and training pages: tiles (if configured), CCGs, stations, hospitals."""

from __future__ import annotations

from typing import Any

import dash_leaflet as dl
from dash import html

from dashboard.figures import AUCTION_COLOUR, CLOSED_LOOP_COLOUR, HISTORICAL_COLOUR
from dashboard.geojson import (
    CATEGORY_COLOUR,
    LIVE_STATUS_COLOUR,
    ROLE_COLOUR,
    VEHICLE_COLOUR,
    places_collection,
)
from dashboard.services import Services

__all__ = [
    "BASEMAP_URL",
    "CCG_URL",
    "DATA_ATTRIBUTION",
    "LEGENDS",
    "base_map",
    "map_legend",
    "point_layer",
    "review_pane",
]

CCG_URL = "/bluelight/ccgs.geojson"
"""Where the app serves the CCG outlines (the browser caches them, so a page load does not carry 177 kB)."""
BASEMAP_URL = "/bluelight/basemap.geojson"
"""Where the app serves the offline basemap's roads (:mod:`core.routing.basemap`; cached by the browser)."""

DATA_ATTRIBUTION = (
    "Roads: contains OS data &copy; Crown copyright and database right, TfL (OGL v3) · CCGs and the Thames: "
    "London Datastore (OGL v2) · Stations: &copy; OpenStreetMap contributors (ODbL) · EDs: NHS Choices (OGL v3) · "
    "Real journeys (blue-light profile, LFB-2009 experiment): London Fire Brigade Incident Records, London Datastore "
    "(OGL v3)"
)
LONDON_VIEW = {"center": [51.5074, -0.1278], "zoom": 10}


def point_layer(layer_id: str, marker: str, **kwargs: Any) -> dl.GeoJSON:
    """A GeoJSON layer whose points are drawn by ``window.bluelight[marker]`` (assets/bluelight.js)."""
    return dl.GeoJSON(
        id=layer_id,
        data=kwargs.pop("data", None) or {"type": "FeatureCollection", "features": []},
        pointToLayer={"variable": f"bluelight.{marker}"},
        **kwargs,
    )


def review_pane(children: list[Any]) -> dl.Pane:
    """A pane above the calls and the fleet, for the selected call's routes and bidders (never hidden under them)."""
    return dl.Pane(children, name="review", style={"zIndex": 450})


def base_map(map_id: str, services: Services, overlays: list[Any]) -> dl.Map:
    """London's roads, tiles if configured, its CCG outlines, LAS stations and type-1 EDs, under ``overlays``."""
    settings, ds = services.settings, services.ds
    # the roads sit in a pane under the tiles' (z-index 200): tiles that load hide them, tiles that fail do not
    roads = dl.GeoJSON(
        url=BASEMAP_URL, id=f"{map_id}-roads", interactive=False, style={"variable": "bluelight.roadStyle"}
    )
    layers: list[Any] = [dl.Pane(roads, name="basemap", style={"zIndex": 150})]
    if settings.tile_url:
        layers.append(dl.TileLayer(url=settings.tile_url, attribution=settings.tile_attribution, maxZoom=18))
    layers += [
        dl.GeoJSON(
            url=CCG_URL,
            id=f"{map_id}-ccgs",
            interactive=False,
            attribution=DATA_ATTRIBUTION,
            style={"color": "#555", "weight": 1, "fill": False, "opacity": 0.6},
        ),
        point_layer(f"{map_id}-stations", "stationMarker", data=places_collection(ds.stations, "station")),
        point_layer(
            f"{map_id}-hospitals", "hospitalMarker", data=places_collection(ds.hospitals, "hospital")
        ),
        *overlays,
    ]
    return dl.Map(
        layers, id=map_id, preferCanvas=False, style={"height": "100%", "minHeight": "520px"}, **LONDON_VIEW
    )


_PLACES = [
    ("dot", "#08306b", "LAS ambulance station"),
    ("ring", "#c2185b", "type 1 emergency department"),
    ("line", "#555", "CCG boundary"),
]
_CATEGORIES = [
    ("dot", CATEGORY_COLOUR[c], c) for c in ("red1", "red2", "green1", "green2", "green3", "green4")
]
LEGENDS: dict[str, list[tuple[str, str, str]]] = {
    "replay": [
        *_CATEGORIES,
        ("hollow", "#555", "call not evaluated yet"),
        ("ring", "#d32f2f", "call waiting for a vehicle (at the clock)"),
        ("dot", VEHICLE_COLOUR["idle"], "vehicle idle"),
        ("dot", VEHICLE_COLOUR["busy"], "vehicle busy"),
        ("line", HISTORICAL_COLOUR, "route of the vehicle sent (historical)"),
        ("line", AUCTION_COLOUR, "route of the auction's choice"),
        ("line", CLOSED_LOOP_COLOUR, "closed loop's first vehicle (SYNTHETIC)"),
        *_PLACES,
    ],
    "live": [
        *[("dot", colour, status.replace("_", " ")) for status, colour in LIVE_STATUS_COLOUR.items()],
        ("ring", "#d32f2f", "call no vehicle was sent to yet"),
        ("dot", ROLE_COLOUR["winner"], "recommended vehicle"),
        ("dot", ROLE_COLOUR["bidder"], "other bidders"),
        ("line", AUCTION_COLOUR, "route of the recommendation"),
        *_PLACES,
    ],
    "training": [
        ("dot", ROLE_COLOUR["bidder"], "idle vehicle you may send"),
        ("dot", ROLE_COLOUR["chosen"], "your choice"),
        ("dot", ROLE_COLOUR["winner"], "the auction's choice (after you answer)"),
        ("line", HISTORICAL_COLOUR, "route of the vehicle sent (historical)"),
        ("line", AUCTION_COLOUR, "route of the auction's choice"),
        *_PLACES,
    ],
}
"""What each page's map draws: (shape, colour, meaning)."""


def map_legend(page: str) -> html.Details:
    """The key to a page's map (:data:`LEGENDS`), in a corner of the map.

    Folded, so that it hides nothing until asked for.
    """
    rows = [
        html.Div(
            [html.Span(className=f"key {shape}", style={"--key": colour}), label], className="legend-row"
        )
        for shape, colour, label in LEGENDS[page]
    ]
    return html.Details(
        [html.Summary("Legend: what the map shows"), *rows], open=False, className="map-legend"
    )
