"""Reading and writing observed-journeys files (format: :mod:`core.routing.journeys`).

Every problem of a file is reported at once, one line each with the file, the row and the field, and nothing is
returned unless the whole file is valid.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.errors import DataError
from core.io.dataset import parse_table, read_raw
from core.io.geography import load_geography
from core.records.geography import Geography
from core.records.validation import ProblemLog, check_unique
from core.routing.journeys import INCLUDES, JOURNEY_COLUMNS, MAX_OBSERVED_S, ObservedJourneys

__all__ = ["check_journeys", "read_journeys", "write_journeys"]

_TABLE = "journeys"


def _outside_message(points: npt.NDArray[np.float64], row: int) -> str:
    return f"({points[row, 0]:.6f}, {points[row, 1]:.6f}) is outside London"


def check_journeys(log: ProblemLog, frame: pd.DataFrame, geo: Geography) -> None:
    """Log duplicate ids, durations out of range, unknown ``includes`` values and points outside London."""

    def flag(field: str, mask: pd.Series | np.ndarray, message: Callable[[int], str]) -> None:
        rows = np.flatnonzero(np.asarray(mask, dtype=bool))
        log.add(_TABLE, field, rows, [message(int(r)) for r in rows])

    check_unique(log, _TABLE, frame, "journey_id")
    obs, includes = frame["observed_s"], frame["includes"]
    flag(
        "observed_s",
        obs.notna() & ~((obs > 0) & (obs <= MAX_OBSERVED_S)),
        lambda r: f"{obs.iloc[r]:g} is not in (0, {MAX_OBSERVED_S:g}] seconds",
    )
    flag(
        "includes",
        includes.notna() & ~includes.isin(INCLUDES),
        lambda r: f"{includes.iloc[r]!r} is not {' or '.join(INCLUDES)}",
    )
    for end in ("origin", "dest"):
        lat, lon = frame[f"{end}_lat"].to_numpy(float), frame[f"{end}_lon"].to_numpy(float)
        outside = np.zeros(len(frame), dtype=bool)
        known = np.isfinite(lat) & np.isfinite(lon)
        outside[known] = geo.ccg_index(lat[known], lon[known]) < 0
        flag(end, outside, partial(_outside_message, np.column_stack([lat, lon])))


def read_journeys(
    path: Path, *, geography: Geography | None = None, description: str = ""
) -> ObservedJourneys:
    """Read and validate an observed-journeys CSV (optionally gzipped) or Parquet file.

    Raises
    ------
    DataError
        Listing every problem (file, row, field): missing columns, empty or duplicate ids, unparseable times or
        numbers, durations that are not positive or exceed 2 hours, unknown ``includes``, points outside London.
    """
    if not path.is_file():
        msg = f"{path}: file not found"
        raise DataError(msg)
    log = ProblemLog({_TABLE: path.name})
    raw = read_raw(path)
    frame = parse_table(log, _TABLE, raw, JOURNEY_COLUMNS)
    if any(p.row is None for p in log.problems):  # a missing column: the row checks cannot run
        log.raise_if_any(str(path))
    if frame.empty:
        log.file_problem(_TABLE, "has a header but no journeys")
    includes = frame["includes"].astype("string").str.lower()
    frame["includes"] = includes.astype(object).where(includes.notna(), None)
    check_journeys(log, frame, geography or load_geography())
    log.raise_if_any(str(path))
    frame["includes"] = frame["includes"].fillna("travel")
    frame["journey_id"] = frame["journey_id"].astype(str)
    return ObservedJourneys(frame, source=path.name, description=description)


def write_journeys(journeys: ObservedJourneys, path: Path) -> None:
    """Write journeys in the file format (lat/lon, times in UTC ISO 8601), CSV or, for ``.parquet``, Parquet.

    Numbers are written in full, so that reading the file back gives the same journeys (and fingerprint).
    """
    out = journeys.table.copy()
    out["depart_time"] = out["depart_time"].dt.strftime("%Y-%m-%dT%H:%M:%SZ")
    if path.suffix == ".parquet":
        out.to_parquet(path, index=False)
    else:
        out.to_csv(path, index=False)
