"""What was learnt by reading a data set folder whole, kept until one of its files changes.

A worker that evaluates one span of a year (:mod:`core.study.span`) must still name the data set by the
fingerprint of all of it, and know how wide a margin its span needs: both come from reading everything. Whoever
reads the folder whole (the command that submits the run, or the first worker on a machine) stamps it; a worker
on the same machine then reads the stamp instead of the year. A stamp holds each file's size and modification time
(in nanoseconds) as they were before the read: a file written since, or added or removed, voids it (as ``make``
trusts a file's time). Stamps are kept in ``BLUELIGHT_STAMPS`` (``off``: nowhere), by default the user's cache folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path
from typing import Any

from core.io.folders import user_folder

__all__ = ["folder_state", "read_stamp", "stamps_folder", "write_stamp"]


def stamps_folder() -> Path | None:
    """Where stamps are kept: ``BLUELIGHT_STAMPS`` (``off``: nowhere), or by default the user's cache folder's."""
    return user_folder("BLUELIGHT_STAMPS", "stamps")


def folder_state(folder: Path) -> dict[str, list[int]]:
    """Each file of ``folder`` (by name) with its size and modification time, nanoseconds."""
    stats = {p.name: p.stat() for p in sorted(folder.iterdir()) if p.is_file()}
    return {name: [st.st_size, st.st_mtime_ns] for name, st in stats.items()}


def _path(folder: Path) -> Path | None:
    where = stamps_folder()
    if where is None:
        return None
    name = hashlib.sha1(str(folder.resolve()).encode()).hexdigest()[:16]
    return where / f"{name}.json"


def read_stamp(folder: Path) -> dict[str, Any] | None:
    """What was stamped on ``folder``, if none of its files changed since (else None)."""
    path = _path(folder)
    if path is None or not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("state") != folder_state(folder):
        return None
    facts = doc.get("facts")
    return facts if isinstance(facts, dict) else None


def write_stamp(folder: Path, state: dict[str, list[int]], facts: dict[str, Any]) -> bool:
    """Stamp ``facts`` on ``folder`` as it was in ``state`` (taken before it was read).

    False where it has changed since, stamps are kept nowhere, or they cannot be written there (a read-only cache
    costs a whole read next time, never a failure). Written whole or not at all.
    """
    path = _path(folder)
    if path is None or folder_state(folder) != state:
        return False
    partial = path.with_suffix(f".{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial.write_text(json.dumps({"folder": str(folder.resolve()), "state": state, "facts": facts}))
        partial.replace(path)
    except OSError:
        with contextlib.suppress(OSError):
            partial.unlink(missing_ok=True)
        return False
    return True
