"""The live API's tokens: named, with a scope, stored hashed in Redis, revocable at once in every web process.

A token is shown once, when it is created; Redis keeps only its SHA-256 digest. Every request looks its token up
(no process caches it), so a revocation holds for every web process of one Redis from the next request on. Scopes:

- ``ingest``: post calls and vehicle statuses (a CAD's feed);
- ``read``: read calls and their recommendations (a display, a report);
- ``admin``: everything. The bootstrap token (``BLUELIGHT_API_TOKEN``, or the one the app generates once per Redis
  and prints, keeping only its digest) is an admin token named ``bootstrap``.

Keys: ``bluelight:tokens`` (hash: name -> JSON of scope, digest, created, revoked) and ``bluelight:token-digests``
(hash: digest -> name).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import re
import secrets
import time
from dataclasses import dataclass
from typing import Any

from redis import Redis

from core.errors import BluelightError, ConfigError

__all__ = ["BOOTSTRAP", "SCOPES", "Token", "TokenExists", "create", "digest", "lookup", "revoke", "tokens"]

SCOPES = ("ingest", "read", "admin")
"""What a token may do (module docstring)."""
BOOTSTRAP = "bootstrap"
"""The name of the environment's (or the generated) token, an admin one."""
_TOKENS, _DIGESTS = "bluelight:tokens", "bluelight:token-digests"
_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,40}$")


class TokenExists(BluelightError, ValueError):
    """A token of that name exists already (revoked ones too: a name is never reused)."""


@dataclass(frozen=True)
class Token:
    """A token as stored: never the token itself."""

    name: str
    scope: str
    created: float
    revoked: bool = False


def digest(token: str) -> str:
    """The SHA-256 hex digest Redis keeps of a token."""
    return hashlib.sha256(token.encode()).hexdigest()


def create(conn: Redis, name: str, scope: str) -> str:
    """A new token named ``name`` with ``scope``; returned once, stored as its digest.

    Raises
    ------
    ConfigError
        For a name that is not 1-40 letters, digits, ``_ . -``, or a scope not in :data:`SCOPES`.
    TokenExists
        For a name already used.
    """
    if not _NAME.match(name) or name == BOOTSTRAP:
        msg = f"token name {name!r}: 1-40 letters, digits, _ . - (and not {BOOTSTRAP!r})"
        raise ConfigError(msg)
    if scope not in SCOPES:
        msg = f"token scope {scope!r}: one of {', '.join(SCOPES)}"
        raise ConfigError(msg)
    token = secrets.token_urlsafe(24)
    kept = digest(token)
    record = {"scope": scope, "digest": kept, "created": time.time(), "revoked": False}
    if not conn.hsetnx(_TOKENS, name, json.dumps(record)):
        msg = f"a token named {name!r} exists already; choose another name"
        raise TokenExists(msg)
    conn.hset(_DIGESTS, kept, name)
    return token


def _record(conn: Redis, name: str) -> dict[str, Any] | None:
    raw = conn.hget(_TOKENS, name)
    return None if raw is None else dict(json.loads(raw))


def tokens(conn: Redis) -> list[Token]:
    """Every token, revoked ones too, by name."""
    out = []
    for raw_name, raw in sorted(conn.hgetall(_TOKENS).items()):
        r = json.loads(raw)
        name = raw_name.decode() if isinstance(raw_name, bytes) else str(raw_name)
        out.append(Token(name, str(r["scope"]), float(r["created"]), bool(r["revoked"])))
    return out


def revoke(conn: Redis, name: str) -> bool:
    """Revoke ``name`` (whether it was live): it is refused from the next request on, in every process."""
    record = _record(conn, name)
    if record is None or record["revoked"]:
        return False
    conn.hset(_TOKENS, name, json.dumps({**record, "revoked": True}))
    return True


def lookup(conn: Redis, token: str, bootstrap_digest: str | None = None) -> Token | None:
    """The stored token ``token`` is, or the bootstrap admin token (given by its digest); None for an unknown one.

    Compared in constant time: digests with ``hmac.compare_digest``, the bootstrap one first; a stored one is found
    by its digest (which an attacker cannot steer), then its stored digest is compared again.
    """
    wanted = digest(token)
    if bootstrap_digest is not None and hmac.compare_digest(wanted, bootstrap_digest):
        return Token(BOOTSTRAP, "admin", 0.0)
    raw_name = conn.hget(_DIGESTS, wanted)
    if raw_name is None:
        return None
    name = raw_name.decode() if isinstance(raw_name, bytes) else str(raw_name)
    record = _record(conn, name)
    if record is None or not hmac.compare_digest(str(record["digest"]), wanted):
        return None
    return Token(name, str(record["scope"]), float(record["created"]), bool(record["revoked"]))
