"""Reading and writing data sets: a folder with one file per table (see :mod:`core.records.incidents`).

Each table is ``<table>.parquet``, ``<table>.csv`` or ``<table>.csv.gz``. Locations are ``lat``/``lon`` (WGS84)
or ``easting``/``northing`` (British National Grid metres), prefixed ``dispatch_``/``clear_`` in responses.
Times are ISO 8601; a time without an offset is London local time (an hour repeated when clocks go back is read
as the second, GMT one). Categories and vehicle types are matched without regard to case; flags are
``0``/``1`` (or ``true``/``false``, ``yes``/``no``).

:func:`read_dataset` parses every column of every table, then runs :func:`core.records.validation.check_dataset`, and
returns only if there was no problem at all: nothing is ever loaded half-way.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from datetime import date
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.bundled import bundled_path
from core.clock import LONDON_TZ
from core.coords import to_wgs84
from core.errors import ConfigError, DataError
from core.io._tables import read_table
from core.io.geography import load_geography
from core.io.span import SPAN_TABLES, file_source, parsed_source, span_rows
from core.records.geography import Geography
from core.records.incidents import (
    CATEGORY_VALUES,
    OPTIONAL_TABLES,
    TABLES,
    VEHICLE_TYPE_VALUES,
    Column,
    Dataset,
    DatasetMeta,
)
from core.records.validation import ProblemLog, check_dataset

__all__ = [
    "ROW_GROUP_ROWS",
    "bundled_demo_path",
    "bundled_demo_start",
    "find_table",
    "parse_table",
    "read_dataset",
    "read_raw",
    "write_dataset",
]

ROW_GROUP_ROWS = 16_384
"""Rows per Parquet row group written: a span's read (:mod:`core.io.span`) decodes only the groups it needs, and a
year's responses in groups of 16,384 are about three days each (pyarrow's default of a million rows is half a
year)."""
_SUFFIXES = (".parquet", ".csv", ".csv.gz")
_TRUE = {"1", "true", "yes", "y", "t"}
_FALSE = {"0", "false", "no", "n", "f"}


def bundled_demo_path() -> Path:
    """The synthetic demo data set shipped with the package (one week of London)."""
    return bundled_path("demo")


def bundled_demo_start() -> date:
    """The demo week's Monday: chosen by a rule (``generate --median-week``), so read, never written down twice."""
    return date.fromisoformat(json.loads((bundled_demo_path() / "dataset.json").read_text())["start"])


def find_table(folder: Path, table: str) -> Path | None:
    """The file holding ``table`` in ``folder``, if any.

    Raises
    ------
    DataError
        If several files could hold it (``incidents.csv`` beside ``incidents.parquet``): which one is meant?
    """
    found = [folder / f"{table}{suffix}" for suffix in _SUFFIXES if (folder / f"{table}{suffix}").exists()]
    if len(found) > 1:
        msg = f"{', '.join(p.name for p in found)} are all in {folder}: keep the one the {table} table is in"
        raise DataError(msg)
    return found[0] if found else None


def read_raw(path: Path) -> pd.DataFrame:
    """A table file as read: CSV cells as text (blank as ""), Parquet columns as typed (``_tables.read_table``)."""
    return read_table(path)


def _text(series: pd.Series) -> pd.Series:
    """Values as stripped strings, None where blank (whatever the file's types)."""
    text = series.astype("string").str.strip()
    return text.where(text.notna() & (text != "") & (text.str.lower() != "nan"), None).astype(object)


def _plausible(times: pd.Series) -> pd.Series:
    """Times of years 1900-2199 (others, such as year 0 read from "-0.1", are errors: NaT), in nanoseconds."""
    ok = times.dt.year.between(1900, 2199)
    return pd.Series(times.where(ok).dt.as_unit("ns"))


