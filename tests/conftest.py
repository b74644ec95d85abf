"""Shared fixtures: the bundled London network and engine (built once per session) and the tiny test networks."""

from __future__ import annotations

import os
from datetime import date, timedelta
from pathlib import Path

import numpy as np
import pytest

from core.io import (
    bundled_demo_path,
    bundled_demo_start,
    load_london,
    open_engine,
    open_network,
    read_dataset,
)
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.routing.network import RoadNetwork

DATA = Path(__file__).parent / "data"
NETWORKS = DATA / "networks"
TINY_NETWORKS = sorted(p.name for p in NETWORKS.iterdir() if (p / "edges.csv").exists())
WESTMINSTER = DATA / "westminster_drive_osmnx.graphml"
DASHBOARD_TESTS = Path(__file__).parent / "dashboard"
DEMO_START = bundled_demo_start()
"""The bundled demo week's Monday (chosen by the median-week rule, not fixed): tests name its days from it."""


def api_status(port: int, token: str, path: str = "/api/v1/health") -> int:
    """The HTTP status a web process on 127.0.0.1:``port`` answers a GET of ``path`` with this bearer token."""
    import urllib.error
    import urllib.request

    ask = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}", headers={"Authorization": f"Bearer {token}"}
    )
    try:
        with urllib.request.urlopen(ask, timeout=10) as answer:
            return int(answer.status)
    except urllib.error.HTTPError as err:
        return int(err.code)


def demo_day(k: int) -> date:
    """Day ``k`` of the bundled demo week (0: its Monday)."""
    return DEMO_START + timedelta(days=k)


os.environ.setdefault("BLUELIGHT_STATE", "off")
"""The ``bluelight serve`` processes the tests start keep nothing in the user's data folder (tests of the state
folder pass ``--state`` themselves)."""
os.environ.setdefault("BLUELIGHT_WORLDS", "off")
"""Nor do they keep control worlds in the user's cache folder (a test that keeps worlds names its own folder)."""
os.environ.setdefault("BLUELIGHT_STAMPS", "off")
"""Nor stamps of the folders they read (:mod:`core.io.stamp`): a test of stamps names its own folder."""

SLOW = os.environ.get("BLUELIGHT_SLOW") == "1"
"""Run the tests marked slow (real worker processes, servers, a browser): ``.ci/run`` sets it, so CI skips none."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Slow tests: those marked so, and every test that uses the dashboard's real workers; skipped unless
    ``BLUELIGHT_SLOW=1``.

    Under pytest-xdist (``--dist loadgroup``, as ``.ci/run`` runs the suite): each file's tests stay in one
    process, so a module's fixtures are built once, and every dashboard test shares one process, so their two
    session-wide rq workers are started once (spread by file, four workers on two cores: the browser test took 176 s,
    not 143 s).
    """
    for item in items:
        if "workers" in getattr(item, "fixturenames", ()) and item.path.is_relative_to(DASHBOARD_TESTS):
            item.add_marker(pytest.mark.slow)
        if not SLOW and item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.skip(reason="slow: run with BLUELIGHT_SLOW=1 (CI does)"))
    if not hasattr(config, "workerinput"):  # not an xdist worker: the suite runs in this one process
        return
    for item in items:
        group = "dashboard" if item.path.is_relative_to(DASHBOARD_TESTS) else str(item.path)
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session")
def london() -> RoadNetwork:
    return load_london()


@pytest.fixture(scope="session")
def engine(london: RoadNetwork) -> RoutingEngine:
    return open_engine(london)


@pytest.fixture(scope="session")
def demo() -> Dataset:
    """The bundled synthetic demo week (Parquet: its times load as microseconds)."""
    return read_dataset(bundled_demo_path())


@pytest.fixture(scope="session")
def westminster() -> RoadNetwork:
    return open_network(WESTMINSTER)


@pytest.fixture(params=TINY_NETWORKS)
def tiny(request: pytest.FixtureRequest) -> RoadNetwork:
    return open_network(NETWORKS / request.param)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20160101)
