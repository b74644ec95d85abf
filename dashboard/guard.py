"""Dash's callback endpoint refuses a malformed request with 400, before Dash reads it.

Dash answers a body it cannot read (``{}``, a callback that does not exist, inputs that are not the callback's)
with an exception, which Flask turns into HTTP 500: a server error for the client's mistake, and a traceback in the
log for every probe. The check here compares the request with the callback it names (:attr:`dash.Dash.callback_map`):
its output is a callback's, and its inputs and state are exactly that callback's, in order. The values themselves
are the callbacks' to check, as each does (bad choices are a message, never an exception).
"""

from __future__ import annotations

from typing import Any

from dash import Dash
from flask import Flask, Response, jsonify, request

__all__ = ["UPDATE_PATH", "attach_guard", "callback_problem"]

UPDATE_PATH = "/_dash-update-component"


def attach_guard(app: Dash) -> None:
    """Check every request to ``app``'s callback endpoint (:func:`callback_problem`) before Dash does."""

    def check() -> tuple[Response, int] | None:
        if request.method != "POST" or not request.path.endswith(UPDATE_PATH):
            return None
        problem = callback_problem(request.get_json(silent=True), app.callback_map)
        if problem is None:
            return None
        message, field = problem
        return jsonify(error=message, field=field), 400

    server: Flask = app.server
    server.before_request(check)


def _is_ref(value: Any) -> bool:
    return (
        isinstance(value, dict)
        and isinstance(value.get("id"), str)
        and isinstance(value.get("property"), str)
    )


def callback_problem(body: Any, callback_map: dict[str, Any]) -> tuple[str, str] | None:
    """What is wrong with a callback request's ``body`` (a message and the field), or None if Dash can run it."""
    if not isinstance(body, dict):
        return "the body is not a JSON object", "body"
    output = body.get("output")
    if not isinstance(output, str) or output not in callback_map:
        return "no callback has this output", "output"
    cb = callback_map[output]
    if "callback" not in cb:
        return "this callback runs in the browser, not here", "output"
    for field in ("inputs", "state"):
        declared = cb.get(field, [])
        given = body.get(field, [])
        if not isinstance(given, list) or len(given) != len(declared):
            return f"{len(declared)} {field} expected, as the callback declares", field
        for got, want in zip(given, declared, strict=True):
            if not _is_ref(got) or (got["id"], got["property"]) != (want["id"], want["property"]):
                return f"not the callback's {field}: each is {{id, property, value}} in its order", field
    outputs = body.get("outputs", [])
    declared_outputs = cb.get("output")
    n_outputs = len(declared_outputs) if isinstance(declared_outputs, list) else 1
    if isinstance(outputs, dict):
        outputs = [outputs]
    if not isinstance(outputs, list) or (
        outputs and (len(outputs) != n_outputs or not all(map(_is_ref, outputs)))
    ):
        return f"{n_outputs} outputs expected, each {{id, property}}", "outputs"
    changed = body.get("changedPropIds", [])
    if not isinstance(changed, list) or not all(isinstance(c, str) for c in changed):
        return "a list of 'id.property' texts expected", "changedPropIds"
    return None
