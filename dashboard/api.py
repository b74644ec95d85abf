"""The ingest API of live (shadow) mode, ``/api/v1``: a CAD posts calls and vehicle statuses, reads recommendations.

It is a Flask blueprint on Dash's own server: one process, one port and one bind address (127.0.0.1 by default)
for the page and the API, and the page reads what the API stored without another hop. Flask's routing, JSON
errors and per-request body limit are all it needs; Flask-Limiter rate-limits it, jsonschema checks the bodies
(:mod:`core.live.shadow`). Every request but the OpenAPI description needs ``Authorization: Bearer <token>``.

A call is stored in Redis (:mod:`workers.live`) before it is answered 202, and its evaluation is submitted as a
run (:func:`workers.queue.submit_live_call`): a web process restarted, a worker killed or a call posted twice loses
nothing and evaluates nothing twice. Reading a call whose work was lost (a dead worker) reconciles its run.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable
from typing import Any

import pandas as pd
from flask import Blueprint, Flask, Response, request
from flask_limiter import Limiter
from flask_limiter.util import get_remote_address
from redis.exceptions import RedisError
from rq import Queue, Worker
from werkzeug.exceptions import MethodNotAllowed, NotFound
from werkzeug.routing import Map, Rule

from core.io.geography import load_geography
from core.live.shadow import CALL_SCHEMA, ID_PATTERN, STATUS_SCHEMA, LiveInputError, parse_call, parse_status
from dashboard.services import services
from workers import live, tokens
from workers.queue import live_run_id, reconcile, submit_live_call

__all__ = ["API_PREFIX", "MAX_BODY_BYTES", "attach_api", "openapi"]

API_PREFIX = "/api/v1"
MAX_BODY_BYTES = 64 * 1024
"""Largest request body taken; a call or a status is a few hundred bytes (larger: 413)."""

RECONCILE_EVERY_S = 2
"""A pending call's run is reconciled at most this often, however often it is asked for, seconds."""

logger = logging.getLogger(__name__)
api = Blueprint("bluelight_api", __name__, url_prefix=API_PREFIX)
SCOPE_OF = {
    f"{api.name}.post_call": "ingest",
    f"{api.name}.post_status": "ingest",
    f"{api.name}.get_call": "read",
}
"""The scope each route needs besides ``admin`` (:mod:`workers.tokens`); the health check takes any valid token."""


def _error(status: int, message: str, field: str | None = None) -> Response:
    body: dict[str, Any] = {"error": message}
    if field is not None:
        body["field"] = field
    return Response(json.dumps(body), status=status, mimetype="application/json")


def _json(status: int, body: Any, headers: dict[str, str] | None = None) -> Response:
    return Response(json.dumps(body), status=status, mimetype="application/json", headers=headers)


def _refuse_constant(name: str) -> Any:
    raise LiveInputError("body", f"{name} is not a JSON number")


def _body() -> object:
    """The request's JSON (never more than :data:`MAX_BODY_BYTES` read), or a :class:`LiveInputError`."""
    raw = request.get_data(cache=False)
    try:
        return json.loads(raw, parse_constant=_refuse_constant)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LiveInputError("body", f"not JSON ({err})") from err


@api.before_request
def _guard() -> Response | None:
    request.max_content_length = MAX_BODY_BYTES
    if request.content_length is not None and request.content_length > MAX_BODY_BYTES:
        return _error(
            413, f"the body is {request.content_length:,} bytes; at most {MAX_BODY_BYTES:,} are taken"
        )
    if request.endpoint == f"{api.name}.openapi_description":
        return None
    given = request.headers.get("Authorization", "")
    s = services()
    token = tokens.lookup(s.conn, given[7:], s.bootstrap_digest()) if given.startswith("Bearer ") else None
    if token is None:
        return _error(
            401,
            "a valid token is needed: Authorization: Bearer <token> (`bluelight token create`, or BLUELIGHT_API_TOKEN)",
            "Authorization",
        )
    if token.revoked:
        return _error(403, f"token {token.name} was revoked", "Authorization")
    need = SCOPE_OF.get(request.endpoint or "")
    if need is not None and token.scope not in (need, "admin"):
        return _error(403, f"token {token.name} has scope {token.scope}; this needs {need}", "Authorization")
    logger.info("%s %s by token %s", request.method, request.path, token.name)
    return None


