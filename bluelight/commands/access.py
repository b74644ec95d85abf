"""``bluelight token`` and ``bluelight user``: who may use the live API, and who may sign in to the pages.

Both are kept in the web app's Redis (``--url``, or ``REDIS_URL``; ``serve`` prints its embedded one's), so a
change holds for every web process of that Redis from its next request on.
"""

from __future__ import annotations

import sys
from datetime import datetime
from typing import Any

import click


@click.group()
def token() -> None:
    """The live API's tokens: create one with a scope (ingest, read, admin), list them, revoke one."""


_redis_url = click.option(
    "--url", default=None, help="The web app's Redis (default: REDIS_URL; serve prints its embedded one's)."
)


def _conn(url: str | None) -> Any:
    from bluelight.options import chosen_redis_url
    from workers.queue import connect

    chosen = chosen_redis_url(url)
    if chosen is None:
        raise click.UsageError("give --url or set REDIS_URL: tokens and users live in the web app's Redis")
    return connect(chosen)


@token.command("create")
@click.option("--name", required=True, help="Who holds it (1-40 letters, digits, _ . -), e.g. CAD-1.")
@click.option("--scope", type=click.Choice(["ingest", "read", "admin"]), required=True)
@_redis_url
def token_create(name: str, scope: str, url: str | None) -> None:
    """Create a token; it is printed once (Redis keeps only its digest)."""
    from workers import tokens

    click.echo(tokens.create(_conn(url), name, scope))
    click.echo(f"token {name} ({scope}) created; this is the only time it is shown", err=True)


@token.command("list")
@_redis_url
def token_list(url: str | None) -> None:
    """Every token's name, scope, creation time and whether it was revoked (never the token)."""
    from workers import tokens

    for t in tokens.tokens(_conn(url)):
        when = datetime.fromtimestamp(t.created).astimezone().isoformat(timespec="seconds")
        click.echo(f"{t.name:40s} {t.scope:7s} {when} {'revoked' if t.revoked else 'live'}")


@token.command("revoke")
@click.argument("name")
@_redis_url
def token_revoke(name: str, url: str | None) -> None:
    """Revoke a token: every web process of that Redis refuses it from its next request."""
    from workers import tokens

    if not tokens.revoke(_conn(url), name):
        raise click.ClickException(f"no live token named {name!r} (`bluelight token list`)")
    click.echo(f"token {name} revoked")


@click.group()
def user() -> None:
    """The pages' users when the dashboard is not local: create one with a role (dispatcher, trainer), list, remove."""


@user.command("create")
@click.argument("name")
@click.option("--role", type=click.Choice(["dispatcher", "trainer"]), required=True)
@click.option("--password-stdin", is_flag=True, help="Read the password from standard input (one line).")
@_redis_url
def user_create(name: str, role: str, password_stdin: bool, url: str | None) -> None:
    """Create a user; the password is asked for twice (Redis keeps only a salted hash of it)."""
    from workers import users

    if password_stdin:
        password = sys.stdin.readline().rstrip("\r\n")
    else:
        password = click.prompt("password", hide_input=True, confirmation_prompt=True)
    users.create(_conn(url), name, role, password)
    click.echo(f"user {name} ({role}) created")


@user.command("list")
@_redis_url
def user_list(url: str | None) -> None:
    """Every user's name, role and creation time (never a password)."""
    from workers import users

    for u in users.users(_conn(url)):
        click.echo(f"{u.name}\t{u.role}\t{datetime.fromtimestamp(u.created):%Y-%m-%d %H:%M}")


@user.command("remove")
@click.argument("name")
@_redis_url
def user_remove(name: str, url: str | None) -> None:
    """Remove a user: signed out of every web process of that Redis from their next request."""
    from workers import users

    if not users.remove(_conn(url), name):
        raise click.ClickException(f"no user named {name!r} (`bluelight user list`)")
    click.echo(f"user {name} removed")
