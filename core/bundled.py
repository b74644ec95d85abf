"""Where the data bundled with the package lives (``core/data/``, with its attributions in the docs).

One helper, so that no module builds the path itself and a moved module cannot lose its data.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["bundled_path"]


def bundled_path(*parts: str) -> Path:
    """The path of a file or folder under ``core/data/``.

    >>> bundled_path("profiles", "civilian.json").name
    'civilian.json'
    """
    place = resources.files("core") / "data"
    for part in parts:
        place = place / part
    return Path(str(place))