@api.after_request
def _allow(response: Response) -> Response:
    """``Allow`` lists what the route serves: Werkzeug's own would add the methods of Dash's catch-all page route."""
    rule = request.url_rule
    if request.method == "OPTIONS" and rule is not None and rule.methods is not None:
        response.headers["Allow"] = ", ".join(sorted(rule.methods))
    return response


def _refused(status: int, message: str, field: str) -> Response:
    """A refusal of an authenticated request, also kept for the live page (:func:`workers.live.record_problem`)."""
    try:
        live.record_problem(services().conn, status, request.path, message)
    except RedisError:
        logger.warning("could not keep the refusal of %s: Redis unreachable", request.path)
    return _error(status, message, field)


@api.errorhandler(LiveInputError)
def _bad_input(err: LiveInputError) -> Response:
    return _refused(err.status, str(err), err.field)


@api.errorhandler(413)
def _too_large(_err: Exception) -> Response:
    return _error(413, f"the body is larger than the {MAX_BODY_BYTES:,} bytes taken")


@api.errorhandler(429)
def _too_many(err: Exception) -> Response:
    return _error(429, f"too many requests ({getattr(err, 'description', err)})")


@api.errorhandler(RedisError)
def _redis_down(err: RedisError) -> Response:
    return _error(503, f"the store (Redis) cannot be reached: {err}; send it again (a repeat is safe)")


def _call_url(incident_id: str) -> str:
    return f"{API_PREFIX}/calls/{incident_id}"


@api.post("/calls")
def post_call() -> Response:
    """Take a call: 202 and its URL; an identical repeat is 202 again, the same id with other content 409."""
    s = services()
    call = parse_call(
        _body(), geography=load_geography(), window=s.live_window, now=pd.Timestamp.now(tz="UTC")
    )
    try:
        new = live.store_call(s.conn, call)
    except live.DuplicateCall as err:
        return _refused(409, str(err), "incident_id")
    run = submit_live_call(
        s.conn, dataset=s.fingerprint, incident_id=call.incident_id, queue=s.settings.queue
    )
    url = _call_url(call.incident_id)
    return _json(
        202,
        {"incident_id": call.incident_id, "url": url, "new": new, "run_id": run.run_id},
        headers={"Location": url},
    )


@api.post("/vehicles/<vehicle_id>/status")
def post_status(vehicle_id: str) -> Response:
    """Take a vehicle's status (AVL) update: 202 (an identical repeat changes nothing)."""
    s = services()
    update = parse_status(
        vehicle_id,
        _body(),
        fleet=s.fleet_ids,
        geography=load_geography(),
        window=s.live_window,
        now=pd.Timestamp.now(tz="UTC"),
    )
    new = live.store_status(s.conn, update)
    return _json(202, {"vehicle_id": vehicle_id, "new": new})


@api.get("/calls/<incident_id>")
def get_call(incident_id: str) -> Response:
    """The call, and its recommendation once ready (``status``: ``pending``, ``ready`` or ``failed``)."""
    s = services()
    run_id = live_run_id(s.fingerprint, incident_id)
    record = live.read_live(s.conn, {incident_id: run_id})[incident_id]
    if record is None:
        return _error(404, f"no live call {incident_id}", "incident_id")
    body: dict[str, Any] = {"call": record.call.to_json(), "status": "ready" if record.ready else "pending"}
    if record.ready:
        body["recommendation"] = record.recommendation
        if record.recommendation is None:
            body["reason"] = "no vehicle in London is free"
    else:
        progress = s.progress(run_id)
        if progress.failures:
            body["status"], body["reason"] = "failed", "; ".join(progress.failures.values())
        elif not progress.total:  # stored, but the web process died before it was submitted
            submit_live_call(s.conn, dataset=s.fingerprint, incident_id=incident_id, queue=s.settings.queue)
        elif s.conn.set(f"bluelight:live:reconciled:{incident_id}", 1, nx=True, ex=RECONCILE_EVERY_S):
            reconcile(s.conn, run_id)  # a dead worker's job is queued again (a no-op while it is alive)
    if record.sent is not None:
        body["sent"] = record.sent
    return _json(200, body)


