"""Training classes in Redis: a trainer's short code, and each trainee's session kept under it.

Keys: ``bluelight:class:<code>`` (hash: trainee name -> the trainee's session as JSON, the latest one), with the
code's creation time under the field ``""`` so that an empty class exists, and the trainer's plan (day, area,
categories, number of calls, seed: :class:`core.live.training.ClassPlan`) under ``"~plan"``, a name no trainee can
have. Classes expire a week after their last
change. Sessions stay per browser tab (:mod:`core.live.training`); this is only the copy a trainer sees.
"""

from __future__ import annotations

import json
import re
import secrets
import time

from redis import Redis

from core.errors import BluelightError, DataError
from core.live import training

__all__ = [
    "CODE_ALPHABET",
    "check_code",
    "check_trainee",
    "new_class",
    "plan_of",
    "save_session",
    "sessions_of",
]

CODE_ALPHABET = "ABCDEFGHJKMNPQRSTUVWXYZ23456789"
"""Letters and digits that cannot be misread for one another (no I/1, O/0, L)."""
_CODE = re.compile(f"^[{CODE_ALPHABET}]{{6}}$")
_TRAINEE = re.compile(r"^[\w .'-]{1,40}$")
_PLAN = "~plan"
TTL_S = 7 * 24 * 3600
"""A class is forgotten a week after its last change, seconds."""


def _key(code: str) -> str:
    return f"bluelight:class:{code}"


def check_code(conn: Redis, code: object) -> str:
    """The code, upper-cased, if a class has it.

    Raises
    ------
    DataError
        For a code of the wrong form or one no trainer created.
    """
    found = (code or "").strip().upper() if isinstance(code, str) or code is None else ""
    if not _CODE.match(found):
        msg = f"class code {code!r}: six letters and digits, as the trainer gave it"
        raise DataError(msg)
    if not conn.exists(_key(found)):
        msg = f"no class {found} (it may have expired); ask the trainer for the code"
        raise DataError(msg)
    return found


def check_trainee(name: object) -> str:
    """A trainee's name as typed, trimmed (1-40 letters, digits, spaces, . ' -); anything but text is refused."""
    found = (name or "").strip() if isinstance(name, str) or name is None else ""
    if not _TRAINEE.match(found):
        msg = "your name: 1-40 letters, digits, spaces or . ' -"
        raise DataError(msg)
    return found


def new_class(conn: Redis, plan: training.ClassPlan | None = None) -> str:
    """A fresh class code (six characters of :data:`CODE_ALPHABET`; about 887 million of them).

    With the trainer's ``plan``, every trainee of the class answers the same calls in the same order.
    """
    for _ in range(20):
        code = "".join(secrets.choice(CODE_ALPHABET) for _ in range(6))
        if conn.hsetnx(_key(code), "", str(time.time())):
            if plan is not None:
                conn.hset(_key(code), _PLAN, json.dumps(plan))
            conn.expire(_key(code), TTL_S)
            return code
    msg = "could not find a free class code; try again"
    raise BluelightError(msg)


def save_session(conn: Redis, code: str, trainee: str, session: training.Session) -> None:
    """Keep a trainee's latest session under a class (the code checked by :func:`check_code`)."""
    pipe = conn.pipeline(transaction=True)
    pipe.hset(_key(code), trainee, json.dumps(session))
    pipe.expire(_key(code), TTL_S)
    pipe.execute()


def plan_of(conn: Redis, code: str) -> training.ClassPlan | None:
    """The class's plan (a class made without one, or one whose stored plan no longer parses: None)."""
    raw = conn.hget(_key(code), _PLAN)
    if raw is None:
        return None
    try:
        return training.parse_plan(json.loads(raw))
    except (ValueError, DataError):
        return None


def sessions_of(conn: Redis, code: str) -> dict[str, training.Session]:
    """Each trainee's latest session in a class (a stored one that no longer parses is left out)."""
    out: dict[str, training.Session] = {}
    for raw_name, raw in conn.hgetall(_key(code)).items():
        name = raw_name.decode() if isinstance(raw_name, bytes) else str(raw_name)
        if not name or name == _PLAN:
            continue
        try:
            out[name] = training.parse_session(json.loads(raw))
        except (ValueError, DataError):
            continue
    return out
