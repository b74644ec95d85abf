"""The dashboard's users when it is not local: a name, a role and a password hash, kept in Redis.

Roles (:data:`ROLES`):

- ``dispatcher``: the replay, the experiments, live mode, and their own training;
- ``trainer``: all of that, and the trainer's page, which shows a class's answers and exports them.

Redis keeps a salted scrypt hash of each password (Werkzeug's :func:`~werkzeug.security.generate_password_hash`),
never the password. Every request looks its user up, so a user removed is signed out of every web process at once.

Key: ``bluelight:users`` (hash: name -> JSON of role, hash, created).
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass

from redis import Redis
from werkzeug.security import check_password_hash, generate_password_hash

from core.errors import BluelightError, ConfigError

__all__ = ["MIN_PASSWORD", "ROLES", "User", "UserExists", "check", "create", "find", "remove", "users"]

ROLES = ("dispatcher", "trainer")
"""What a signed-in user may see (module docstring)."""
MIN_PASSWORD = 10
"""Fewest characters a password may have."""
_USERS = "bluelight:users"
_NAME = re.compile(r"^[\w.'-]{1,40}$")
_NOBODY = generate_password_hash("no such user")
"""Checked against for an unknown name, so that the answer takes as long as for a known one."""


class UserExists(BluelightError, ValueError):
    """A user of that name exists already."""


@dataclass(frozen=True)
class User:
    """A user as stored, without the password hash."""

    name: str
    role: str
    created: float


def _name(raw: bytes | str) -> str:
    return raw.decode() if isinstance(raw, bytes) else str(raw)


def create(conn: Redis, name: str, role: str, password: str) -> User:
    """Add the user ``name`` with ``role``; Redis keeps a hash of ``password``.

    Raises
    ------
    ConfigError
        For a name that is not 1-40 letters, digits, ``_ . ' -``, a role not in :data:`ROLES`, or a password
        shorter than :data:`MIN_PASSWORD`.
    UserExists
        For a name already used.
    """
    if not _NAME.match(name):
        msg = f"user name {name!r}: 1-40 letters, digits, _ . ' -"
        raise ConfigError(msg)
    if role not in ROLES:
        msg = f"role {role!r}: one of {', '.join(ROLES)}"
        raise ConfigError(msg)
    if len(password) < MIN_PASSWORD:
        msg = f"the password has {len(password)} characters; at least {MIN_PASSWORD} are needed"
        raise ConfigError(msg)
    user = User(name, role, time.time())
    record = {"role": role, "hash": generate_password_hash(password), "created": user.created}
    if not conn.hsetnx(_USERS, name, json.dumps(record)):
        msg = f"a user named {name!r} exists already (`bluelight user remove {name}` first)"
        raise UserExists(msg)
    return user


def find(conn: Redis, name: str) -> User | None:
    """The user ``name``, or None (removed, or never created)."""
    raw = conn.hget(_USERS, name)
    if raw is None:
        return None
    r = json.loads(raw)
    return User(name, str(r["role"]), float(r["created"]))


def check(conn: Redis, name: str, password: str) -> User | None:
    """The user whose name and password these are, else None; as slow for an unknown name as for a known one."""
    raw = conn.hget(_USERS, name) if _NAME.match(name) else None
    stored = json.loads(raw)["hash"] if raw is not None else _NOBODY
    if not check_password_hash(stored, password) or raw is None:
        return None
    return find(conn, name)


def users(conn: Redis) -> list[User]:
    """Every user, by name."""
    out = []
    for raw_name, raw in sorted(conn.hgetall(_USERS).items()):
        r = json.loads(raw)
        out.append(User(_name(raw_name), str(r["role"]), float(r["created"])))
    return out


def remove(conn: Redis, name: str) -> bool:
    """Remove ``name``: signed out everywhere from its next request on. False if there was no such user."""
    return bool(conn.hdel(_USERS, name))
