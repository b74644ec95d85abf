"""Reading tabular files with errors that name the file, the row and the field.

Rows are counted as a person sees them: ``row 1`` is the first data row, which is ``line 2`` of a CSV file
whose first line is the header. Every check raises :class:`~core.errors.DataError` on the first bad value and
stores nothing.
"""

from __future__ import annotations

import csv
import gzip
import re
import warnings
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.errors import DataError

__all__ = ["numeric_column", "read_table", "require_columns", "where"]


def where(path: Path | str, row_pos: int, field: str) -> str:
    """``'edges.csv row 3 (line 4), field 'u''`` for the 0-based data row position ``row_pos``."""
    return f"{Path(path).name} row {row_pos + 1} (line {row_pos + 2}), field '{field}'"


def read_table(path: Path) -> pd.DataFrame:
    """Read a CSV (optionally gzipped) or Parquet file as strings-as-read, so validation sees the raw text.

    A CSV row with more fields than the header is an error naming the row (pandas would otherwise take the first
    column as the index and shift every field); empty extra fields, as a trailing comma on every row leaves, are
    dropped.

    Raises
    ------
    DataError
        Naming the file, and the row where one is to blame.
    """
    if not path.exists():
        msg = f"{path}: file not found"
        raise DataError(msg)
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", pd.errors.ParserWarning)
            frame = pd.read_csv(
                path, dtype=str, keep_default_na=False, skipinitialspace=True, index_col=False
            )
    except pd.errors.ParserError as err:
        found = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(err))
        if found is None:
            msg = f"{path}: cannot be read as a table: {err}"
            raise DataError(msg) from err
        expected, line, saw = (int(g) for g in found.groups())
        msg = f"{path.name} row {line - 1} (line {line}): {saw} fields, but the header has {expected}"
        raise DataError(msg) from err
    except (ValueError, OSError, UnicodeDecodeError) as err:
        msg = f"{path}: cannot be read as a table: {err}"
        raise DataError(msg) from err
    if any(issubclass(w.category, pd.errors.ParserWarning) for w in caught):
        _refuse_extra_values(path)
    return frame


def _refuse_extra_values(path: Path) -> None:
    """Raise for the first CSV row with a value beyond the header's fields (empty extra fields are harmless)."""
    with gzip.open(path, "rt", newline="") if path.suffix == ".gz" else path.open(newline="") as f:
        rows = csv.reader(f, skipinitialspace=True)
        width = len(next(rows, []))
        for k, row in enumerate(rows, start=1):
            if len(row) > width and any(cell.strip() for cell in row[width:]):
                msg = (
                    f"{path.name} row {k} (line {k + 1}): {len(row)} fields, but the header has {width}; "
                    f"the extra value {row[width]!r} has no column"
                )
                raise DataError(msg)


def require_columns(df: pd.DataFrame, path: Path, columns: Iterable[str]) -> None:
    """Raise if any of ``columns`` is missing, naming all that are."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        msg = f"{path.name}: missing column(s) {', '.join(repr(c) for c in missing)} (has: {', '.join(df.columns)})"
        raise DataError(msg)


def numeric_column(
    df: pd.DataFrame, path: Path, field: str, *, default: float | None = None, positive: bool = False
) -> npt.NDArray[np.float64]:
    """Column ``field`` as float64; a blank cell takes ``default`` (or is an error without one)."""
    raw = df[field] if field in df.columns else pd.Series([""] * len(df), dtype=str)
    text = raw.astype(str).str.strip()
    blank = text.eq("") | raw.isna()
    values = pd.to_numeric(text.where(~blank), errors="coerce").to_numpy(dtype=float, copy=True)
    filled = np.zeros(len(values), dtype=bool)
    if default is not None:  # NaN is a valid default: "blank means derive it later"
        filled = blank.to_numpy()
        values[filled] = default
    bad = np.flatnonzero(~np.isfinite(values) & ~filled)
    if bad.size:
        i = int(bad[0])
        shown = raw.iloc[i]
        problem = "is empty" if blank.iloc[i] else f"{shown!r} is not a number"
        msg = f"{where(path, i, field)}: {problem}"
        raise DataError(msg)
    if positive:
        bad = np.flatnonzero(values <= 0)
        if bad.size:
            i = int(bad[0])
            msg = f"{where(path, i, field)}: {raw.iloc[i]!r} must be greater than zero"
            raise DataError(msg)
    return values