def _parse_time(series: pd.Series) -> pd.Series:
    if isinstance(series.dtype, pd.DatetimeTZDtype):
        return pd.Series(series.dt.tz_convert("UTC"))
    if pd.api.types.is_datetime64_dtype(series.dtype):
        naive = series
    else:
        text = _text(series).astype("string")
        has_tz = text.str.contains(r"(?:Z|[+-]\d\d:?\d\d)$", regex=True).fillna(False)
        out = pd.Series(pd.NaT, index=series.index, dtype="datetime64[ns, UTC]")
        if has_tz.any():
            out[has_tz] = _plausible(
                pd.to_datetime(text[has_tz], format="ISO8601", utc=True, errors="coerce")
            )
        naive_text = text[~has_tz]
        if not naive_text.notna().any():
            return out
        naive = _plausible(pd.to_datetime(naive_text, format="ISO8601", errors="coerce"))
        local = naive.dt.tz_localize(
            LONDON_TZ, ambiguous=np.zeros(len(naive), bool), nonexistent="shift_forward"
        )
        out[~has_tz] = local.dt.tz_convert("UTC")
        return out
    local = naive.dt.tz_localize(LONDON_TZ, ambiguous=np.zeros(len(naive), bool), nonexistent="shift_forward")
    return pd.Series(local.dt.tz_convert("UTC"))


def _location(log: ProblemLog, table: str, raw: pd.DataFrame, col: Column, out: dict[str, pd.Series]) -> None:
    prefix = "" if col.name == "location" else f"{col.name}_"
    lat_c, lon_c, e_c, n_c = (f"{prefix}{s}" for s in ("lat", "lon", "easting", "northing"))
    if {lat_c, lon_c} <= set(raw.columns):
        (lat, lat_blank), (lon, lon_blank) = _number(raw[lat_c]), _number(raw[lon_c])
        pairs = ((lat_c, lat, lat_blank, raw[lat_c]), (lon_c, lon, lon_blank, raw[lon_c]))
    elif {e_c, n_c} <= set(raw.columns):
        (east, e_blank), (north, n_blank) = _number(raw[e_c]), _number(raw[n_c])
        ok = east.notna() & north.notna()
        lat = pd.Series(np.nan, index=raw.index)
        lon = pd.Series(np.nan, index=raw.index)
        if ok.any():
            la, lo = to_wgs84(east[ok].to_numpy(), north[ok].to_numpy())
            lat[ok], lon[ok] = la, lo
        pairs = ((e_c, east, e_blank, raw[e_c]), (n_c, north, n_blank, raw[n_c]))
    else:
        log.file_problem(table, f"needs columns '{lat_c}' and '{lon_c}', or '{e_c}' and '{n_c}'")
        return
    for name, values, blank, original in pairs:
        _log_bad(log, table, name, blank & col.required, "is empty")
        bad = values.isna() & ~blank
        rows = np.flatnonzero(bad.to_numpy())
        log.add(table, name, rows, [f"{original.iloc[r]!r} is not a number" for r in rows])
    out[f"{prefix}lat"], out[f"{prefix}lon"] = lat, lon


def _log_bad(
    log: ProblemLog, table: str, field: str, mask: pd.Series | npt.NDArray[np.bool_], message: str
) -> None:
    log.add(table, field, np.flatnonzero(np.asarray(mask, dtype=bool)), message)


def _as_text(_raw: pd.Series, text: pd.Series) -> pd.Series:
    return text


def _as_category(_raw: pd.Series, text: pd.Series) -> pd.Series:
    return text.str.lower().map({v.lower(): v for v in CATEGORY_VALUES})


def _as_vehicle_type(_raw: pd.Series, text: pd.Series) -> pd.Series:
    upper = text.str.upper()
    return upper.where(upper.isin(VEHICLE_TYPE_VALUES), None)


def _as_bool(_raw: pd.Series, text: pd.Series) -> pd.Series:
    flags = text.str.lower().map(lambda v: True if v in _TRUE else (False if v in _FALSE else None))
    return flags.astype(object)


_PARSERS: dict[str, tuple[Callable[[pd.Series, pd.Series], pd.Series], str]] = {
    "time": (lambda raw, _text: _parse_time(raw), "is not an ISO date-time such as 2016-01-04T08:30"),
    "category": (_as_category, f"is not a category ({', '.join(sorted(CATEGORY_VALUES))})"),
    "vehicle_type": (_as_vehicle_type, "is not AEU or FRU"),
    "bool": (_as_bool, "is not 0 or 1"),
    "number": (lambda _raw, text: pd.to_numeric(text, errors="coerce").astype(float), "is not a number"),
}
"""Column kind -> (raw and stripped text -> values, NaN/None where unparseable; what an unparseable value is)."""


