"""Move-up: where idle ambulances wait, decided again after every dispatch and clear.

A dispatch takes an ambulance out of its neighbourhood; move-up sends another idle one towards the gap. The
fleet simulation (:func:`core.simulation.events.simulate`, ``relocation=``) does the driving; this module decides:

- ``home`` (the default, today's behaviour): an ambulance that clears drives back to its own station and waits.
- ``none``: it waits where it cleared (a scene, a hospital): the do-nothing baseline.
- ``auction``: as ``home``, and at most every :attr:`RelocationRules.every_s` simulated seconds after a dispatch
  or a clear, idle ambulances bid to move to a *post* where coverage has dropped. A move's value is the Category A
  demand (calls per hour, :mod:`core.dispatch.coverage`) that it newly covers within 8 minutes, less what it leaves
  uncovered where it waits now, times :attr:`RelocationRules.value_s` seconds per call-per-hour; its cost is the
  civilian drive to the post plus ``RelocationRules.move_penalty_s``. The pair with the highest value less
  cost moves if that is positive, for up to :attr:`RelocationRules.rounds` rounds (a sequential single-item
  auction over posts). No ambulance moves more than ``RelocationRules.max_moves_per_hour`` times in an hour.
- ``compliance``: the published baseline, a compliance table (as control rooms keep on paper): for ``n`` idle
  ambulances, the first ``n`` posts of a nested greedy maximal-coverage ranking of the hour's demand should be
  manned; idle ambulances are assigned to those posts by the least total straight-line distance
  (:func:`scipy.optimize.linear_sum_assignment`) and those whose post changed drive there, under the same cap.

Posts are the fleet's ambulance stations and the type-1 hospitals (where crews often stand by), or a CSV file of
``post_id,lat,lon`` (:func:`read_posts`). Busy vehicles are never moved. The value of 300 s per call-per-hour
(an hour's cover for a call an hour that would otherwise wait about five minutes longer) and the 120 s penalty
are assumptions, like the balanced bid weights', and are stated wherever results are.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from core.arrays import FloatArray, IntArray
from core.coords import METRES_PER_DEGREE
from core.dispatch.coverage import CoverageSnapshot
from core.errors import ConfigError, DataError
from core.records.geography import Geography

__all__ = [
    "RELOCATIONS",
    "Posts",
    "RelocationRules",
    "compliance_ranking",
    "compliance_targets",
    "move_values",
    "read_posts",
]


RELOCATIONS = ("none", "home", "auction", "compliance")
"""The relocation policies (module docstring)."""


@dataclass(frozen=True)
class Posts:
    """Where idle ambulances may be sent to wait."""

    post_id: list[str]
    lat: FloatArray
    lon: FloatArray

    def __len__(self) -> int:
        return len(self.post_id)


@dataclass(frozen=True)
class RelocationRules:
    """A relocation policy and its parameters (module docstring)."""

    mode: str = "home"
    posts: Posts | None = None
    """Where ``auction`` and ``compliance`` may send ambulances; None: the fleet's stations and the hospitals."""
    value_s: float = 300.0
    """Seconds of bid per call-per-hour of Category A demand newly covered."""
    move_penalty_s: float = 120.0
    max_moves_per_hour: int = 2
    every_s: float = 60.0
    """At most one relocation decision per this many simulated seconds (after a dispatch or a clear)."""
    rounds: int = 3
    """Moves per decision at most (``auction``)."""
    candidates: int = 8
    """Nearest eligible ambulances routed to a post (``auction``)."""

    def __post_init__(self) -> None:
        if self.mode not in RELOCATIONS:
            msg = f"unknown relocation {self.mode!r} (relocations: {', '.join(RELOCATIONS)})"
            raise ConfigError(msg)
        if self.posts is not None and len(self.posts) == 0:
            msg = "relocation posts: none given"
            raise ConfigError(msg)
        if not (self.value_s >= 0 and self.move_penalty_s >= 0 and self.every_s > 0):
            msg = (
                "relocation value, move penalty and decision interval must be non-negative (the interval > 0)"
            )
            raise ConfigError(msg)
        if self.max_moves_per_hour < 1 or self.rounds < 1 or self.candidates < 1:
            msg = "relocation moves per hour, rounds and candidates must be at least 1"
            raise ConfigError(msg)

    @property
    def moves(self) -> bool:
        """Whether this policy ever sends an idle ambulance anywhere but home."""
        return self.mode in ("auction", "compliance")