@api.get("/health")
def health() -> Response:
    """Redis, the workers and the queue's depth: 200 when Redis answers and a worker serves, else 503."""
    s = services()
    try:
        s.conn.ping()
        workers = int(Worker.count(connection=s.conn))
        depth = int(Queue(s.settings.queue, connection=s.conn).count)
    except RedisError as err:
        return _json(503, {"redis": f"unreachable: {err}", "workers": None, "queue_depth": None})
    ok = workers > 0
    return _json(
        200 if ok else 503,
        {
            "redis": "ok",
            "workers": workers,
            "queue_depth": depth,
            "queue": s.settings.queue,
            "dataset": s.ds.meta.label,
        },
    )


@api.get("/openapi.json")
def openapi_description() -> Response:
    """The API's OpenAPI 3.1 description (no token needed)."""
    return _json(200, openapi(_examples()))


def _examples() -> dict[str, Any]:
    """A call and a status the server takes (the description's examples, where a client or a fuzzer starts).

    The served data set's first Category A call's time and place, and its first vehicle.
    """
    s = services()
    inc = s.ds.incidents
    category_a = inc[inc["category"].isin(["red1", "red2"])]
    first = category_a.iloc[
        int(category_a["call_time"].to_numpy().argmin())
    ]  # one pass, no sort: a year is 1.1 M rows
    when = first.call_time.tz_convert("UTC").isoformat()
    return {
        "Call": {
            "incident_id": "EXAMPLE-1",
            "call_time": when,
            "lat": round(float(first.lat), 6),
            "lon": round(float(first.lon), 6),
            "category": str(first.category),
        },
        "Status": {"time": when, "status": "off_duty"},
        "vehicle_id": sorted(s.fleet_ids)[0],
    }


def openapi(examples: dict[str, Any] | None = None) -> dict[str, Any]:
    """The OpenAPI 3.1 description, with the very schemas the bodies are checked against (and ``examples``)."""
    examples = examples or {}
    error = {
        "type": "object",
        "required": ["error"],
        "properties": {"error": {"type": "string"}, "field": {"type": "string"}},
    }

    refused = {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}

    def answers(ok: str, *codes: int) -> dict[str, Any]:
        out: dict[str, Any] = {ok: {"description": "taken" if ok == "202" else "the resource"}}
        for c in codes:
            out[str(c)] = {"description": _STATUS_TEXT[c], "content": refused}
        return out

    def body(name: str) -> dict[str, Any]:
        content: dict[str, Any] = {"schema": {"$ref": f"#/components/schemas/{name}"}}
        if name in examples:
            content["example"] = examples[name]
        return {"required": True, "content": {"application/json": content}}

    return {
        "openapi": "3.1.0",
        "info": {
            "title": "Bluelight live (shadow) mode",
            "version": "1",
            "description": "Calls and vehicle statuses from a CAD; the auction's recommendation for each call.",
        },
        "security": [{"bearer": []}],
        "paths": {
            "/calls": {
                "post": {
                    "operationId": "postCall",
                    "summary": "Take a call (scope ingest)",
                    "requestBody": body("Call"),
                    "responses": {
                        **answers("202", 400, 401, 403, 409, 413, 422, 429),
                        "202": {
                            "description": "taken; its recommendation follows at the URL given",
                            "content": {
                                "application/json": {"schema": {"$ref": "#/components/schemas/Taken"}}
                            },
                            "links": {
                                "GetCall": {
                                    "operationId": "getCall",
                                    "parameters": {"incident_id": "$response.body#/incident_id"},
                                }
                            },
                        },
                    },
                }
            },
            "/vehicles/{vehicle_id}/status": {
                "post": {
                    "operationId": "postStatus",
                    "summary": "Take a vehicle's status (scope ingest)",
                    "requestBody": body("Status"),
                    "parameters": [
                        {
                            "name": "vehicle_id",
                            "in": "path",
                            "required": True,
                            "schema": {"type": "string", "maxLength": 40},
                            **({"example": examples["vehicle_id"]} if "vehicle_id" in examples else {}),
                        }
                    ],
                    "responses": answers("202", 400, 401, 403, 413, 422, 429),
                }
            },
            "/calls/{incident_id}": {
                "get": {
                    "operationId": "getCall",
                    "summary": "A call and its recommendation once ready (scope read)",
                    "parameters": [
                        {
                            "name": "incident_id",
                            "in": "path",
                            "required": True,
                            "schema": {"type": "string", "pattern": ID_PATTERN},
                        }
                    ],
                    "responses": answers("200", 401, 403, 404, 429),
                }
            },
            "/health": {
                "get": {
                    "operationId": "health",
                    "summary": "Redis, workers and queue depth (any token)",
                    "responses": answers("200", 401, 403, 429, 503),
                }
            },
        },
        "servers": [{"url": API_PREFIX}],
        "components": {
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer"}},
            "schemas": {
                "Call": _plain(CALL_SCHEMA),
                "Status": _plain(STATUS_SCHEMA),
                "Error": error,
                "Taken": {
                    "type": "object",
                    "required": ["incident_id", "url"],
                    "properties": {
                        "incident_id": {"type": "string"},
                        "url": {"type": "string"},
                        "new": {"type": "boolean"},
                        "run_id": {"type": "string"},
                    },
                },
            },
        },
    }


