"""Checking a data set: every problem, with the file, the row and the field, before anything is used.

Checks run on canonical frames (:mod:`core.records.incidents`) whose row order is the file's, so a row position is a row
of the file. Parsing problems (a value that is not a time, say) are logged by the reader into the same
:class:`ProblemLog`; the checks here skip values that could not be parsed (they are reported already).

Checked: duplicate ids; references to incidents, vehicles, stations and hospitals that do not exist; a response's
vehicle type against its vehicle; times out of order (dispatch before the call, arrival before dispatch, clear
before arrival or dispatch); locations outside London; a conveyance without a hospital; a vehicle in two jobs at
once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.errors import DataError
from core.records.geography import Geography
from core.records.incidents import OPTIONAL_TABLES, TABLES, epoch_ns, first_row_of

__all__ = ["MAX_PER_CHECK", "Problem", "ProblemLog", "check_dataset", "check_unique"]

MAX_PER_CHECK = 200
"""Rows listed per check and field; beyond this a problem is counted, not listed."""


@dataclass(frozen=True)
class Problem:
    """One problem: ``file`` (as named on disk), 0-based ``row`` position or None, ``field`` or None."""

    file: str
    row: int | None
    field: str | None
    message: str

    def __str__(self) -> str:
        where = self.file
        if self.row is not None:
            where += f" row {self.row + 1}" + (f" (line {self.row + 2})" if ".csv" in self.file else "")
        if self.field is not None:
            where += f", field '{self.field}'"
        return f"{where}: {self.message}"


class ProblemLog:
    """Collects problems; :meth:`raise_if_any` turns them into one :class:`~core.errors.DataError`."""

    def __init__(self, files: dict[str, str] | None = None, *, show: int = 50) -> None:
        self.files = files or {}
        """Table name -> file name on disk, for messages."""
        self.show = show
        """Problems listed by :meth:`raise_if_any` (and at least :data:`MAX_PER_CHECK` kept per check)."""
        self.problems: list[Problem] = []
        self.unlisted = 0

    def file(self, table: str) -> str:
        """The file name of a table."""
        return self.files.get(table, f"{table}.csv")

    def add(self, table: str, field: str | None, rows: npt.ArrayLike, messages: str | list[str]) -> None:
        """Log the rows at positions ``rows`` (one message for all, or one each)."""
        rows_a = np.asarray(rows, dtype=np.int64).ravel()
        if rows_a.size == 0:
            return
        texts = [messages] * len(rows_a) if isinstance(messages, str) else messages
        shown = min(len(rows_a), max(MAX_PER_CHECK, self.show))
        name = self.file(table)
        self.problems.extend(
            Problem(name, int(r), field, m) for r, m in zip(rows_a[:shown], texts[:shown], strict=True)
        )
        if len(rows_a) > shown:
            rest = len(rows_a) - shown
            self.unlisted += rest
            self.problems.append(
                Problem(name, None, field, f"... and {rest:,} more rows with the same problem")
            )

    def file_problem(self, table: str, message: str) -> None:
        """A problem with a whole file (missing, unreadable, missing columns)."""
        self.problems.append(Problem(self.file(table), None, None, message))

    @property
    def count(self) -> int:
        """Problems found, listed or not."""
        return len([p for p in self.problems if not p.message.startswith("... and ")]) + self.unlisted

    def raise_if_any(self, what: str) -> None:
        """Raise one DataError listing up to ``show`` problems, if there are any."""
        if not self.problems:
            return
        lines = [str(p) for p in self.problems[: self.show]]
        more = len(self.problems) - self.show
        tail = [f"({more:,} more lines; `bluelight validate --max-problems N` lists N)"] if more > 0 else []
        msg = f"{what}: {self.count:,} problem(s), nothing was loaded\n" + "\n".join(lines + tail)
        raise DataError(msg)


def _ids(frame: pd.DataFrame, column: str) -> pd.Series:
    return frame[column].astype(object)


def check_unique(log: ProblemLog, table: str, frame: pd.DataFrame, column: str) -> None:
    """Log every row whose ``column`` value already appeared in an earlier row."""
    ids = _ids(frame, column)
    again = ids.duplicated(keep="first").to_numpy()
    rows = np.flatnonzero(again)
    rows = rows[ids.iloc[rows].notna().to_numpy()]  # a missing id is no repeat (tested on the repeats only)
    if len(rows):
        first = ids[~again].reset_index().set_index(column)["index"]
        log.add(
            table,
            column,
            rows,
            [f"{ids.iloc[r]!r} already appears in row {first[ids.iloc[r]] + 1}" for r in rows],
        )


def _referred_rows(tables: dict[str, pd.DataFrame], table: str, column: str) -> npt.NDArray[np.int64]:
    """For each row of ``table``, the row its ``column`` refers to (the id's first there), -1 where there is none."""
    referred = next(c.refers_to for c in {**TABLES, **OPTIONAL_TABLES}[table] if c.name == column)
    assert referred is not None
    return first_row_of(_ids(tables[table], column), _ids(tables[referred], TABLES[referred][0].name))


def _check_refs(
    log: ProblemLog, tables: dict[str, pd.DataFrame]
) -> dict[tuple[str, str], npt.NDArray[np.int64]]:
    """Log every reference to an id that does not exist; return each reference's :func:`_referred_rows`."""
    found = {}
    for table, columns in {**TABLES, **OPTIONAL_TABLES}.items():
        for col in columns if table in tables else ():
            if col.refers_to is None or col.name not in tables[table]:
                continue
            values = _ids(tables[table], col.name)
            found[table, col.name] = _referred_rows(tables, table, col.name)
            rows = np.flatnonzero(found[table, col.name] < 0)  # -1: no such id, or no id given
            rows = rows[values.iloc[rows].notna().to_numpy()]  # (only these rows are asked which)
            log.add(
                table,
                col.name,
                rows,
                [f"{values.iloc[r]!r} is not in {log.file(col.refers_to)}" for r in rows],
            )
    return found


def _later(
    log: ProblemLog, table: str, field: str, frame: pd.DataFrame, earlier: pd.Series, what: str
) -> None:
    late, early = frame[field], earlier
    bad = (late < early).fillna(False).to_numpy(dtype=bool)
    rows = np.flatnonzero(bad)
    log.add(
        table,
        field,
        rows,
        [f"{late.iloc[r]:%Y-%m-%d %H:%M:%S}Z is before {what} ({early.iloc[r]:%H:%M:%S}Z)" for r in rows],
    )


def _check_times(
    log: ProblemLog, incidents: pd.DataFrame, responses: pd.DataFrame, incident_row: npt.NDArray[np.int64]
) -> None:
    call = pd.Series(incidents["call_time"].array.take(incident_row, allow_fill=True), index=responses.index)
    _later(log, "responses", "dispatch_time", responses, call, "the call")
    _later(log, "responses", "arrival_time", responses, responses["dispatch_time"], "the dispatch")
    start = responses["arrival_time"].fillna(responses["dispatch_time"])
    _later(log, "responses", "clear_time", responses, start, "the arrival (or dispatch)")


def _check_inside(
    log: ProblemLog, geo: Geography, tables: dict[str, pd.DataFrame], where: tuple[tuple[str, str, str], ...]
) -> None:
    """Log every point outside London, for each (table, column prefix, field) of ``where``.

    Every table's points are looked up in one call: they repeat across tables (a year's 4.5 million incident,
    dispatch and clear points are 174,000 places, 411,000 counted table by table).
    """
    lats = [tables[t][f"{prefix}lat"].to_numpy(dtype=float) for t, prefix, _ in where]
    lons = [tables[t][f"{prefix}lon"].to_numpy(dtype=float) for t, prefix, _ in where]
    lat, lon = np.concatenate(lats), np.concatenate(lons)
    known = np.isfinite(lat) & np.isfinite(lon)
    outside = np.zeros(len(lat), dtype=bool)
    outside[known] = geo.ccg_index(lat[known], lon[known]) < 0
    ends = np.cumsum([0, *map(len, lats)])
    for (table, _, field), t_lat, t_lon, a, b in zip(where, lats, lons, ends[:-1], ends[1:], strict=True):
        rows = np.flatnonzero(outside[a:b])
        log.add(table, field, rows, [f"({t_lat[r]:.5f}, {t_lon[r]:.5f}) is outside London" for r in rows])


def _check_overlaps(log: ProblemLog, responses: pd.DataFrame) -> None:
    r = responses.reset_index(drop=True)
    dispatch_ns = epoch_ns(r["dispatch_time"])  # tz-aware to_numpy() would box every value
    clear_ns = epoch_ns(r["clear_time"])
    vehicle_codes = pd.factorize(r["vehicle_id"])[0]
    # a vehicle's jobs by dispatch, then clear: a job stood down in the second it was sent comes first
    order = np.lexsort((clear_ns, dispatch_ns, vehicle_codes))
    same = vehicle_codes[order][1:] == vehicle_codes[order][:-1]
    overlap = same & (dispatch_ns[order][1:] < clear_ns[order][:-1])
    idx = np.flatnonzero(overlap)
    rows = order[idx + 1]
    prev = order[idx]
    if rows.size == 0:
        return
    vehicle = r["vehicle_id"].to_numpy(object)
    clear = r["clear_time"].iloc[prev].dt.strftime("%Y-%m-%d %H:%M:%S").to_numpy()
    log.add(
        "responses",
        "dispatch_time",
        rows,
        [
            f"vehicle {vehicle[a]!r} is in two jobs at once: dispatched while still on the job of row {b + 1} "
            f"(clear at {c}Z)"
            for a, b, c in zip(rows, prev, clear, strict=True)
        ],
    )


def check_dataset(log: ProblemLog, tables: dict[str, pd.DataFrame], geo: Geography) -> None:
    """Run every cross-row and cross-table check (module docstring) on parsed tables, logging problems."""
    for table, columns in TABLES.items():
        if table != "responses":  # a response has no id of its own
            check_unique(log, table, tables[table], columns[0].name)
    referred = _check_refs(log, tables)
    incidents, responses, vehicles = tables["incidents"], tables["responses"], tables["vehicles"]
    vtype = pd.Series(
        vehicles["vehicle_type"].array.take(referred["responses", "vehicle_id"], allow_fill=True),
        index=responses.index,
    )
    bad = (
        vtype.notna() & responses["vehicle_type"].notna() & (vtype != responses["vehicle_type"])
    ).to_numpy()
    rows = np.flatnonzero(bad)
    log.add(
        "responses",
        "vehicle_type",
        rows,
        [
            f"{responses['vehicle_type'].iloc[r]!r} but {log.file('vehicles')} says {vtype.iloc[r]!r}"
            for r in rows
        ],
    )
    _check_times(log, incidents, responses, referred["responses", "incident_id"])
    _check_inside(
        log,
        geo,
        tables,
        (
            ("incidents", "", "lat/lon"),
            ("stations", "", "lat/lon"),
            ("hospitals", "", "lat/lon"),
            ("responses", "dispatch_", "dispatch_lat/lon"),
            ("responses", "clear_", "clear_lat/lon"),
        ),
    )
    missing = (responses["conveyed"].fillna(False).astype(bool) & responses["hospital_id"].isna()).to_numpy()
    log.add("responses", "hospital_id", np.flatnonzero(missing), "is empty but the patient was conveyed")
    _check_overlaps(log, responses)
    for name in ("breaks", "shifts"):
        if name in tables:
            frame = tables[name]
            _later(log, name, "end_time", frame, frame["start_time"], "its start")
    if "escalation" in tables:
        level = tables["escalation"]["level"]
        wrong = level.notna() & ~((level >= 1) & (level == level.round()))
        log.add("escalation", "level", np.flatnonzero(wrong.to_numpy()), "is not a level 1, 2, 3, ...")