def read_posts(path: Path, geography: Geography) -> Posts:
    """Posts from a CSV file with columns ``post_id``, ``lat``, ``lon`` (WGS84 degrees, inside London).

    Raises
    ------
    DataError
        Naming the file, the row (the header is row 1) and the field: a file that is not UTF-8 CSV, a missing
        column, an empty or repeated id, a coordinate that is not a number or lies outside London, no posts.
    """
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        msg = f"{path}: cannot read posts ({type(err).__name__}: {err})"
        raise DataError(msg) from err
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as err:
        msg = f"{path}: not a CSV file ({err})"
        raise DataError(msg) from err
    if not rows:
        msg = f"{path}: empty; posts need a header post_id,lat,lon and one row per post"
        raise DataError(msg)
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ("post_id", "lat", "lon") if c not in header]
    if missing:
        msg = f"{path}, row 1: missing column(s) {', '.join(missing)} (posts need post_id,lat,lon)"
        raise DataError(msg)
    col = {c: header.index(c) for c in ("post_id", "lat", "lon")}
    ids: list[str] = []
    lat: list[float] = []
    lon: list[float] = []
    for n, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        cells = {c: (row[i].strip() if i < len(row) else "") for c, i in col.items()}
        if not cells["post_id"]:
            msg = f"{path}, row {n}, field 'post_id': empty"
            raise DataError(msg)
        if cells["post_id"] in ids:
            msg = f"{path}, row {n}, field 'post_id': {cells['post_id']!r} repeats an earlier post"
            raise DataError(msg)
        point = []
        for field in ("lat", "lon"):
            try:
                value = float(cells[field])
            except ValueError:
                value = float("nan")
            if not np.isfinite(value):
                msg = f"{path}, row {n}, field {field!r}: {cells[field]!r} is not a number of degrees"
                raise DataError(msg)
            point.append(value)
        if geography.ccg_index([point[0]], [point[1]])[0] < 0:
            msg = f"{path}, row {n}, fields 'lat', 'lon': ({point[0]}, {point[1]}) is outside London"
            raise DataError(msg)
        ids.append(cells["post_id"])
        lat.append(point[0])
        lon.append(point[1])
    if not ids:
        msg = f"{path}: no posts (a header and no rows)"
        raise DataError(msg)
    return Posts(ids, np.array(lat), np.array(lon))


def move_values(snap: CoverageSnapshot, waiting_cells: IntArray, post_cells: IntArray) -> FloatArray:
    """Calls per hour each idle ambulance would newly cover by moving to each post: shape (ambulances, posts).

    ``waiting_cells`` are the grid cells where the idle ambulances wait (or are heading to wait). Moving ``i`` to
    ``p`` covers what ``p`` reaches and nobody covers now, and uncovers what ``i`` alone covers now and ``p``
    does not reach.
    """
    covers = snap.covers
    here = covers[np.maximum(waiting_cells, 0)] & (waiting_cells >= 0)[:, None]
    there = covers[np.maximum(post_cells, 0)] & (post_cells >= 0)[:, None]
    count = here.sum(axis=0)
    rate = snap.rate
    gain = there.astype(float) @ (rate * (count == 0))
    alone = here & (count == 1)[None, :]
    loss = alone.astype(float) @ rate
    kept = (alone * rate[None, :]) @ there.T.astype(float)
    return np.asarray(gain[None, :] - loss[:, None] + kept, dtype=float)


def compliance_ranking(snap: CoverageSnapshot, post_cells: IntArray) -> IntArray:
    """Posts in nested greedy maximal-coverage order: each covers the most demand the ones before left uncovered.

    Once everything reachable is covered the rest follow by the demand they reach (a second ambulance nearby).
    """
    there = snap.covers[np.maximum(post_cells, 0)] & (post_cells >= 0)[:, None]
    left = snap.rate.copy()
    order: list[int] = []
    free = np.ones(len(post_cells), dtype=bool)
    total = there.astype(float) @ snap.rate
    for _ in range(len(post_cells)):
        gain = there.astype(float) @ left
        score = np.where(free, np.where(gain > 0, gain + total.max() + 1.0, total), -np.inf)
        p = int(np.argmax(score))
        order.append(p)
        free[p] = False
        left = np.where(there[p], 0.0, left)
    return np.asarray(order, dtype=np.int64)


def compliance_targets(
    ranking: IntArray, post_lat: FloatArray, post_lon: FloatArray, lat: FloatArray, lon: FloatArray
) -> IntArray:
    """The post each idle ambulance (at ``lat``, ``lon``) should man: the table's first posts, least distance.

    Returns a post index per ambulance, -1 for ambulances beyond the table's length (more than there are posts).
    """
    wanted = ranking[: len(lat)]
    dy = (post_lat[wanted][None, :] - lat[:, None]) * METRES_PER_DEGREE
    dx = (post_lon[wanted][None, :] - lon[:, None]) * METRES_PER_DEGREE * np.cos(np.radians(51.5))
    rows, cols = linear_sum_assignment(np.hypot(dx, dy))
    out = np.full(len(lat), -1, dtype=np.int64)
    out[rows] = wanted[cols]
    return out
