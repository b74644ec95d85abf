"""Dashboard tests: the app built by its factory on a real Redis with real workers; callbacks called directly.

A callback that reads ``dash.ctx`` gets its trigger through Dash's own context variable (:func:`triggered`), and
:func:`serving` gives a callback the Flask app context it finds its services in. No tiles: nothing leaves the
machine.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from dash import Dash
from dash._callback_context import context_value
from dash._utils import AttributeDict
from rq import Worker

from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.evaluation import CallEvaluator
from dashboard.app import create_app
from dashboard.settings import DashboardSettings
from workers.embedded import private_redis, spawn_workers
from workers.queue import connect, wait

SETTINGS = DashboardSettings(tile_url=None, training_calls=3, poll_ms=200, api_token="tests-bootstrap-token")
"""The tests' app; its bootstrap token is set, since a generated one is shown only once (on stderr)."""


@pytest.fixture(scope="session")
def redis_url() -> Iterator[str]:
    with private_redis() as url:
        yield url


@pytest.fixture(scope="session")
def workers(redis_url: str) -> Iterator[None]:
    """Two real worker processes serving the demo week, for every dashboard test that needs results."""
    with spawn_workers(redis_url, 2):
        conn, deadline = connect(redis_url), time.monotonic() + 90
        while Worker.count(connection=conn) < 2:  # registered once their data set is loaded
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.1)
        yield


@pytest.fixture(scope="session")
def app(redis_url: str, demo: Dataset) -> Dash:
    return create_app(SETTINGS, conn=connect(redis_url), redis_url=redis_url, ds=demo)


@pytest.fixture(scope="session")
def served(demo: Dataset, engine: RoutingEngine) -> list[int]:
    """Rows (of the demo week's red1 calls) with at least two idle vehicles near them by the record's estimate."""
    ev = CallEvaluator(demo, engine)
    red = demo.incidents[demo.incidents["category"] == "red1"]
    return [k for k in range(400, 700) if ev.evaluate(str(red["incident_id"].iloc[k])).n_bidders >= 2][:10]


@contextmanager
def serving(app: Dash) -> Iterator[None]:
    """Inside a request of ``app``, as a callback runs."""
    with app.server.test_request_context():
        yield


@contextmanager
def triggered(component: str | dict[str, Any], prop: str, value: Any = 1) -> Iterator[None]:
    """As if ``component.prop`` (now ``value``) had triggered the callback."""
    with triggered_together((component, prop, value)):
        yield


@contextmanager
def triggered_together(*changes: tuple[str | dict[str, Any], str, Any]) -> Iterator[None]:
    """As if the browser had merged several changes, each ``(component, prop, value)``, into one call."""

    def prop_id(component: str | dict[str, Any], prop: str) -> str:  # a pattern-matching id as Dash writes it
        cid = (
            component
            if isinstance(component, str)
            else json.dumps(component, sort_keys=True, separators=(",", ":"))
        )
        return f"{cid}.{prop}"

    inputs = [{"prop_id": prop_id(c, prop), "value": value} for c, prop, value in changes]
    token = context_value.set(AttributeDict(triggered_inputs=inputs))
    try:
        yield
    finally:
        context_value.reset(token)


def finish(app: Dash, run_id: str) -> None:
    """Wait for the workers to complete a run."""
    services = app.server.extensions["bluelight"]
    assert wait(services.conn, run_id, timeout_s=180, poll_s=0.1), f"run {run_id} did not finish"


def text(component: Any) -> str:
    """All the text a component tree shows, space-joined."""
    if component is None:
        return ""
    if isinstance(component, str | int | float):
        return str(component)
    if isinstance(component, list | tuple):
        return " ".join(text(c) for c in component)
    return text(getattr(component, "children", None))


def find(component: Any, cls: type) -> list[Any]:
    """Every component of type ``cls`` in a tree."""
    found = [component] if isinstance(component, cls) else []
    children = component if isinstance(component, list | tuple) else getattr(component, "children", None)
    if isinstance(children, list | tuple):
        for c in children:
            found += find(c, cls)
    elif children is not None and not isinstance(children, str | int | float):
        found += find(children, cls)
    return found


def callback_request(cb_key: str, cb: dict[str, Any], values: list[Any]) -> dict[str, Any]:
    """A well-formed request of the callback ``cb_key`` with these values for its inputs and state, in order."""
    refs = [*cb["inputs"], *cb.get("state", [])]
    filled = [{**r, "value": v} for r, v in zip(refs, values, strict=False)]
    n_in = len(cb["inputs"])
    return {
        "output": cb_key,
        "outputs": [{"id": o.component_id, "property": o.component_property} for o in cb["output"]]
        if isinstance(cb["output"], list)
        else {"id": cb["output"].component_id, "property": cb["output"].component_property},
        "inputs": filled[:n_in],
        "state": filled[n_in:],
        "changedPropIds": [f"{r['id']}.{r['property']}" for r in cb["inputs"]],
    }
