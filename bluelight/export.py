"""Writing result figures: interactive HTML (plotly.js beside it, nothing fetched when opened) and PNG."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import plotly.graph_objects as go

__all__ = ["write_figure", "write_json"]

logger = logging.getLogger(__name__)


def _finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def write_json(path: Path, doc: dict[str, Any]) -> None:
    """Write ``doc`` as indented, valid JSON: an undefined figure (NaN, inf) becomes ``null``, never ``NaN``."""
    path.write_text(json.dumps(_finite(doc), indent=2, allow_nan=False) + "\n")


def write_figure(fig: go.Figure, stem: Path) -> list[Path]:
    """Write ``stem.html`` and ``stem.png``; return what was written.

    The PNG needs a Chrome or Chromium for kaleido (Debian: ``apt-get install chromium``). Without one the HTML is
    still written and the reason is logged as a warning, so an experiment's numbers are never lost to a missing
    browser.
    """
    stem.parent.mkdir(parents=True, exist_ok=True)
    html = stem.with_suffix(".html")
    fig.write_html(html, include_plotlyjs="directory", full_html=True)
    written = [html]
    png = stem.with_suffix(".png")
    try:
        fig.write_image(png, scale=1)
        written.append(png)
    except (
        RuntimeError,
        OSError,
    ) as err:  # choreographer's ChromeNotFoundError, BrowserFailedError, ChannelClosedError
        logger.warning("PNG not written (%s: %s); install chromium for PNG export", type(err).__name__, err)
    return written
