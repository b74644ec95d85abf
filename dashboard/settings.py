"""The dashboard's settings: one frozen dataclass, read from the environment only at entry points."""

from __future__ import annotations

import ipaddress
import os
from dataclasses import dataclass

from workers.queue import DEFAULT_QUEUE

__all__ = ["OSM_ATTRIBUTION", "OSM_TILES", "DashboardSettings", "is_loopback"]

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
    login: bool = False
    """Whether the pages need a signed-in user (:mod:`dashboard.access`): on when bound to anything but loopback."""
    secret_key: str | None = None
    """Signs the session cookies (``BLUELIGHT_SECRET_KEY``); None: one generated once and kept in Redis."""
    login_attempts: str = "10/minute"
    """Sign-in attempts one address may make (Flask-Limiter syntax)."""

    @classmethod
    def from_env(cls) -> DashboardSettings:
        """The settings from the environment (unset: the defaults).

        ``BLUELIGHT_TILE_URL`` (``off`` or empty: no tiles), ``BLUELIGHT_TILE_ATTRIBUTION``, ``BLUELIGHT_QUEUE``,
        ``BLUELIGHT_API_TOKEN``, ``BLUELIGHT_API_RATE_LIMIT`` and ``BLUELIGHT_SECRET_KEY``. Sign-in is on with
        ``BLUELIGHT_LOGIN=on``, or when ``BLUELIGHT_HOST`` (the Procfile's bind address) is not loopback.
        """
        tiles = os.environ.get("BLUELIGHT_TILE_URL", OSM_TILES).strip()
        return cls(
            tile_url=None if tiles.lower() in ("", "off", "none") else tiles,
            tile_attribution=os.environ.get("BLUELIGHT_TILE_ATTRIBUTION", OSM_ATTRIBUTION),
            queue=os.environ.get("BLUELIGHT_QUEUE", DEFAULT_QUEUE),
            api_token=os.environ.get("BLUELIGHT_API_TOKEN") or None,
            api_rate_limit=os.environ.get("BLUELIGHT_API_RATE_LIMIT", cls.api_rate_limit),
            login=os.environ.get("BLUELIGHT_LOGIN", "").lower() in ("on", "1", "true", "yes")
            or not is_loopback(os.environ.get("BLUELIGHT_HOST", "127.0.0.1")),
            secret_key=os.environ.get("BLUELIGHT_SECRET_KEY") or None,
        )


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a bind address) reaches this machine only: ``localhost``, 127.0.0.0/8 or ``::1``."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip().strip("[]")).is_loopback
    except ValueError:
        return False  # a name other than localhost may resolve to anything: treat it as not local
