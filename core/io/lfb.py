"""London Fire Brigade incident records as observed journeys: real blue-light journeys with a known origin.

LFB records give, per fire, the call time, the location (easting/northing rounded to 50 m), the station the
first pump to arrive was deployed from, and its attendance time (call received to arrival: call handling +
turnout + travel). The station is the journey's origin; a pump already on the road is still recorded by its
station, which is one source of noise. Fire engines are not ambulances, but these are the only public,
London-wide records of blue-light journeys with a known origin.

Two column schemes are read: the one of the bundled 2009 extract (``incident_number, call_time_local,
easting_rounded, northing_rounded, station_ground, first_pump_station, first_pump_attendance_s``) and the London
Datastore's own (``IncidentNumber, DateOfCall, TimeOfCall, Easting_rounded, Northing_rounded,
IncidentStationGround, FirstPumpArriving_DeployedFromStation, FirstPumpArriving_AttendanceTime``), so a newer
year downloaded from the Datastore converts as it is. Station names match without regard to case. The second pump
to arrive (``second_pump_station, second_pump_attendance_s``, or the Datastore's ``SecondPumpArriving_…``) is read
where the file has it, for the engine's ranking check (:mod:`core.study.rank_check`); a second pump that cannot be
used (no station, an unknown one, no time) is left out, and the fire kept.

Rows that cannot be used (no call time, no location, no attendance time, an unknown station, a point outside
London) are skipped, each with one line naming the file, row and field, never silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from core.bundled import bundled_path
from core.clock import LONDON_TZ
from core.coords import to_wgs84
from core.errors import DataError
from core.io._tables import read_table, where
from core.io.geography import load_geography
from core.records.geography import Geography
from core.routing.journeys import MAX_OBSERVED_S, ObservedJourneys

__all__ = ["LFB_ATTRIBUTION", "LfbRecords", "bundled_lfb_paths", "read_lfb_records", "read_lfb_stations"]

LFB_ATTRIBUTION = (
    "London Fire Brigade Incident Records (London Datastore), contains public sector information licensed under "
    "the Open Government Licence v3.0"
)

_RECORD_COLUMNS: dict[str, tuple[str, ...]] = {
    "incident_id": ("incident_number", "IncidentNumber"),
    "easting": ("easting_rounded", "Easting_rounded"),
    "northing": ("northing_rounded", "Northing_rounded"),
    "station": ("first_pump_station", "FirstPumpArriving_DeployedFromStation"),
    "attendance_s": ("first_pump_attendance_s", "FirstPumpArriving_AttendanceTime"),
    "ground": ("station_ground", "IncidentStationGround"),
    "second_station": ("second_pump_station", "SecondPumpArriving_DeployedFromStation"),
    "second_attendance_s": ("second_pump_attendance_s", "SecondPumpArriving_AttendanceTime"),
}
"""Our name -> the column in the bundled extract and in the London Datastore's files."""


def bundled_lfb_paths() -> tuple[Path, Path]:
    """The bundled LFB dwelling fires of 2009 (first pumps) and the stations that deployed them."""
    folder = bundled_path("lfb")
    return folder / "lfb_dwelling_fires_2009_first_pump.csv.gz", folder / "lfb_fire_stations_2009.csv"


@dataclass(frozen=True)
class LfbRecords:
    """Usable fires, the stations, and a line for every row that was skipped."""

    fires: pd.DataFrame
    """``incident_id, call_time`` (UTC), ``lat, lon, station_ground, first_pump_station, attendance_s``, and the
    second pump's ``second_pump_station, second_attendance_s`` (None and NaN where there is none, or the file has
    no such columns)."""
    stations: pd.DataFrame
    """``name, lat, lon``, one row per station, names as in the records."""
    source: str
    skipped: list[str] = field(default_factory=list)
    """One line per unusable row: file, row, field and why."""
    rows_read: int = 0

    def journeys(self) -> ObservedJourneys:
        """Each fire as an attendance journey from its first pump's station."""
        at = self.stations.set_index("name").loc[self.fires["first_pump_station"]]
        table = pd.DataFrame(
            {
                "journey_id": self.fires["incident_id"].to_numpy(),
                "origin_lat": at["lat"].to_numpy(),
                "origin_lon": at["lon"].to_numpy(),
                "dest_lat": self.fires["lat"].to_numpy(),
                "dest_lon": self.fires["lon"].to_numpy(),
                "depart_time": self.fires["call_time"].to_numpy(),
                "observed_s": self.fires["attendance_s"].to_numpy(dtype=float),
                "includes": "attendance",
            }
        )
        return ObservedJourneys(table, self.source, f"London Fire Brigade first pumps from {self.source}")


