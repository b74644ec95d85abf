"""Dash's callback endpoint refuses a malformed request with 400, before Dash reads it.

Dash answers a body it cannot read (``{}``, a callback that does not exist, inputs that are not the callback's)
with an exception, which Flask turns into HTTP 500: a server error for the client's mistake, and a traceback in the
log for every probe. The check here compares the request with the callback it names (:attr:`dash.Dash.callback_map`):
its output is a callback's, and its inputs and state are exactly that callback's, in order. The values themselves
are the callbacks' to check, as each does (bad choices are a message, never an exception).
"""

from __future__ import annotations

from typing import Any

from dash import Dash, Output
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
        and isinstance(value.get("id"), str | dict)
        and isinstance(value.get("property"), str)
    )


def _is_wildcard(declared_id: str) -> bool:
    """A pattern-matching id (``{"type": .., "index": ALL}``) is declared as its JSON text."""
    return declared_id.startswith("{")


def _matches(got: Any, want_id: str, want_property: str) -> bool:
    """``got`` is the reference the renderer sends for the declared ``want_id.want_property``.

    A pattern-matching one is one reference with a dict id (MATCH), or a list of them (ALL); Dash matches their
    ids against the pattern itself.
    """
    if _is_wildcard(want_id):
        refs = got if isinstance(got, list) else [got]
        return all(
            _is_ref(r) and isinstance(r["id"], dict) and r["property"].split("@")[0] == want_property
            for r in refs
        )
    return _is_ref(got) and (got["id"], got["property"].split("@")[0]) == (want_id, want_property)


def _declared_outputs(cb: dict[str, Any]) -> list[tuple[str, str]]:
    """The callback's outputs as (id, property); a duplicate-allowed output's property loses its ``@`` suffix."""
    declared = cb["output"] if isinstance(cb["output"], list | tuple) else [cb["output"]]
    return [(str(o.component_id), o.component_property.split("@")[0]) for o in declared]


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
        if not all(
            _matches(got, want["id"], want["property"]) for got, want in zip(given, declared, strict=True)
        ):
            return f"not the callback's {field}: each is {{id, property, value}} in its order", field
    if not cb.get("no_output"):
        # Dash's fallback for a request without outputs drops what it parses, so a multi-output callback breaks.
        declared_out = _declared_outputs(cb)
        outputs = body.get("outputs")
        given_out = [outputs] if isinstance(cb["output"], Output) else outputs
        if (
            not isinstance(given_out, list)
            or len(given_out) != len(declared_out)
            or not all(_matches(got, *want) for got, want in zip(given_out, declared_out, strict=True))
        ):
            return (
                f"the callback's {len(declared_out)} outputs expected, each {{id, property}} in its order",
                "outputs",
            )
    changed = body.get("changedPropIds", [])
    if not isinstance(changed, list) or not all(isinstance(c, str) for c in changed):
        return "a list of 'id.property' texts expected", "changedPropIds"
    return None