_FEW_DISTINCT = frozenset({"category", "vehicle_type", "bool", "text"})
_SMALL_TABLES = frozenset({"vehicles", "stations", "hospitals"})
"""Columns of these kinds, and references to these tables, hold few distinct values: a year's 1.7 million responses
name 459 vehicles and 27 hospitals, and parsing each distinct value once is ten times faster than each row."""


def _native(series: pd.Series, col: Column) -> pd.Series | None:
    """The canonical values of an already-typed column (times, flags), or None if it must be parsed as text."""
    if col.kind == "time" and pd.api.types.is_datetime64_any_dtype(series.dtype):
        return _parse_time(series)
    if col.kind == "bool" and pd.api.types.is_bool_dtype(series.dtype):
        flags = series.astype(object)
        return flags.where(series.notna(), None)
    return None


def _number(series: pd.Series) -> tuple[pd.Series, pd.Series]:
    """Values as floats and which were blank (typed columns skip the text round trip)."""
    if pd.api.types.is_numeric_dtype(series.dtype) and not pd.api.types.is_bool_dtype(series.dtype):
        values = series.astype(float)
        return values, values.isna()
    text = _text(series)
    return pd.to_numeric(text, errors="coerce").astype(float), text.isna()


def _parse_column(
    log: ProblemLog, table: str, raw: pd.DataFrame, col: Column, out: dict[str, pd.Series]
) -> None:
    if col.kind == "location":
        _location(log, table, raw, col, out)
        return
    if col.name not in raw.columns:
        if not col.optional:
            log.file_problem(table, f"missing column '{col.name}'")
        if col.kind == "time":  # the canonical type, whether the column was there or not
            out[col.name] = pd.Series(pd.NaT, index=raw.index, dtype="datetime64[ns, UTC]")
        else:
            out[col.name] = pd.Series([None] * len(raw), index=raw.index, dtype=object)
        return
    native = _native(raw[col.name], col)
    if native is not None:  # a typed (Parquet) column: nothing to parse, only gaps to report
        if col.required:
            _log_bad(log, table, col.name, native.isna(), "is empty")
        out[col.name] = native
        return
    parse, problem = _PARSERS.get(col.kind, (_as_text, ""))
    if col.kind in _FEW_DISTINCT or col.refers_to in _SMALL_TABLES:  # each distinct value parsed once
        codes, distinct = pd.factorize(raw[col.name], use_na_sentinel=False)
        d_raw = pd.Series(distinct)
        d_text = _text(d_raw)
        text = pd.Series(d_text.iloc[codes].to_numpy(), index=raw.index, dtype=d_text.dtype)
        d_values = parse(d_raw, d_text)
        values = pd.Series(d_values.iloc[codes].to_numpy(), index=raw.index, dtype=d_values.dtype)
        # which are blank or unparseable, also per distinct value: a column of objects is slow to test row by row
        d_blank = d_text.isna().to_numpy()
        blank, unparsed = d_blank[codes], (d_values.isna().to_numpy() & ~d_blank)[codes]
    else:
        text = _text(raw[col.name])
        values = parse(raw[col.name], text)
        blank = text.isna().to_numpy()
        unparsed = (
            np.zeros(len(blank), dtype=bool) if parse is _as_text else values.isna().to_numpy() & ~blank
        )
    if col.required:
        _log_bad(log, table, col.name, blank, "is empty")
    rows = np.flatnonzero(unparsed)
    log.add(table, col.name, rows, [f"{text.iloc[r]!r} {problem}" for r in rows])
    out[col.name] = values


