"""Sign-in off loopback (real Flask test clients, real Redis): pages and callbacks refused without a session, the
trainer's callbacks refused to a dispatcher, nothing changed on loopback."""

from __future__ import annotations

import dataclasses
import uuid
from collections.abc import Iterator
from typing import Any

import pytest
from dash import Dash
from flask.testing import FlaskClient

from core.errors import ConfigError
from core.live import training
from core.records.incidents import Dataset
from dashboard import ids
from dashboard.access import LOGIN_URL
from dashboard.app import create_app
from dashboard.guard import UPDATE_PATH
from dashboard.settings import DashboardSettings, is_loopback
from tests.dashboard.conftest import SETTINGS, callback_request
from workers import classes, users
from workers.queue import connect

PASSWORD = "correct horse battery"


@pytest.fixture(scope="module")
def signed(redis_url: str, demo: Dataset) -> Dash:
    """The app as it runs bound to a non-loopback address."""
    return create_app(
        dataclasses.replace(SETTINGS, login=True, login_attempts="1000/minute"),
        conn=connect(redis_url),
        redis_url=redis_url,
        ds=demo,
    )


@pytest.fixture
def people(redis_url: str) -> Iterator[dict[str, str]]:
    """A dispatcher and a trainer, with names of their own (removed afterwards)."""
    conn = connect(redis_url)
    tag = uuid.uuid4().hex[:6]
    made = {"dispatcher": f"disp-{tag}", "trainer": f"train-{tag}"}
    for role, name in made.items():
        users.create(conn, name, role, PASSWORD)
    yield made
    for name in made.values():
        users.remove(conn, name)


def _sign_in(client: FlaskClient, name: str, password: str = PASSWORD, nxt: str = "/") -> Any:
    return client.post(LOGIN_URL, data={"name": name, "password": password, "next": nxt})


def _call(client: FlaskClient, app: Dash, output: str, values: list[Any]) -> Any:
    return client.post(UPDATE_PATH, json=callback_request(output, app.callback_map[output], values))


def test_without_a_session_pages_and_callbacks_are_refused_and_with_one_allowed(
    signed: Dash, people: dict[str, str]
) -> None:
    client = signed.server.test_client()
    page = client.get("/live?x=1")
    assert page.status_code == 302 and page.headers["Location"] == f"{LOGIN_URL}?next=%2Flive%3Fx%3D1"
    for path in ("/_dash-layout", "/_dash-dependencies", "/assets/style.css"):
        assert client.get(path).status_code == 401, path
    page_cb = f"{ids.PAGE}.children"
    refused = _call(client, signed, page_cb, ["/", ""])
    assert refused.status_code == 401 and refused.get_json()["field"] == "session"
    assert client.get("/api/v1/openapi.json").status_code == 200  # the API keeps its own tokens

    assert _sign_in(client, people["dispatcher"], "not the password").status_code == 401
    assert _sign_in(client, "nobody-" + uuid.uuid4().hex[:6]).status_code == 401
    assert client.get("/").status_code == 302  # still nobody
    answer = _sign_in(client, people["dispatcher"], nxt="/live")
    assert answer.status_code == 302 and answer.headers["Location"] == "/live"
    assert client.get("/").status_code == 200
    assert _call(client, signed, page_cb, ["/", ""]).status_code == 200
    assert client.get("/logout").status_code == 302
    assert client.get("/").status_code == 302


def test_sign_in_goes_back_only_to_a_page_of_this_site(signed: Dash, people: dict[str, str]) -> None:
    for elsewhere in ("https://evil.example/", "//evil.example/", "/\\evil.example"):
        answer = _sign_in(signed.server.test_client(), people["dispatcher"], nxt=elsewhere)
        assert answer.headers["Location"] == "/", elsewhere


