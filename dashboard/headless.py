"""The app in a background thread and Debian's Chromium driving it headless: the browser test and benchmark.

Selenium (a test extra) talks to ``/usr/bin/chromedriver``; Chromium runs with the flags that keep it off the
network (no background requests, no component updates, no sync), so nothing leaves the machine.
"""

from __future__ import annotations

import shutil
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from dash import Dash
from werkzeug.serving import make_server

from core.errors import ConfigError
from workers.embedded import free_port

__all__ = [
    "CHROMIUM_FLAGS",
    "LIVE_SEEN_JS",
    "LIVE_WATCH_JS",
    "browser",
    "chromium_paths",
    "serve_in_thread",
    "set_viewport",
]

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--window-size=1600,1000",
]


LIVE_WATCH_JS = """
window.__seen = window.__seen || {};
const mark = () => document.querySelectorAll('#live-list button[data-incident]').forEach(b => {
  const t = b.innerText;
  if (!(b.dataset.incident in window.__seen) && (t.includes('→') || t.includes('no idle vehicle'))) {
    window.__seen[b.dataset.incident] = Date.now();
  }
});
new MutationObserver(mark).observe(document.body, {subtree: true, childList: true, characterData: true});
mark();
"""
"""Installed in the live page: records when (ms since the epoch) each call first shows its recommendation."""
LIVE_SEEN_JS = "return window.__seen || {};"


def chromium_paths() -> tuple[str, str] | None:
    """(chromium, chromedriver) if both are installed."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    return (chromium, driver) if chromium and driver else None


@contextmanager
def serve_in_thread(app: Dash) -> Iterator[str]:
    """Serve ``app`` on 127.0.0.1 and a free port; yields its base URL."""
    port = free_port()
    server = make_server("127.0.0.1", port, app.server, threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.shutdown()
        thread.join(timeout=10)


@contextmanager
def browser() -> Iterator[Any]:
    """A headless Chromium under Selenium (raises if Chromium or its driver is missing)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    paths = chromium_paths()
    if paths is None:
        msg = "Chromium and chromedriver are needed (Debian: apt-get install chromium chromium-driver)"
        raise ConfigError(msg)
    options = webdriver.ChromeOptions()
    options.binary_location = paths[0]
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(paths[1]), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def set_viewport(driver: Any, width: int, height: int) -> None:
    """Give the page exactly ``width`` x ``height`` CSS pixels (a window's size would include its frame)."""
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride",
        {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
    )