_STATUS_TEXT = {
    400: "the body breaks its schema (the answer names the field)",
    401: "no valid token",
    403: "the token lacks the scope this needs, or was revoked (the answer says which)",
    404: "no such call",
    422: "the body keeps to its schema but cannot be taken here: a time far from now and from the data set, a place "
    "outside London's boroughs, a vehicle not in the fleet (the answer names the field)",
    409: "the incident id was taken with other content",
    413: "the body is too large",
    429: "too many requests",
    503: "the store or the workers are not available",
}


def _plain(schema: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in schema.items() if k != "$schema"}


def _token_key() -> str:
    """Whose request it is, for the limit: a digest of its bearer token (never the token), or its address."""
    given = request.headers.get("Authorization", "")
    if given.startswith("Bearer ") and len(given) > 7:
        return "token:" + hashlib.sha256(given[7:].encode()).hexdigest()[:16]
    return "address:" + get_remote_address()


def _api_only(server: Flask) -> Callable[[], Response | None]:
    """A check that a request under the API's prefix is one of its routes: 405 with their ``Allow``, else 404.

    Without it, a method the API does not serve reaches Dash's catch-all page route and gets a page (200).
    """
    routes = Map(
        [
            Rule(r.rule, methods=r.methods, endpoint=r.endpoint)
            for r in server.url_map.iter_rules()
            if r.endpoint.startswith(f"{api.name}.")
        ]
    ).bind("")

    def check() -> Response | None:
        if not request.path.startswith(f"{API_PREFIX}/") or (request.endpoint or "").startswith(
            f"{api.name}."
        ):
            return None
        try:
            routes.match(request.path, method=request.method)
        except MethodNotAllowed as err:
            allowed = sorted(err.valid_methods or [])
            answer = _error(405, f"{request.method} is not served here: {', '.join(allowed)}")
            answer.headers["Allow"] = ", ".join(allowed)
            return answer
        except NotFound:
            return _error(404, f"no API route {request.path}")
        return None

    return check


def attach_api(server: Flask, rate_limit: str, storage_uri: str = "memory://") -> Limiter:
    """Register the API on the app's Flask server, rate-limited per client address and per token; its limiter.

    ``rate_limit`` (e.g. ``200/second``) holds for each address and for each token. The counts are kept in
    ``storage_uri``, the app's own Redis, so that every web process of one Redis (gunicorn's) shares them; should
    that Redis be unreachable, each process counts in memory meanwhile rather than refuse.
    """
    limiter = Limiter(
        get_remote_address,
        app=server,
        storage_uri=storage_uri,
        default_limits=[],
        in_memory_fallback_enabled=True,
        key_prefix="bluelight:limits",
    )
    limiter.limit(rate_limit, key_func=get_remote_address)(api)
    limiter.limit(rate_limit, key_func=_token_key)(api)
    server.register_blueprint(api)
    server.before_request(_api_only(server))
    return limiter