def _column(df: pd.DataFrame, path: Path, ours: str) -> pd.Series:
    """The record column named ``ours`` under whichever of its names the file uses, as stripped text.

    The Series keeps the file's own column name, which messages quote.
    """
    found = _optional_column(df, ours)
    if found is None:
        msg = f"{path.name}: needs a column {' or '.join(repr(c) for c in _RECORD_COLUMNS[ours])}"
        raise DataError(msg)
    return found


def _optional_column(df: pd.DataFrame, ours: str) -> pd.Series | None:
    for name in _RECORD_COLUMNS[ours]:
        if name in df.columns:
            return df[name].astype(str).str.strip()
    return None


def _call_times(df: pd.DataFrame, path: Path) -> pd.Series:
    if "call_time_local" in df.columns:
        column, text = "call_time_local", df["call_time_local"].astype(str).str.strip()
        options: dict[str, Any] = {"format": "ISO8601"}
    elif {"DateOfCall", "TimeOfCall"} <= set(df.columns):
        text = df["DateOfCall"].astype(str).str.strip() + " " + df["TimeOfCall"].astype(str).str.strip()
        column, options = "DateOfCall and TimeOfCall", {"format": "mixed", "dayfirst": True}
    else:
        msg = f"{path.name}: needs a column 'call_time_local', or 'DateOfCall' and 'TimeOfCall'"
        raise DataError(msg)
    try:
        naive = pd.Series(pd.to_datetime(text, errors="coerce", **options), index=df.index)
    except ValueError as err:  # pandas refuses a column whose times carry different offsets (or some none)
        msg = f"{path.name}, {column}: the call times mix time zones (give all of them local, or all with an offset)"
        raise DataError(msg) from err
    if naive.dt.tz is not None:  # an offset in the text: already absolute
        return naive.dt.tz_convert("UTC")
    local = naive.dt.tz_localize(LONDON_TZ, ambiguous=np.zeros(len(naive), bool), nonexistent="shift_forward")
    return local.dt.tz_convert("UTC")


def read_lfb_stations(path: Path) -> pd.DataFrame:
    """Stations as ``name, lat, lon``.

    Read: the bundled file's ``name`` with ``lat/lon`` or ``easting/northing``, or the Datastore-derived
    ``Station_Name, Station_Latitude, Station_Longitude``.

    Raises
    ------
    DataError
        Missing columns, an empty or repeated name, or a coordinate that is not a number.
    """
    df = read_table(path)
    names = {"Station_Name": "name", "Station_Latitude": "lat", "Station_Longitude": "lon"}
    df = df.rename(columns={k: v for k, v in names.items() if k in df.columns})
    if "name" not in df.columns or not (
        {"lat", "lon"} <= set(df.columns) or {"easting", "northing"} <= set(df.columns)
    ):
        msg = f"{path.name}: needs columns 'name' and 'lat', 'lon' (or 'easting', 'northing')"
        raise DataError(msg)
    if df.empty:
        msg = f"{path.name}: has a header but no stations"
        raise DataError(msg)
    coords = ("lat", "lon") if {"lat", "lon"} <= set(df.columns) else ("easting", "northing")
    values = {}
    for col in coords:
        numbers = pd.to_numeric(df[col], errors="coerce")
        bad = np.flatnonzero(~np.isfinite(numbers.to_numpy(dtype=float)))
        if bad.size:
            msg = f"{where(path, int(bad[0]), col)}: {df[col].iloc[int(bad[0])]!r} is not a number"
            raise DataError(msg)
        values[col] = numbers.to_numpy(dtype=float)
    lat, lon = (
        (values["lat"], values["lon"])
        if coords[0] == "lat"
        else to_wgs84(values["easting"], values["northing"])
    )
    key = df["name"].astype(str).str.strip()
    seen: dict[str, int] = {}
    for i, name in enumerate(key):
        if not name or name.lower() in seen:
            problem = "is empty" if not name else f"{name!r} already appears in row {seen[name.lower()] + 1}"
            msg = f"{where(path, i, 'name')}: {problem}"
            raise DataError(msg)
        seen[name.lower()] = i
    return pd.DataFrame({"name": key.to_numpy(), "lat": lat, "lon": lon})