def test_a_dispatcher_cannot_read_the_class_and_writes_only_their_own_answers(
    signed: Dash, people: dict[str, str], redis_url: str
) -> None:
    conn = connect(redis_url)
    code = classes.new_class(conn)
    other = training.new_session("00000001", None, [], "run", 0)  # another trainee's answers, already kept
    classes.save_session(conn, code, "Someone Else", other)
    trainer, dispatcher = signed.server.test_client(), signed.server.test_client()
    _sign_in(trainer, people["trainer"])
    _sign_in(dispatcher, people["dispatcher"])
    table, export = f"{ids.TRAINER_TABLE}.children", f"{ids.TRAINER_DOWNLOAD}.data"
    new_code = f"..{ids.TRAINER_CODE}.value...{ids.TRAINER_MESSAGE}.children.."
    for output, values in (
        (table, [1, code]),
        (export, [1, code]),
        (new_code, [1, None, None, None, None, None]),
    ):
        assert _call(dispatcher, signed, output, values).status_code == 403, output
    assert "Someone Else" in _call(trainer, signed, table, [1, code]).get_data(as_text=True)
    page = _call(dispatcher, signed, f"{ids.PAGE}.children", ["/trainer", ""]).get_data(as_text=True)
    assert "Trainers only" in page and ids.TRAINER_TABLE not in page
    assert "Trainer" not in dispatcher.get("/_dash-layout").get_data(as_text=True)  # not offered either
    assert "Trainer" in trainer.get("/_dash-layout").get_data(as_text=True)

    # a trainee typing another's name still writes under their own
    shared = _call(dispatcher, signed, f"{ids.TRAIN_SHARED}.children", [other, code, "Someone Else"])
    assert shared.status_code == 200
    kept = classes.sessions_of(conn, code)
    assert set(kept) == {"Someone Else", people["dispatcher"]} and kept["Someone Else"] == other


def test_a_removed_user_is_signed_out_at_once_in_every_web_process(
    signed: Dash, people: dict[str, str], redis_url: str, demo: Dataset
) -> None:
    second = create_app(
        dataclasses.replace(SETTINGS, login=True), conn=connect(redis_url), redis_url=redis_url, ds=demo
    )
    one, two = signed.server.test_client(), second.server.test_client()
    _sign_in(one, people["dispatcher"])
    cookie = one.get_cookie("session")
    assert cookie is not None
    two.set_cookie("session", cookie.value)  # the same browser, answered by another web process
    assert two.get("/").status_code == 200  # both sign with the key kept in their Redis
    users.remove(connect(redis_url), people["dispatcher"])
    assert one.get("/").status_code == 302 and two.get("/").status_code == 302


def test_sign_in_attempts_are_limited_per_address(
    redis_url: str, demo: Dataset, people: dict[str, str]
) -> None:
    strict = create_app(
        dataclasses.replace(SETTINGS, login=True, login_attempts="3/minute"),
        conn=connect(redis_url),
        redis_url=redis_url,
        ds=demo,
    )
    client = strict.server.test_client()
    tries = [_sign_in(client, people["dispatcher"], "guess-" + str(k)).status_code for k in range(4)]
    assert tries == [401, 401, 401, 429]
    assert _sign_in(client, people["dispatcher"]).status_code == 429  # even the right password, for a minute
    assert client.get(LOGIN_URL).status_code == 200  # the form itself is not counted


def test_on_loopback_nobody_signs_in(app: Dash) -> None:
    client = app.server.test_client()
    assert client.get("/").status_code == 200
    assert _call(client, app, f"{ids.PAGE}.children", ["/trainer", ""]).status_code == 200
    assert "password" not in client.get(LOGIN_URL).get_data(as_text=True)  # Dash's page, no sign-in form


