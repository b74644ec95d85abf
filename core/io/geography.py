"""Reading the bundled geography (CCG raster and outlines) and the hospitals and stations lists."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from core.bundled import bundled_path
from core.records.geography import Geography

__all__ = ["ccg_outlines", "load_geography"]


def _data(name: str) -> Path:
    return bundled_path(name)


@lru_cache(maxsize=1)
def load_geography() -> Geography:
    """London's 2016 CCGs (raster built by ``scripts/build_geography.py``); cached, it never changes."""
    with np.load(_data("london_ccgs_2016.npz"), allow_pickle=False) as z:
        return Geography(
            ccg_codes=tuple(str(c) for c in z["codes"]),
            ccg_names=tuple(str(n) for n in z["names"]),
            raster=z["raster"],
            origin_m=(float(z["origin_m"][0]), float(z["origin_m"][1])),
            cell_m=float(z["cell_m"]),
        )


def thames_outline() -> dict[str, Any]:
    """The tidal Thames as a GeoJSON polygon (WGS84), traced from the borough boundaries (scripts/build_thames.py)."""
    doc = json.loads(_data("london_thames.geojson").read_text())
    geometry: dict[str, Any] = doc["features"][0]["geometry"]
    return geometry


def ccg_outlines() -> dict[str, Any]:
    """The CCG outlines as GeoJSON (WGS84, simplified to 10 m), with ``ccg``, ``name`` and ``sector`` properties."""
    doc: dict[str, Any] = json.loads(_data("london_ccgs_2016.geojson").read_text())
    return doc
