"""Reading point tables (``id,lat,lon`` and an optional ``time``): the inputs of ``bluelight eta``."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.coords import to_wgs84
from core.errors import DataError
from core.io._tables import numeric_column, read_table, require_columns, where

__all__ = ["PointTable", "parse_time", "read_points"]


@dataclass(frozen=True)
class PointTable:
    """Points read from ``path``: ids as written, WGS84 degrees, and departure times where a ``time`` column was."""

    path: Path
    ids: list[str]
    lat: npt.NDArray[np.float64]
    lon: npt.NDArray[np.float64]
    times: list[datetime | None] | None
    """Per point; a blank ``time`` cell is None (the caller's default departure applies)."""

    def where(self, index: int, field: str) -> str:
        """Where point ``index`` came from, for error messages."""
        return where(self.path, index, field)


def parse_time(text: str) -> datetime:
    """An ISO 8601 date-time (``2016-01-04T08:30``, optionally with an offset or ``Z``).

    Naive values mean London local time (see :func:`core.clock.hour_of_week`).
    """
    return datetime.fromisoformat(text.strip())


def read_points(path: Path) -> PointTable:
    """Read ``id,lat,lon[,time]`` rows; every problem names the file, the row and the field.

    Instead of ``lat,lon`` a file may give ``easting,northing`` (British National Grid, EPSG:27700 metres, as
    ambulance services often export locations).

    Raises
    ------
    DataError
        Missing columns, an empty or duplicated id, a non-numeric or out-of-range coordinate, an unparseable time,
        or a file without rows.
    """
    df = read_table(path)
    require_columns(df, path, ["id"] if {"easting", "northing"} <= set(df.columns) else ["id", "lat", "lon"])
    if df.empty:
        msg = f"{path.name}: has a header but no rows"
        raise DataError(msg)
    ids = [str(x).strip() for x in df["id"]]
    seen: dict[str, int] = {}
    for i, pid in enumerate(ids):
        if not pid:
            msg = f"{where(path, i, 'id')}: is empty"
            raise DataError(msg)
        if pid in seen:
            msg = f"{where(path, i, 'id')}: {pid!r} already appears in row {seen[pid] + 1}"
            raise DataError(msg)
        seen[pid] = i
    if "lat" not in df.columns:
        lat, lon = to_wgs84(numeric_column(df, path, "easting"), numeric_column(df, path, "northing"))
        return PointTable(path=path, ids=ids, lat=lat, lon=lon, times=_times(df, path))
    lat = numeric_column(df, path, "lat")
    lon = numeric_column(df, path, "lon")
    for name, values, bound in (("lat", lat, 90.0), ("lon", lon, 180.0)):
        bad = np.flatnonzero(np.abs(values) > bound)
        if bad.size:
            i = int(bad[0])
            msg = f"{where(path, i, name)}: {df[name].iloc[i]!r} is outside -{bound:g}..{bound:g} degrees"
            raise DataError(msg)
    return PointTable(path=path, ids=ids, lat=lat, lon=lon, times=_times(df, path))


def _times(df: pd.DataFrame, path: Path) -> list[datetime | None] | None:
    if "time" not in df.columns:
        return None
    times: list[datetime | None] = []
    for i, text in enumerate(df["time"]):
        if not str(text).strip():
            times.append(None)  # blank: the run's --at
            continue
        try:
            times.append(parse_time(str(text)))
        except ValueError as err:
            msg = f"{where(path, i, 'time')}: {text!r} is not an ISO date-time such as 2016-01-04T08:30"
            raise DataError(msg) from err
    return times
