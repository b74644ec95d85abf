"""The app factory: ``create_app(settings, conn=…, redis_url=…, ds=…)``, and ``server_from_env()`` for gunicorn.

The factory is given its Redis connection and data set, so tests and ``bluelight serve`` choose them; nothing is
loaded or connected at import time.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from pathlib import Path

from dash import Dash
from flask import Flask, Response
from redis import Redis
from redis.exceptions import RedisError

from core.io.geography import ccg_outlines
from core.records.incidents import Dataset
from dashboard.access import attach_access, signed_in
from dashboard.api import attach_api
from dashboard.guard import attach_guard
from dashboard.layout.map import BASEMAP_URL, CCG_URL
from dashboard.layout.shell import shell
from dashboard.registry import attach
from dashboard.services import EXTENSION, Services
from dashboard.settings import DashboardSettings

__all__ = ["ASSETS", "create_app", "server_from_env"]

ASSETS = Path(__file__).resolve().parents[1] / "assets"
"""The top-level ``assets/`` folder: the browser-side clock and markers, and the stylesheet."""

logger = logging.getLogger(__name__)


def create_app(settings: DashboardSettings, *, conn: Redis, redis_url: str, ds: Dataset) -> Dash:
    """A Dash app for one data set, submitting work through ``conn`` (its URL is shown in messages)."""
    import dashboard.callbacks  # noqa: F401  (records every page's callbacks)

    app = Dash(
        __name__,
        title="Bluelight",
        assets_folder=str(ASSETS),
        suppress_callback_exceptions=True,
        update_title="",
    )
    services = Services(
        conn=conn, redis_url=redis_url, ds=ds, fingerprint=ds.fingerprint(), settings=settings
    )
    if settings.api_token is None:
        try:
            token = services.new_bootstrap_token()
        except RedisError as err:
            logger.warning("no live API token yet: Redis at %s cannot be reached (%s)", redis_url, err)
        else:
            print(
                f"live API token (generated; set BLUELIGHT_API_TOKEN to choose one): {token}"
                if token
                else "live API token: the one generated and printed before (Redis keeps only its digest; "
                "`bluelight token create` makes others)",
                file=sys.stderr,
            )
    app.server.extensions[EXTENSION] = services
    limiter = attach_api(
        app.server,
        settings.api_rate_limit,
        redis_url if redis_url.startswith(("redis://", "rediss://")) else "memory://",
    )
    attach_guard(app)
    attach_access(app.server, limiter, secret=settings.secret_key, attempts=settings.login_attempts)
    app.layout = (lambda: shell(services, signed_in())) if settings.login else shell(services)
    attach(app)
    outlines = json.dumps(ccg_outlines(), separators=(",", ":"))

    def ccgs() -> Response:
        return Response(outlines, mimetype="application/geo+json", headers={"Cache-Control": "max-age=86400"})

    app.server.add_url_rule(CCG_URL, "bluelight_ccgs", ccgs)
    app.server.add_url_rule(BASEMAP_URL, "bluelight_basemap", services.basemap_response)

    logger.info(
        "dashboard for %s, Redis %s, tiles %s, sign-in %s",
        ds.meta.label,
        redis_url,
        settings.tile_url or "off",
        "on" if settings.login else "off (local)",
    )
    return app


def server_from_env() -> Flask:
    """The Flask server for gunicorn (Procfile ``web:``): ``REDIS_URL`` and ``BLUELIGHT_DATA`` from the environment."""
    from core.io import bundled_demo_path, read_dataset
    from workers.queue import connect

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    url = os.environ.get("REDIS_URL", "redis://127.0.0.1:6379/0")
    data = os.environ.get("BLUELIGHT_DATA")
    ds = read_dataset(Path(data) if data else bundled_demo_path())
    app = create_app(DashboardSettings.from_env(), conn=connect(url), redis_url=url, ds=ds)
    server: Flask = app.server
    return server
