"""Callbacks as plain module functions, attached to an app by :func:`attach`.

``dash.callback`` hands its callbacks to the first app created and forgets them, so a second app in the same
process (a test, a benchmark) would have none. Here each callback module records its callbacks with
:func:`callback` / :func:`clientside`, the function itself stays untouched (tests call it directly), and
:func:`attach` registers them all on each new app.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from dash import ClientsideFunction, Dash

__all__ = ["attach", "callback", "clientside"]

F = TypeVar("F", bound=Callable[..., Any])

_SERVER: list[tuple[tuple[Any, ...], dict[str, Any], Callable[..., Any]]] = []
_CLIENT: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []


def callback(*args: Any, **kwargs: Any) -> Callable[[F], F]:
    """Record a server callback (same arguments as ``dash.callback``); return the function unchanged."""

    def record(fn: F) -> F:
        _SERVER.append((args, kwargs, fn))
        return fn

    return record


def clientside(function_name: str, *args: Any, **kwargs: Any) -> None:
    """Record a callback run in the browser by ``window.dash_clientside.bluelight[function_name]`` (assets/)."""
    _CLIENT.append((function_name, args, kwargs))


def attach(app: Dash) -> None:
    """Register every recorded callback on ``app``."""
    for args, kwargs, fn in _SERVER:
        app.callback(*args, **kwargs)(fn)
    for name, args, kwargs in _CLIENT:
        app.clientside_callback(ClientsideFunction("bluelight", name), *args, **kwargs)  # type: ignore[no-untyped-call]
