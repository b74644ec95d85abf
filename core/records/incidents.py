"""The historical incident/response data model: the tables, their columns, and a :class:`Dataset` holding them.

Five tables, and optional ones: the crews' breaks, the roster's shifts, the REAP levels declared.

A data set is a folder with one file per table (CSV, optionally gzipped, or Parquet) and an optional
``dataset.json`` (name, whether it is synthetic, seed, attribution). Bluelight's generator writes exactly this
format, and a service's own export is read the same way once it validates (:func:`core.io.dataset.read_dataset`).

Canonical in-memory form (what :func:`core.io.dataset.read_dataset` returns): ids are strings, times are tz-aware UTC
``datetime64``, locations are WGS84 ``lat``/``lon`` columns (``<prefix>_lat``/``<prefix>_lon`` for the
dispatch and clear locations), flags are booleans, missing optional values are NaN/NaT/None.
"""

from __future__ import annotations

import hashlib
from collections.abc import Collection
from dataclasses import dataclass, field
from datetime import date, timedelta
from enum import StrEnum
from typing import Literal

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.clock import LONDON_TZ
from core.errors import DataError
from core.records.categories import Category

__all__ = [
    "OPTIONAL_TABLES",
    "TABLES",
    "Column",
    "Dataset",
    "DatasetMeta",
    "VehicleType",
    "as_text",
    "epoch_ns",
    "first_allocation",
    "first_arrived",
    "first_row_of",
    "first_sent",
    "incident_codes",
]


def epoch_ns(times: pd.Series) -> npt.NDArray[np.int64]:
    """Nanoseconds since the epoch of a tz-aware time column, whatever its stored unit.

    pandas 3 reads Parquet times as microseconds, so a plain ``astype("int64")`` would change scale with the file
    format; a missing time becomes the smallest int64.
    """
    return np.asarray(times.dt.as_unit("ns").astype("int64").to_numpy(), dtype=np.int64)


def as_text(column: pd.Series) -> npt.NDArray[np.object_]:
    """A column's values as Python strings, as ``column.astype(str)`` has them, not copied where they already are.

    Ids read from a file already are: converting them anyway, to pandas' Arrow strings and back for a lookup (0.3 s
    a column of 1.7 million on a slow hour), cost the evaluator's set-up on a year about 15% (measured 22 Dec
    2026; CHANGELOG.md).
    """
    values = column.to_numpy(dtype=object)
    if pd.api.types.infer_dtype(values, skipna=False) == "string":
        return values
    return column.astype(str).to_numpy(dtype=object)