def parse_table(
    log: ProblemLog, table: str, raw: pd.DataFrame, columns: tuple[Column, ...] | None = None
) -> pd.DataFrame:
    """Parse ``raw`` into canonical columns (default: the data set table's), logging every unparseable value."""
    out: dict[str, pd.Series] = {}
    for col in TABLES[table] if columns is None else columns:
        _parse_column(log, table, raw, col, out)
    return pd.DataFrame(out, index=raw.index).reset_index(drop=True)


def _fill_ccg(log: ProblemLog, geo: Geography, table: str, frame: pd.DataFrame) -> None:
    """Check the given CCG codes and derive the missing ones from the location (None outside London)."""
    given = frame["ccg"]
    derived = pd.Series([None] * len(frame), dtype=object)
    todo = (frame["lat"].notna() & frame["lon"].notna() & given.isna()).to_numpy()
    if todo.any():
        idx = geo.ccg_index(frame["lat"].to_numpy(float)[todo], frame["lon"].to_numpy(float)[todo])
        derived[todo] = np.array([*geo.ccg_codes, None], dtype=object)[idx]  # -1, outside London: None
    bad = given.notna() & ~given.isin(geo.ccg_codes)
    rows = np.flatnonzero(bad.to_numpy())
    log.add(
        table,
        "ccg",
        rows,
        [f"{given.iloc[r]!r} is not a CCG code (e.g. 'haringey', 'city-and-hackney')" for r in rows],
    )
    frame["ccg"] = given.where(given.notna(), derived)


def _read_meta(folder: Path) -> DatasetMeta:
    path = folder / "dataset.json"
    if not path.exists():
        return DatasetMeta(name=folder.name, synthetic=False)
    try:
        doc = json.loads(path.read_text())
        if not isinstance(doc, dict):
            msg = f'{path}: must be a JSON object such as {{"name": "…", "synthetic": false}}'
            raise DataError(msg)
        synthetic = doc.get("synthetic", False)
        if isinstance(synthetic, str) and synthetic.strip().lower() in _TRUE | _FALSE:
            synthetic = synthetic.strip().lower() in _TRUE
        if not isinstance(synthetic, bool):
            msg = f"{path}: 'synthetic' is {synthetic!r}; it must be true or false"
            raise DataError(msg)
        return DatasetMeta(
            name=str(doc.get("name", folder.name)),
            synthetic=synthetic,
            description=str(doc.get("description", "")),
            seed=doc.get("seed"),
            attribution=str(doc.get("attribution", "")),
            extra={
                k: v
                for k, v in doc.items()
                if k not in {"name", "synthetic", "description", "seed", "attribution"}
            },
        )
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        msg = f"{path}: not a valid dataset.json: {err}"
        raise DataError(msg) from err


