"""Observed journeys: real vehicle journeys with a known origin, destination, departure and duration.

They are what a routing engine is measured and calibrated against (:mod:`core.routing.accuracy`,
:mod:`core.routing.fit`), so that its accuracy rests on the world, not on numbers our own simulation produced.
A service brings its own AVL/CAD export as a CSV file (:func:`core.io.journeys.read_journeys`); London Fire
Brigade incident records convert to one (:func:`core.io.lfb.read_lfb_records`).

File format, one row per journey (:data:`JOURNEY_COLUMNS`):

- ``journey_id``: unique;
- ``origin_lat, origin_lon`` (WGS84) or ``origin_easting, origin_northing`` (British National Grid metres);
- ``dest_lat, dest_lon`` or ``dest_easting, dest_northing``;
- ``depart_time``: ISO 8601; without an offset it is London local time;
- ``observed_s``: the recorded duration in seconds, more than 0 and at most 2 hours;
- ``includes`` (optional, default ``travel``): ``travel`` when the duration is driving only, ``attendance`` when
  it runs from the call to arrival (call handling + turnout + travel), as fire and ambulance services report it.

Canonical in-memory form: the columns above with ``origin_lat/lon`` and ``dest_lat/lon`` in degrees,
``depart_time`` tz-aware UTC, ``observed_s`` float, ``includes`` one of :data:`INCLUDES`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.clock import LONDON_TZ
from core.errors import DataError
from core.records.incidents import Column, epoch_ns

__all__ = ["INCLUDES", "JOURNEY_COLUMNS", "MAX_OBSERVED_S", "ObservedJourneys", "date_block_folds"]

INCLUDES: tuple[str, ...] = ("travel", "attendance")
"""What an observed duration holds: driving only, or call handling + turnout + driving."""

MAX_OBSERVED_S = 7200.0
"""Longer durations (2 hours) are not blue-light journeys across London but recording errors."""

JOURNEY_COLUMNS: tuple[Column, ...] = (
    Column("journey_id", "id", True, "unique id of the journey"),
    Column("origin", "location", True, "where the vehicle started (station, or its AVL position)"),
    Column("dest", "location", True, "where it arrived (the incident)"),
    Column("depart_time", "time", True, "when the journey (or, for attendance, the call) began"),
    Column("observed_s", "number", True, "recorded duration in seconds, 0 < observed_s <= 7200"),
    Column(
        "includes",
        "text",
        False,
        "travel (default) or attendance (call handling + turnout + travel)",
        optional=True,
    ),
)
"""The columns of an observed-journeys file (module docstring)."""


@dataclass(frozen=True)
class ObservedJourneys:
    """Validated observed journeys (canonical form in the module docstring) and where they came from."""

    table: pd.DataFrame
    source: str
    """The file (or records) they were read from, for reports."""
    description: str = ""
    """What the journeys are, e.g. "London Fire Brigade first pumps, 2009 (REAL DATA)"."""

    def __len__(self) -> int:
        return len(self.table)

    @property
    def is_attendance(self) -> npt.NDArray[np.bool_]:
        """Whether each duration includes call handling and turnout (so a fixed delay applies to it)."""
        return np.asarray(self.table["includes"].to_numpy() == "attendance")

    @property
    def observed_s(self) -> npt.NDArray[np.float64]:
        """The recorded durations, seconds."""
        return np.asarray(self.table["observed_s"].to_numpy(dtype=float))

    @property
    def fingerprint(self) -> str:
        """A hash of the journeys' contents (ids, points, times, durations).

        It tells whether a profile was fitted on exactly these journeys (then scoring it on them is in-sample).
        """
        t = self.table
        cols = [
            t["journey_id"].astype(str),
            pd.Series(epoch_ns(t["depart_time"])).astype(str),
            *(t[c].astype(float).astype(str) for c in ("origin_lat", "origin_lon", "dest_lat", "dest_lon")),
            t["observed_s"].astype(str),
            t["includes"].astype(str),
        ]
        text = "\n".join(map(",".join, zip(*cols, strict=True)))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def subset(self, rows: npt.NDArray[np.int64] | npt.NDArray[np.bool_]) -> ObservedJourneys:
        """The journeys at ``rows`` (positions or a mask), renumbered from 0."""
        return ObservedJourneys(self.table.iloc[rows].reset_index(drop=True), self.source, self.description)


def date_block_folds(depart_time: pd.Series, k: int) -> npt.NDArray[np.int64]:
    """The fold (0 … k-1) of each journey: k blocks of consecutive London dates with about equal journey counts.

    Every journey of a date is in the same fold, so no fold is scored by a model that saw its days (journeys of
    one day share weather, events and road works). Blocks, not random rows, as in scikit-learn's time-series
    splits.

    >>> t = pd.Series(pd.to_datetime(["2009-01-01", "2009-01-01", "2009-01-02", "2009-01-03"], utc=True))
    >>> date_block_folds(t, 2).tolist()
    [0, 0, 1, 1]

    Raises
    ------
    DataError
        If there are fewer distinct dates than folds.
    """
    day = depart_time.dt.tz_convert(LONDON_TZ).dt.date
    days, counts = np.unique(day.to_numpy(), return_counts=True)
    if k < 2 or len(days) < k:
        msg = f"{k} folds need at least {max(k, 2)} distinct dates; the journeys have {len(days)}"
        raise DataError(msg)
    share_before = (np.cumsum(counts) - counts) / counts.sum()
    block, current = np.empty(len(days), dtype=np.int64), 0
    for i, share in enumerate(share_before):  # steps of at most one, so that every fold gets a date
        wanted = max(int(share * k), k - (len(days) - i))
        current = min(max(current, wanted), current + 1) if i else 0
        block[i] = current
    fold_of_day = dict(zip(days, block, strict=True))
    return np.asarray(day.map(fold_of_day).to_numpy(), dtype=np.int64)