def first_row_of(values: npt.ArrayLike, among: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """For each of ``values``, the position of its first occurrence in ``among``; -1 where it has none or is missing.

    What ``pd.Index(among).get_indexer(values)`` gives for unique ids, and the row a reference refers to: one
    factorisation of both together, which costs a third of building the index and looking up in it (a year's 1.7
    million responses' incidents: 0.66 s against 1.68 s, best of three in one process).
    """
    keys, wanted = np.asarray(among, dtype=object), np.asarray(values, dtype=object)
    codes, _ = pd.factorize(np.concatenate([keys, wanted]), use_na_sentinel=True)
    k_codes = codes[: len(keys)]
    # codes are numbered in order of first appearance: a key's first occurrence is where its code exceeds all before
    before = np.maximum.accumulate(np.r_[-1, k_codes[:-1]]) if len(keys) else k_codes
    first = np.flatnonzero(k_codes > before)
    position = np.full(len(first) + 1, -1, dtype=np.int64)  # the last: any value not among the keys
    position[k_codes[first]] = first
    v_codes = codes[len(keys) :]
    return position[np.where((v_codes >= 0) & (v_codes < len(first)), v_codes, len(first))]


def incident_codes(responses: pd.DataFrame) -> npt.NDArray[np.int64]:
    """A number for each response's incident, equal where the ids are (-1: none): what grouping by id needs.

    One factorisation, which the functions below share: grouping by the id strings themselves (a groupby, or
    ``duplicated``) cost the evaluator's set-up on a year 1.6 s of 6.5.
    """
    codes, _ = pd.factorize(responses["incident_id"], use_na_sentinel=True)
    return np.asarray(codes, dtype=np.int64)


def first_sent(responses: pd.DataFrame, codes: npt.NDArray[np.int64] | None = None) -> pd.DataFrame:
    """Each incident's first vehicle sent (the *historical vehicle*), one row per incident, in dispatch order.

    The earliest dispatch; among vehicles dispatched in the same second (an FRU and an AEU together, say), the one
    the record marks ``first_responder``, then the first to arrive. Sorting by time alone would let the vehicle id
    break the tie. ``codes``: the responses' :func:`incident_codes`, if known (any numbering equal where the ids
    are).
    """
    not_flagged, arrival = _tie_breaks(responses)
    order = np.lexsort((arrival, not_flagged, epoch_ns(responses["dispatch_time"])))
    return _first_of_each(responses, order, codes)


def _tie_breaks(responses: pd.DataFrame) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    """Keys that order the vehicles sent together: not flagged ``first_responder``; arrival (ns, never: last)."""
    not_flagged = (~responses["first_responder"].fillna(False).astype(bool)).to_numpy()
    arrival = epoch_ns(responses["arrival_time"]).copy()
    arrival[responses["arrival_time"].isna().to_numpy()] = np.iinfo(np.int64).max
    return not_flagged, arrival


def _first_of_each(
    responses: pd.DataFrame, order: npt.NDArray[np.int64], codes: npt.NDArray[np.int64] | None
) -> pd.DataFrame:
    """Each incident's first response in ``order`` (a stable sort, as ``sort_values`` would give).

    Responses without an incident id count as one incident, as ``duplicated`` counts missing values.
    """
    codes = incident_codes(responses) if codes is None else codes
    _, first = np.unique(codes[order], return_index=True)
    return responses.iloc[order[np.sort(first)]]


def first_allocation(
    responses: pd.DataFrame, codes: npt.NDArray[np.int64] | None = None
) -> npt.NDArray[np.bool_]:
    """Which responses belong to their incident's *first allocation*: sent in the second of its first dispatch.

    Most Category A plans send a car and an ambulance in the same second; together they are the dispatcher's first
    decision, and whichever arrives first is the response that stopped the clock (:func:`first_arrived`).
    ``codes`` as for :func:`first_sent`; a response without an incident (code -1) belongs to none.
    """
    codes = incident_codes(responses) if codes is None else codes
    second = epoch_ns(responses["dispatch_time"]) // 10**9
    has = codes >= 0
    first = np.full(int(codes.max(initial=0)) + 1, np.iinfo(np.int64).max, dtype=np.int64)  # never empty
    np.minimum.at(first, codes[has], second[has])
    return np.asarray(has & (second == first[np.maximum(codes, 0)]), dtype=bool)


def first_arrived(responses: pd.DataFrame, codes: npt.NDArray[np.int64] | None = None) -> pd.DataFrame:
    """Each incident's first allocation's first arrival (the *historical vehicle* of the corrected estimator).

    Of the vehicles sent in the incident's first dispatch second (:func:`first_allocation`), the one that arrived
    first: the response that stopped the clock. Where none of them arrived, the one the record flags
    ``first_responder``. One row per incident, in order of the first dispatch second.

    Raises
    ------
    DataError
        For responses without any arrival time: the choice needs them (the study's, :func:`first_sent`, does not).
    """
    if len(responses) and ("arrival_time" not in responses or responses["arrival_time"].isna().all()):
        msg = (
            "responses: field 'arrival_time' is empty, and the corrected estimator's historical vehicle is the "
            "first to arrive; --estimator study works without it"
        )
        raise DataError(msg)
    not_flagged, arrival = _tie_breaks(responses)
    second = epoch_ns(responses["dispatch_time"]) // 10**9
    return _first_of_each(
        responses, np.lexsort((not_flagged, arrival, second)), codes
    )  # then arrival; ties: flagged


def _column_hash(values: pd.Series) -> bytes:
    """A digest of a column's values in order, independent of how it was read (time units, string dtypes).

    Text is hashed as its distinct values, in order of first appearance, and each row's number among them: hashing
    every row's string on its own cost five times as long (seven seconds for a year of London).
    """
    if isinstance(values.dtype, pd.DatetimeTZDtype) or pd.api.types.is_datetime64_any_dtype(values):
        return np.asarray(pd.util.hash_array(epoch_ns(values)), dtype=np.uint64).tobytes()
    if pd.api.types.is_numeric_dtype(values) and not pd.api.types.is_bool_dtype(values):
        return np.asarray(pd.util.hash_array(values.to_numpy(float)), dtype=np.uint64).tobytes()
    codes, uniques = pd.factorize(values, use_na_sentinel=True)
    labels = "\x1f".join(map(str, uniques)).encode("utf-8", "surrogatepass")
    return hashlib.sha1(np.asarray(codes, dtype=np.int64).tobytes() + labels).digest()


class VehicleType(StrEnum):
    """AEU: accident and emergency unit, the ambulance that can convey. FRU: fast response car (one clinician)."""

    AEU = "AEU"
    FRU = "FRU"


Kind = Literal["id", "text", "time", "location", "category", "vehicle_type", "bool", "number"]


@dataclass(frozen=True)
class Column:
    """One field of a table.

    A ``location`` is ``<name>_lat``/``<name>_lon`` (or ``_easting``/``_northing``); the incidents', stations'
    and hospitals' own location is plain ``lat``/``lon``.
    """

    name: str
    kind: Kind
    required: bool
    """Whether every row must have a value (the column itself must always be present unless ``optional``)."""
    description: str
    refers_to: str | None = None
    """For ids of another table: that table's name."""
    optional: bool = False
    """The column may be left out of the file altogether."""


TABLES: dict[str, tuple[Column, ...]] = {
    "incidents": (
        Column("incident_id", "id", True, "unique id of the incident"),
        Column("call_time", "time", True, "when the (first) call was answered"),
        Column("location", "location", True, "where the patient is; often quantised to a 100 m grid"),
        Column("category", "category", True, "red1, red2, green1-green4 (pre-2017) or C1-C4 (ARP)"),
        Column(
            "chief_complaint", "text", False, "the presenting complaint, free text or a code", optional=True
        ),
        Column("ccg", "text", False, "CCG code; blank or absent: derived from the location", optional=True),
        Column(
            "category_time",
            "time",
            False,
            "when the category (the disposition) was determined: a clock start",
            optional=True,
        ),
        Column(
            "chief_complaint_time",
            "time",
            False,
            "when the chief complaint was identified: Red 2's clock start under Dispatch on Disposition",
            optional=True,
        ),
    ),
    "responses": (
        Column("incident_id", "id", True, "the incident responded to", refers_to="incidents"),
        Column("vehicle_id", "id", True, "the vehicle sent", refers_to="vehicles"),
        Column("vehicle_type", "vehicle_type", True, "AEU or FRU (must match the vehicle)"),
        Column("dispatch_time", "time", True, "when the vehicle was assigned"),
        Column("dispatch", "location", True, "where the vehicle was when assigned"),
        Column("arrival_time", "time", False, "when it arrived on scene; blank if stood down on the way"),
        Column("clear_time", "time", True, "when it became free again"),
        Column("clear", "location", True, "where it was when it became free (scene, hospital, ...)"),
        Column("conveyed", "bool", True, "whether this vehicle took the patient to hospital (0/1)"),
        Column(
            "hospital_id",
            "id",
            False,
            "the hospital conveyed to; required when conveyed",
            refers_to="hospitals",
        ),
        Column(
            "first_responder", "bool", True, "whether this vehicle was the first sent to the incident (0/1)"
        ),
    ),
    "vehicles": (
        Column("vehicle_id", "id", True, "unique id (call sign) of the vehicle"),
        Column("vehicle_type", "vehicle_type", True, "AEU or FRU"),
        Column("home_station_id", "id", True, "its home station", refers_to="stations"),
        Column("shift", "text", False, "shift pattern, e.g. 07-19 (local hours)", optional=True),
    ),
    "stations": (
        Column("station_id", "id", True, "unique id of the station"),
        Column("name", "text", True, "station name"),
        Column("location", "location", True, "where it is"),
        Column("ccg", "text", False, "CCG code; blank or absent: derived from the location", optional=True),
    ),
    "hospitals": (
        Column("hospital_id", "id", True, "unique id (ODS site code) of the hospital"),
        Column("name", "text", True, "hospital name"),
        Column("location", "location", True, "where its emergency department is"),
        Column("sector", "text", False, "LAS sector (NW, NC, NE, SE, SW)", optional=True),
    ),
}
"""Every table of a data set and its columns, in file order."""

OPTIONAL_TABLES: dict[str, tuple[Column, ...]] = {
    "breaks": (
        Column("vehicle_id", "id", True, "the vehicle whose crew was on a break", refers_to="vehicles"),
        Column("start_time", "time", True, "when it became unavailable (a CAD's meal-break status)"),
        Column("end_time", "time", True, "when it was available again"),
    ),
    "shifts": (
        Column("vehicle_id", "id", True, "the vehicle rostered", refers_to="vehicles"),
        Column("start_time", "time", True, "when the rostered shift starts"),
        Column("end_time", "time", True, "when it ends"),
        Column(
            "logged_on", "bool", True, "whether a crew logged on to it (0: a vacancy, the vehicle unstaffed)"
        ),
    ),
    "escalation": (
        Column("start_time", "time", True, "when the control room declared the level"),
        Column("level", "number", True, "the REAP level declared, 1 (normal) and up"),
    ),
}
"""Tables a data set may have: ``breaks``, the crews' meal breaks, which the corrected estimator's candidates leave
out (:mod:`core.study.idle`, ``staffed``); without it, breaks are unknown and no one is left out for one.
``shifts``, the roster with the shifts no crew logged on to (the same estimator leaves those vehicles out);
``escalation``, the REAP levels declared (:mod:`core.dispatch.reap`), each in force until the next."""

CATEGORY_VALUES = frozenset(c.value for c in Category)
VEHICLE_TYPE_VALUES = frozenset(v.value for v in VehicleType)


@dataclass(frozen=True)
class DatasetMeta:
    """What a data set is: shown wherever it is (synthetic data is always labelled so)."""

    name: str
    synthetic: bool
    description: str = ""
    seed: int | None = None
    attribution: str = ""
    extra: dict[str, object] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """How a view names the data set."""
        return f"{self.name} (SYNTHETIC)" if self.synthetic else self.name


@dataclass(frozen=True, eq=False)
class Dataset:
    """The five tables in canonical form (module docstring) and what they are."""

    incidents: pd.DataFrame
    responses: pd.DataFrame
    vehicles: pd.DataFrame
    stations: pd.DataFrame
    hospitals: pd.DataFrame
    meta: DatasetMeta
    breaks: pd.DataFrame | None = None
    """The crews' meal breaks (:data:`OPTIONAL_TABLES`), or None where the data set has none."""
    shifts: pd.DataFrame | None = None
    """The roster, staffed or not (:data:`OPTIONAL_TABLES`), or None."""
    escalation: pd.DataFrame | None = None
    """The REAP levels declared (:data:`OPTIONAL_TABLES`), or None."""

    def table(self, name: str) -> pd.DataFrame:
        """A table by name."""
        frame: pd.DataFrame = getattr(self, name)
        return frame

    def fingerprint(self) -> str:
        """A short id of the data set's *content*: every value of every table, and its name.

        A job names its data set by this id, never by a path; a worker refuses a job for another one, and stored
        results are keyed by it, so a folder edited in place (a dispatch point moved) gets new results, not old
        ones. Times are hashed as instants and text as text, so the same data read from CSV or Parquet has the same
        fingerprint. About two seconds for a year of London.
        """
        digest = hashlib.sha1(f"{self.meta.name}|{self.meta.synthetic}|{self.meta.seed}".encode())
        for name in [*TABLES, *(t for t in OPTIONAL_TABLES if getattr(self, t) is not None)]:
            frame = self.table(name)
            digest.update(f"{name}:{len(frame)}:{','.join(map(str, frame.columns))}".encode())
            for col in frame.columns:
                digest.update(_column_hash(frame[col]))
        return digest.hexdigest()[:16]

    def days(self) -> list[date]:
        """The London-local dates that have incidents, in order."""
        local = self.incidents["call_time"].dt.tz_convert(LONDON_TZ)
        return sorted(set(local.dt.date))

    def calls_on(
        self, day: date, *, ccgs: Collection[str] | None = None, categories: Collection[str] | None = None
    ) -> pd.DataFrame:
        """The incidents of one London-local day (optionally only these CCGs and categories), in call order.

        Raises
        ------
        DataError
            When none of ``ccgs`` is in the data set (a misspelt code), listing those it has, or for a category that
            does not exist (rather than "no calls").
        """
        inc = self.incidents
        known = set(inc["ccg"].dropna().astype(str))
        if ccgs and not known & set(ccgs):
            asked = ", ".join(map(repr, sorted(ccgs)))
            msg = f"CCG {asked} is not in this data set (its CCGs: {', '.join(sorted(known))})"
            raise DataError(msg)
        unknown = sorted(set(categories or ()) - set(CATEGORY_VALUES))
        if unknown:
            msg = f"unknown category {', '.join(map(repr, unknown))} (categories: {', '.join(sorted(CATEGORY_VALUES))})"
            raise DataError(msg)
        keep = inc["call_time"].dt.tz_convert(LONDON_TZ).dt.date == day
        if ccgs:
            keep &= inc["ccg"].isin(list(ccgs))
        if categories:
            keep &= inc["category"].isin(list(categories))
        return pd.DataFrame(inc[keep].sort_values("call_time", kind="stable"))

    def require_days(self, first: date, last: date, *, what: str) -> None:
        """Raise unless every date from ``first`` to ``last`` has incidents, saying how to generate them.

        Raises
        ------
        DataError
            Naming the missing dates and the ``bluelight generate`` command that would provide them.
        """
        have = set(self.days())
        missing = [first + timedelta(days=i) for i in range((last - first).days + 1)]
        missing = [d for d in missing if d not in have]
        if missing:
            n = (last - first).days + 1
            msg = (
                f"{what} needs {n} days ({first} to {last}), but {self.meta.label} has no incidents on {len(missing)} "
                f"of them (first missing: {missing[0]}). Generate them with: bluelight generate --start {first} "
                f"--days {n} --out DIR, then pass --data DIR"
            )
            raise DataError(msg)