def _second_pump(
    station: pd.Series | None, attendance: pd.Series | None, by_lower: dict[str, str], keep: np.ndarray
) -> dict[str, np.ndarray]:
    """The second pump's station (canonical name) and attendance time, where both can be used."""
    n = int(keep.sum())
    if station is None or attendance is None:
        return {
            "second_pump_station": np.full(n, None, dtype=object),
            "second_attendance_s": np.full(n, np.nan),
        }
    name = station.str.lower().map(by_lower)
    seconds = pd.to_numeric(attendance, errors="coerce").astype(float)
    usable = (name.notna() & (seconds > 0) & (seconds <= MAX_OBSERVED_S)).to_numpy()
    return {
        "second_pump_station": name.where(usable, None).to_numpy(object)[keep],
        "second_attendance_s": seconds.where(usable).to_numpy(float)[keep],
    }


def read_lfb_records(records: Path, stations: Path, *, geography: Geography | None = None) -> LfbRecords:
    """Read LFB incident records and their stations (module docstring); unusable rows are skipped and listed.

    Raises
    ------
    DataError
        A file that cannot be read, misses a column, has no usable row, or a bad stations file.
    """
    st = read_lfb_stations(stations)
    df = read_table(records)
    if df.empty:
        msg = f"{records.name}: has a header but no records"
        raise DataError(msg)
    ids = _column(df, records, "incident_id")
    station = _column(df, records, "station")
    ground = _optional_column(df, "ground")
    second = _optional_column(df, "second_station")
    second_text = _optional_column(df, "second_attendance_s")
    calls = _call_times(df, records)
    east = pd.to_numeric(_column(df, records, "easting"), errors="coerce")
    north = pd.to_numeric(_column(df, records, "northing"), errors="coerce")
    attendance = pd.to_numeric(_column(df, records, "attendance_s"), errors="coerce")
    by_lower = {n.lower(): n for n in st["name"]}
    canonical = station.str.lower().map(by_lower)
    lat = np.full(len(df), np.nan)
    lon = np.full(len(df), np.nan)
    located = (east.notna() & north.notna()).to_numpy()
    if located.any():
        lat[located], lon[located] = to_wgs84(east[located].to_numpy(), north[located].to_numpy())
    inside = np.zeros(len(df), dtype=bool)
    inside[located] = (geography or load_geography()).ccg_index(lat[located], lon[located]) >= 0

    time_field = "call_time_local" if "call_time_local" in df.columns else "DateOfCall/TimeOfCall"
    checks: list[tuple[pd.Series | np.ndarray, str, str]] = [
        (ids.eq("") | ids.duplicated(keep="first"), str(ids.name), "is empty or repeats an earlier row"),
        (calls.isna(), time_field, "is missing or not a date and time"),
        (~located, str(east.name), "the location is missing or not a number"),
        (located & ~inside, str(east.name), "the location is outside London"),
        (attendance.isna(), str(attendance.name), "the attendance time is missing or not a number"),
        (
            (attendance <= 0) | (attendance > MAX_OBSERVED_S),
            str(attendance.name),
            f"the attendance time is not in (0, {MAX_OBSERVED_S:g}] s",
        ),
        (station.eq(""), str(station.name), "no station is given"),
        (station.ne("") & canonical.isna(), str(station.name), f"the station is not in {stations.name}"),
    ]
    unusable = np.zeros(len(df), dtype=bool)
    skipped: list[tuple[int, str]] = []
    for mask, column, why in checks:  # each row is skipped for its first problem only
        rows = np.flatnonzero(np.asarray(mask, dtype=bool) & ~unusable)
        unusable[rows] = True
        skipped.extend((int(r), f"{where(records, int(r), column)}: {why}") for r in rows)
    skipped.sort()
    keep = ~unusable
    if not keep.any():
        msg = f"{records.name}: no usable record among {len(df):,} rows\n" + "\n".join(
            t for _, t in skipped[:20]
        )
        raise DataError(msg)
    fires = pd.DataFrame(
        {
            "incident_id": ids[keep].to_numpy(),
            "call_time": calls[keep].to_numpy(),
            "lat": lat[keep],
            "lon": lon[keep],
            "station_ground": None if ground is None else ground[keep].str.lower().map(by_lower).to_numpy(),
            "first_pump_station": canonical[keep].to_numpy(),
            "attendance_s": attendance[keep].to_numpy(dtype=float),
            **_second_pump(second, second_text, by_lower, keep),
        }
    )
    return LfbRecords(fires, st, records.name, [t for _, t in skipped], rows_read=len(df))
