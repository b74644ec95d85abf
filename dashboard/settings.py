"""The dashboard's settings: one frozen dataclass, read from the environment only at entry points."""

from __future__ import annotations

import os
from dataclasses import dataclass

from workers.queue import DEFAULT_QUEUE

__all__ = ["OSM_ATTRIBUTION", "OSM_TILES", "DashboardSettings"]

OSM_TILES = "https://tile.openstreetmap.org/{z}/{x}/{y}.png"
"""OpenStreetMap's standard tiles, the default for real users."""
OSM_ATTRIBUTION = '&copy; <a href="https://www.openstreetmap.org/copyright">OpenStreetMap</a> contributors'


@dataclass(frozen=True)
class DashboardSettings:
    """How the app looks and where it sends work."""

    tile_url: str | None = OSM_TILES
    """Map tile URL template; ``None`` draws no tiles (tests, offline use): the map still works."""
    tile_attribution: str = OSM_ATTRIBUTION
    """Credit shown for the tiles."""
    queue: str = DEFAULT_QUEUE
    """RQ queue the app submits to."""
    training_calls: int = 10
    """Calls in one training session."""
    poll_ms: int = 1000
    """How often a page asks the server for progress, KPIs and the fleet, milliseconds."""
    live_poll_ms: int = 300
    """How often the live page asks for new calls and recommendations, milliseconds (it gets only what is new)."""
    api_token: str | None = None
    """The live API's token (``BLUELIGHT_API_TOKEN``); None: one is generated and printed once."""
    api_rate_limit: str = "200/second"
    """Requests one client address may make to the live API (``BLUELIGHT_API_RATE_LIMIT``, Flask-Limiter syntax)."""

    @classmethod
    def from_env(cls) -> DashboardSettings:
        """The settings from the environment (unset: the defaults).

        ``BLUELIGHT_TILE_URL`` (``off`` or empty: no tiles), ``BLUELIGHT_TILE_ATTRIBUTION``, ``BLUELIGHT_QUEUE``,
        ``BLUELIGHT_API_TOKEN`` and ``BLUELIGHT_API_RATE_LIMIT``.
        """
        tiles = os.environ.get("BLUELIGHT_TILE_URL", OSM_TILES).strip()
        return cls(
            tile_url=None if tiles.lower() in ("", "off", "none") else tiles,
            tile_attribution=os.environ.get("BLUELIGHT_TILE_ATTRIBUTION", OSM_ATTRIBUTION),
            queue=os.environ.get("BLUELIGHT_QUEUE", DEFAULT_QUEUE),
            api_token=os.environ.get("BLUELIGHT_API_TOKEN") or None,
            api_rate_limit=os.environ.get("BLUELIGHT_API_RATE_LIMIT", cls.api_rate_limit),
        )
