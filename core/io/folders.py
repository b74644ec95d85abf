"""Where Bluelight keeps what it may reuse (kept worlds, stamps, the embedded Redis's state): one rule for all."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

__all__ = ["user_folder"]


def user_folder(
    variable: str, name: str, *, kind: Literal["cache", "data"] = "cache", chosen: str | None = None
) -> Path | None:
    """``chosen``, else the environment variable ``variable``, else ``name`` in the user's cache (or data) folder.

    ``off``, ``none`` or an empty value means nowhere: None. platformdirs is imported only when the default is
    needed, so a command that is told where pays nothing for it.
    """
    value = chosen or os.environ.get(variable)
    if value is not None:
        return None if value.lower() in ("off", "none", "") else Path(value).expanduser()
    from platformdirs import user_cache_path, user_data_path

    return (user_cache_path if kind == "cache" else user_data_path)("bluelight") / name