def read_dataset(
    folder: Path,
    *,
    geography: Geography | None = None,
    max_problems: int = 50,
    span: tuple[pd.Timestamp, pd.Timestamp] | None = None,
    calls: list[str] | None = None,
) -> Dataset:
    """Read and validate a data set folder (module docstring); the error lists up to ``max_problems``.

    ``span``: only the rows of a span of time (:mod:`core.io.span`), each value parsed, but not checked across rows
    and tables; a row an error names is the span's. Only for a data set already read whole, and checked then.
    ``calls``: with ``span``, only these of its incidents.

    Raises
    ------
    DataError
        Listing every problem found (file, row, field), when there is any.
    """
    if not folder.is_dir():
        msg = f"{folder}: not a data set folder (expected incidents, responses, vehicles, stations and hospitals files)"
        raise DataError(msg)
    geo = geography or load_geography()
    paths: dict[str, Path | None] = {}
    ambiguous: dict[str, str] = {}
    for table in [*TABLES, *OPTIONAL_TABLES]:
        try:
            paths[table] = find_table(folder, table)
        except DataError as err:
            paths[table], ambiguous[table] = None, str(err)
        if table in OPTIONAL_TABLES and paths[table] is None and table not in ambiguous:
            del paths[table]  # left out: the data set has none
    log = ProblemLog({t: p.name for t, p in paths.items() if p is not None}, show=max_problems)
    raws: dict[str, pd.DataFrame] = {}
    sources = (
        {t: file_source(p, t) for t, p in paths.items() if t in SPAN_TABLES and p is not None}
        if span is not None
        else {}
    )
    decoded = all(s is not None for s in sources.values())  # only the span's rows decoded (else parsed first)
    if span is not None and decoded and {"incidents", "responses"} <= set(sources):
        raws = {
            t: rows.to_pandas() for t, rows in span_rows(cast(dict[str, Any], sources), *span, calls).items()
        }
    for table, path in paths.items():
        if table in raws:
            continue
        if path is None:
            log.file_problem(
                table,
                ambiguous.get(table)
                or f"missing: no {' or '.join(table + s for s in _SUFFIXES)} in {folder}",
            )
            continue
        try:
            raws[table] = read_raw(path)
        except DataError as err:
            log.file_problem(table, f"cannot be read: {err}")
    log.raise_if_any(str(folder))
    tables = {table: parse_table(log, table, raw, OPTIONAL_TABLES.get(table)) for table, raw in raws.items()}
    if span is not None and not decoded and {"incidents", "responses"} <= set(tables):
        parsed = {t: parsed_source(f, t) for t, f in tables.items() if t in SPAN_TABLES}
        for table, rows in span_rows(parsed, *span, calls).items():
            tables[table] = tables[table].iloc[rows["__row"].to_numpy()].reset_index(drop=True)
    for table in ("incidents", "vehicles", "stations", "hospitals"):  # responses may be empty: calls only
        if tables[table].empty and not (span is not None and table in SPAN_TABLES):  # a span may hold no call
            log.file_problem(table, f"has a header but no rows: a data set needs its {table}")
    if any(p.row is None for p in log.problems):  # a missing column or table: the checks below cannot run
        log.raise_if_any(str(folder))
    _fill_ccg(log, geo, "incidents", tables["incidents"])
    _fill_ccg(log, geo, "stations", tables["stations"])
    if span is None:  # a span's responses answer incidents outside it: its references are not all inside
        check_dataset(log, tables, geo)
    log.raise_if_any(str(folder))
    return Dataset(meta=_read_meta(folder), **tables)


def _for_csv(frame: pd.DataFrame) -> pd.DataFrame:
    out = frame.copy()
    for name in out.columns:
        col = out[name]
        if isinstance(col.dtype, pd.DatetimeTZDtype):
            out[name] = col.dt.strftime("%Y-%m-%dT%H:%M:%SZ").where(col.notna(), "")
        elif col.dtype == object and col.map(lambda v: isinstance(v, bool | np.bool_)).any():
            out[name] = col.map(lambda v: "" if v is None else str(int(bool(v))))
        elif name.endswith(("lat", "lon")):
            out[name] = col.round(6)
    return out


def write_dataset(ds: Dataset, folder: Path, *, fmt: str = "parquet") -> None:
    """Write ``ds`` to ``folder`` as Parquet (default) or CSV, with its ``dataset.json``."""
    if fmt not in {"parquet", "csv"}:
        msg = f"format {fmt!r} is not 'parquet' or 'csv'"
        raise ConfigError(msg)
    folder.mkdir(parents=True, exist_ok=True)
    for table in [*TABLES, *OPTIONAL_TABLES]:
        for suffix in _SUFFIXES:
            (folder / f"{table}{suffix}").unlink(missing_ok=True)
        if getattr(ds, table) is None:
            continue
        frame = ds.table(table)
        if fmt == "parquet":
            fixed = frame.copy()
            for name in fixed.columns:
                if fixed[name].dtype == object:
                    fixed[name] = (
                        fixed[name].astype("string")
                        if not _is_bool(fixed[name])
                        else fixed[name].astype("boolean")
                    )
            fixed.to_parquet(folder / f"{table}.parquet", index=False, row_group_size=ROW_GROUP_ROWS)
        else:
            _for_csv(frame).to_csv(folder / f"{table}.csv", index=False)
    meta = asdict(ds.meta)
    meta.update(meta.pop("extra"))
    (folder / "dataset.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")


def _is_bool(series: pd.Series) -> bool:
    values = series.dropna()
    return len(values) > 0 and bool(values.map(lambda v: isinstance(v, bool | np.bool_)).all())
