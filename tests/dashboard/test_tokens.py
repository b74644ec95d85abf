"""The live API's named tokens and their scopes, each route with each scope (Flask's test client, a real Redis)."""

from __future__ import annotations

import uuid

import pytest
from dash import Dash
from redis import Redis

from core.errors import ConfigError
from core.records.incidents import Dataset
from dashboard.services import TOKEN_KEY, Services
from dashboard.settings import DashboardSettings
from tests.cli.runner import run
from tests.conftest import api_status
from workers import live, tokens
from workers.queue import connect


def _call(demo: Dataset) -> dict[str, object]:
    row = demo.incidents[demo.incidents["category"] == "red1"].iloc[3]
    return {
        "incident_id": f"K{uuid.uuid4().hex[:12]}",
        "call_time": row.call_time.isoformat(),
        "lat": float(row.lat),
        "lon": float(row.lon),
        "category": "red1",
    }


def test_each_route_takes_its_scope_and_admin_and_refuses_the_rest(app: Dash, demo: Dataset) -> None:
    conn: Redis = app.server.extensions["bluelight"].conn
    made = {scope: tokens.create(conn, f"t-{scope}-{uuid.uuid4().hex[:6]}", scope) for scope in tokens.SCOPES}
    vehicle = str(demo.vehicles["vehicle_id"].iloc[0])
    client = app.server.test_client()

    def ask(method: str, path: str, token: str, body: object = None) -> tuple[int, dict[str, str]]:
        answer = client.open(path, method=method, json=body, headers={"Authorization": f"Bearer {token}"})
        return answer.status_code, answer.get_json()

    for scope, token in made.items():
        call = _call(demo)
        posted, said = ask("POST", "/api/v1/calls", token, call)
        assert (posted == 202) == (scope in ("ingest", "admin")), (scope, said)
        stored = call["incident_id"] in live.arrivals(conn, 10_000)
        assert stored == (posted == 202)  # nothing is stored from a refused request
        if posted == 403:
            assert (
                f"has scope {scope}; this needs ingest" in said["error"] and said["field"] == "Authorization"
            )
        status, _ = ask(
            "POST",
            f"/api/v1/vehicles/{vehicle}/status",
            token,
            {"time": call["call_time"], "status": "off_duty"},
        )
        assert (status == 202) == (scope in ("ingest", "admin")) and status in (202, 403)
        read, said = ask("GET", f"/api/v1/calls/{call['incident_id']}", token)
        assert read == (403 if scope == "ingest" else 200 if stored else 404), (scope, read, said)
        assert ask("GET", "/api/v1/health", token)[0] in (200, 503)  # any valid token (503: no worker runs)
    assert ask("GET", "/api/v1/health", "not-a-token")[0] == 401
    name = next(t.name for t in tokens.tokens(conn) if t.scope == "read")
    assert tokens.revoke(conn, name) and not tokens.revoke(conn, name)
    refused, said = ask("GET", "/api/v1/health", made["read"])
    assert refused == 403 and said["error"] == f"token {name} was revoked"
    kept = b"".join(conn.hgetall("bluelight:tokens").values())
    assert not any(t.encode() in kept for t in made.values())  # only digests are kept


def test_bad_token_names_and_scopes_are_refused(app: Dash) -> None:
    conn: Redis = app.server.extensions["bluelight"].conn
    for name, scope, message in (
        ("a b", "read", "token name 'a b'"),
        ("bootstrap", "admin", "and not 'bootstrap'"),
        ("ok", "write", "token scope 'write': one of ingest, read, admin"),
    ):
        with pytest.raises(ConfigError, match=message):
            tokens.create(conn, name, scope)
    tokens.create(conn, "twice", "read")
    with pytest.raises(tokens.TokenExists, match="exists already"):
        tokens.create(conn, "twice", "admin")


@pytest.mark.slow
def test_a_token_revoked_is_refused_at_once_by_every_web_process(redis_url: str) -> None:
    """Two real web processes on one Redis; the token created and revoked with the CLI, as an operator would."""
    from workers.embedded import free_port, web_process

    code, token, stderr = run("token", "create", "--name", "CAD-9", "--scope", "ingest", "--url", redis_url)
    assert code == 0 and "only time it is shown" in stderr
    token = token.strip()
    ports = free_port(), free_port()

    with web_process(redis_url, ports[0]), web_process(redis_url, ports[1]):
        assert all(api_status(p, token) in (200, 503) for p in ports)  # accepted (503: no worker runs)
        assert run("token", "revoke", "CAD-9", "--url", redis_url)[0] == 0
        assert [api_status(p, token) for p in ports] == [403, 403]
    code, listed, _ = run("token", "list", "--url", redis_url)
    assert "CAD-9" in listed and "revoked" in listed and token not in listed
    connect(redis_url).delete("bluelight:tokens", "bluelight:token-digests")


def test_a_generated_bootstrap_token_is_shown_once_and_kept_as_its_digest(
    redis_url: str, demo: Dataset
) -> None:
    """Made by the first web process of a Redis, known to the next, and never stored in plain text; one kept in
    plain text by an older version is turned into its digest and still accepted."""
    conn = connect(redis_url)
    conn.delete(TOKEN_KEY)
    first, second = (
        Services(conn=conn, redis_url=redis_url, ds=demo, fingerprint="f", settings=DashboardSettings())
        for _ in range(2)
    )
    token = first.new_bootstrap_token()
    assert token is not None and second.new_bootstrap_token() is None  # one per Redis
    assert token.encode() not in conn.get(TOKEN_KEY)
    found = tokens.lookup(conn, token, second.bootstrap_digest())
    assert found is not None and found.scope == "admin"
    assert tokens.lookup(conn, token + "x", second.bootstrap_digest()) is None

    conn.set(TOKEN_KEY, "an-old-plain-token")
    older = Services(conn=conn, redis_url=redis_url, ds=demo, fingerprint="f", settings=DashboardSettings())
    assert tokens.lookup(conn, "an-old-plain-token", older.bootstrap_digest()) is not None
    assert conn.get(TOKEN_KEY) == tokens.digest("an-old-plain-token").encode()
    conn.delete(TOKEN_KEY)
