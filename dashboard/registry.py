"""Callbacks as plain module functions, attached to an app by :func:`attach`.

``dash.callback`` hands its callbacks to the first app created and forgets them, so a second app in the same
process (a test, a benchmark) would have none. Here each callback module records its callbacks with
:func:`callback` / :func:`clientside`, the function itself stays untouched (tests call it directly), and
:func:`attach` registers them all on each new app.

Registered, each callback refuses inputs it cannot read with HTTP 400 (:func:`refusing`): a browser never sends
them, so they come from a client that is not the page, and that client's mistake is no server error.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from typing import Any, TypeVar

from dash import ClientsideFunction, Dash
from werkzeug.exceptions import BadRequest

from dashboard.access import requiring

__all__ = ["attach", "callback", "clientside", "refusing"]

logger = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., Any])

_SERVER: list[tuple[tuple[Any, ...], dict[str, Any], Callable[..., Any]]] = []
_CLIENT: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []


def callback(*args: Any, role: str | None = None, **kwargs: Any) -> Callable[[F], F]:
    """Record a server callback (same arguments as ``dash.callback``); return the function unchanged.

    With ``role``, a signed-in user must have that role when the dashboard needs a sign-in
    (:func:`dashboard.access.requiring`).
    """

    def record(fn: F) -> F:
        _SERVER.append((args, kwargs, fn if role is None else requiring(role, fn)))
        return fn

    return record


def clientside(function_name: str, *args: Any, **kwargs: Any) -> None:
    """Record a callback run in the browser by ``window.dash_clientside.bluelight[function_name]`` (assets/)."""
    _CLIENT.append((function_name, args, kwargs))


def refusing(fn: F) -> F:
    """``fn``, answering HTTP 400 where its inputs break it (values of a type no page sends); logged with the trace.

    Tests call the callbacks themselves, so a callback that breaks on the page's own values still fails them.
    """

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except (TypeError, AttributeError, KeyError, ValueError, IndexError) as err:
            logger.warning(
                "callback %s refused its inputs (%s: %s)", fn.__name__, type(err).__name__, err, exc_info=True
            )
            raise BadRequest(f"callback {fn.__name__}: inputs it cannot read ({type(err).__name__})") from err

    return run  # type: ignore[return-value]


def attach(app: Dash) -> None:
    """Register every recorded callback on ``app``, each :func:`refusing` what it cannot read."""
    for args, kwargs, fn in _SERVER:
        app.callback(*args, **kwargs)(refusing(fn))
    for name, args, kwargs in _CLIENT:
        app.clientside_callback(ClientsideFunction("bluelight", name), *args, **kwargs)  # type: ignore[no-untyped-call]
