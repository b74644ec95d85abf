"""Sign-in for the pages when the dashboard is not local: Flask-Login sessions, dispatcher and trainer roles.

Bound to loopback (``bluelight serve``'s default) nobody signs in, as before. Bound to any other address (or with
``BLUELIGHT_LOGIN=on``), every page, asset and Dash callback needs a signed-in user (:mod:`workers.users`): a
page asked for without one is sent to ``/login``, anything else is answered 401. The live API keeps its
own tokens. Flask-Login was chosen over dash-auth because its sessions carry a user whose role each callback can
check, where dash-auth's basic auth has a browser prompt, no sign-out and no roles.

The session cookie is signed with ``BLUELIGHT_SECRET_KEY``, else a key generated once and kept in the app's Redis,
so that every web process of one Redis (gunicorn's, a restarted one) accepts the same sessions. It is HttpOnly and
SameSite=Lax, so another site cannot make a signed-in browser post to a callback.
"""

from __future__ import annotations

import functools
import logging
import secrets
from collections.abc import Callable
from datetime import timedelta
from typing import Any, TypeVar
from urllib.parse import urlencode

from flask import Flask, Response, redirect, render_template_string, request, session
from flask_limiter import Limiter
from flask_login import LoginManager, UserMixin, current_user, login_user, logout_user
from werkzeug.exceptions import Forbidden
from werkzeug.wrappers import Response as BaseResponse

from dashboard.services import services
from workers import users

__all__ = ["LOGIN_URL", "LOGOUT_URL", "SECRET_KEY", "allows", "attach_access", "requiring", "signed_in"]

LOGIN_URL, LOGOUT_URL = "/login", "/logout"
SECRET_KEY = "bluelight:secret-key"
"""Redis key of the generated session key (when ``BLUELIGHT_SECRET_KEY`` is not set)."""
SHIFT = timedelta(hours=12)
"""How long a sign-in lasts: a shift."""
_OPEN = (LOGIN_URL, LOGOUT_URL, "/api/")
"""Paths that need no session (the API has its tokens)."""
_RANK = {"dispatcher": 0, "trainer": 1}
"""A trainer may do all a dispatcher may."""

logger = logging.getLogger(__name__)
F = TypeVar("F", bound=Callable[..., Any])

_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Bluelight: sign in</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>body{font-family:system-ui,sans-serif;max-width:22rem;margin:4rem auto;color:#1d2733}
label{display:block;margin:.8rem 0 .2rem}input{width:100%;padding:.4rem;box-sizing:border-box}
button{margin-top:1rem;padding:.5rem 1.2rem}.error{color:#a4001d}</style></head>
<body><h1>Bluelight</h1><p>Sign in to see the dashboard.</p>
{% if error %}<p class="error" role="alert">{{ error }}</p>{% endif %}
<form method="post" action="{{ login_url }}"><input type="hidden" name="next" value="{{ next }}">
<label for="name">Name</label><input id="name" name="name" autocomplete="username" required autofocus>
<label for="password">Password</label>
<input id="password" name="password" type="password" autocomplete="current-password" required>
<button type="submit">Sign in</button></form>
<p><small>An administrator adds users with <code>bluelight user create NAME --role dispatcher|trainer</code>.
</small></p></body></html>"""


class SignedIn(UserMixin):  # type: ignore[misc]
    """A signed-in user as Flask-Login wants one: its id is the user's name."""

    def __init__(self, user: users.User) -> None:
        self.user = user

    def get_id(self) -> str:
        return self.user.name


def _required() -> bool:
    return services().settings.login


def signed_in() -> users.User | None:
    """Who is signed in to this request; None when nobody is, or when the dashboard needs no sign-in."""
    if not _required() or not current_user.is_authenticated:
        return None
    found: users.User = current_user.user
    return found


def allows(role: str) -> bool:
    """Whether this request may do what ``role`` may: always, when the dashboard needs no sign-in."""
    if not _required():
        return True
    who = signed_in()
    return who is not None and _RANK.get(who.role, -1) >= _RANK[role]


def requiring(role: str, fn: F) -> F:
    """``fn`` (a callback), answering 403 to a request that may not do what ``role`` may."""

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        if not allows(role):
            raise Forbidden(f"{fn.__name__} needs a {role}'s sign-in")
        return fn(*args, **kwargs)

    return run  # type: ignore[return-value]


def _safe_next(target: str | None) -> str:
    """Where to go after signing in: a path of this site only (never ``//elsewhere`` or a full URL)."""
    if not target or not target.startswith("/") or target.startswith("//") or "\\" in target:
        return "/"
    return target


def _session_key(secret: str | None) -> str:
    if secret:
        return secret
    conn = services().conn
    conn.set(SECRET_KEY, secrets.token_hex(32), nx=True)
    raw = conn.get(SECRET_KEY)
    return raw.decode() if isinstance(raw, bytes) else str(raw)


def attach_access(server: Flask, limiter: Limiter, *, secret: str | None, attempts: str) -> None:
    """Sign-in on ``server`` when its settings ask for it (``settings.login``); nothing otherwise.

    ``attempts`` (Flask-Limiter syntax, e.g. ``10/minute``) limits sign-in attempts per address.
    """
    with server.app_context():
        if not _required():
            return
        server.secret_key = _session_key(secret)
    server.config.update(
        SESSION_COOKIE_HTTPONLY=True, SESSION_COOKIE_SAMESITE="Lax", PERMANENT_SESSION_LIFETIME=SHIFT
    )
    manager = LoginManager(server)

    @manager.user_loader  # type: ignore[untyped-decorator]
    def load(name: str) -> SignedIn | None:
        found = users.find(services().conn, name)
        return None if found is None else SignedIn(found)

    def page(error: str | None = None, status: int = 200) -> tuple[str, int]:
        nxt = _safe_next(request.values.get("next"))
        return render_template_string(_PAGE, error=error, next=nxt, login_url=LOGIN_URL), status

    def login() -> Any:
        if request.method == "GET":
            return page()
        name, password = request.form.get("name", ""), request.form.get("password", "")
        found = users.check(services().conn, name, password)
        if found is None:
            logger.warning("sign-in refused for %r from %s", name[:40], request.remote_addr)
            return page("Wrong name or password.", 401)
        login_user(SignedIn(found))
        session.permanent = True  # for a shift (PERMANENT_SESSION_LIFETIME), not until the browser closes
        logger.info("%s (%s) signed in from %s", found.name, found.role, request.remote_addr)
        return redirect(_safe_next(request.form.get("next")))

    def logout() -> Any:
        logout_user()
        return redirect(LOGIN_URL)

    server.add_url_rule(
        LOGIN_URL,
        "bluelight_login",
        limiter.limit(attempts, methods=["POST"])(login),
        methods=["GET", "POST"],
    )
    server.add_url_rule(LOGOUT_URL, "bluelight_logout", logout, methods=["GET", "POST"])

    def gate() -> BaseResponse | tuple[Response, int] | None:
        if request.path.startswith(_OPEN) or current_user.is_authenticated:
            return None
        if request.method == "GET" and not request.path.startswith(("/_dash", "/assets", "/_reload")):
            return redirect(f"{LOGIN_URL}?{urlencode({'next': request.full_path.rstrip('?')})}")
        response = Response('{"error": "sign in first", "field": "session"}', mimetype="application/json")
        return response, 401

    server.before_request_funcs.setdefault(None, []).insert(0, gate)  # before the callback check