def test_users_are_checked_when_made(redis_url: str) -> None:
    conn = connect(redis_url)
    name = "u-" + uuid.uuid4().hex[:6]
    for bad_name, role, password, word in (
        ("", "trainer", PASSWORD, "user name"),
        ("a b", "trainer", PASSWORD, "user name"),
        (name, "admin", PASSWORD, "role"),
        (name, "trainer", "short", "at least 10"),
    ):
        with pytest.raises(ConfigError, match=word):
            users.create(conn, bad_name, role, password)
    users.create(conn, name, "trainer", PASSWORD)
    try:
        with pytest.raises(users.UserExists):
            users.create(conn, name, "dispatcher", PASSWORD)
        assert PASSWORD not in str(conn.hget("bluelight:users", name))  # only a salted hash is kept
        assert users.check(conn, name, PASSWORD) == users.find(conn, name)
        assert users.check(conn, name, PASSWORD + "x") is None
    finally:
        assert users.remove(conn, name) and not users.remove(conn, name)


def test_which_bind_addresses_are_local(monkeypatch: pytest.MonkeyPatch) -> None:
    for host, local in (
        ("127.0.0.1", True),
        ("127.0.0.2", True),
        ("localhost", True),
        ("::1", True),
        ("[::1]", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.168.1.4", False),
        ("bluelight.example", False),
    ):
        assert is_loopback(host) is local, host
    monkeypatch.setenv("BLUELIGHT_HOST", "0.0.0.0")
    assert DashboardSettings.from_env().login
    monkeypatch.setenv("BLUELIGHT_HOST", "127.0.0.1")
    assert not DashboardSettings.from_env().login
    monkeypatch.setenv("BLUELIGHT_LOGIN", "on")  # behind a reverse proxy on this machine
    assert DashboardSettings.from_env().login


def _http(port: int, method: str, path: str, body: str | None = None, cookie: str = "") -> tuple[int, Any]:
    """Status and headers of one request to 127.0.0.1:``port`` (redirects not followed)."""
    import http.client

    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    headers = {"Cookie": cookie} if cookie else {}
    if body is not None:
        headers["Content-Type"] = "application/x-www-form-urlencoded"
    conn.request(method, path, body=body, headers=headers)
    answer = conn.getresponse()
    answer.read()
    conn.close()
    return answer.status, answer.headers


@pytest.mark.slow
def test_a_user_made_with_the_cli_signs_in_to_one_web_process_and_is_known_to_another(
    redis_url: str,
) -> None:
    """Two real ``serve`` processes signing in (``BLUELIGHT_LOGIN=on``), users made and removed as an operator would."""
    from urllib.parse import urlencode

    from click.testing import CliRunner

    from bluelight.cli import main
    from tests.cli.runner import run
    from workers.embedded import free_port, web_process

    name = "op-" + uuid.uuid4().hex[:6]
    made = CliRunner().invoke(
        main,
        ["user", "create", name, "--role", "trainer", "--password-stdin", "--url", redis_url],
        PASSWORD + "\n",
    )
    assert made.exit_code == 0, made.output
    ports = free_port(), free_port()
    with (
        web_process(redis_url, ports[0], env={"BLUELIGHT_LOGIN": "on"}),
        web_process(redis_url, ports[1], env={"BLUELIGHT_LOGIN": "on"}),
    ):
        assert _http(ports[1], "GET", "/")[0] == 302
        status, headers = _http(ports[0], "POST", LOGIN_URL, urlencode({"name": name, "password": PASSWORD}))
        assert status == 302
        cookie = headers["Set-Cookie"].split(";")[0]
        assert "HttpOnly" in headers["Set-Cookie"] and "SameSite=Lax" in headers["Set-Cookie"]
        assert [_http(p, "GET", "/", cookie=cookie)[0] for p in ports] == [200, 200]
        code, listed, _ = run("user", "list", "--url", redis_url)
        assert code == 0
        assert name in listed and "trainer" in listed and PASSWORD not in listed
        assert run("user", "remove", name, "--url", redis_url)[0] == 0
        assert [_http(p, "GET", "/", cookie=cookie)[0] for p in ports] == [302, 302]
