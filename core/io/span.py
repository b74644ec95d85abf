"""Choosing the rows of the record that a span of time needs, so that a worker reads a month, not the year.

What ``[lo, hi]`` holds (:func:`span_rows`): the incidents called in it, the responses under way in it (sent by
``hi``, cleared at ``lo`` or later, or never), the shifts and breaks that overlap it; the other tables are small
and read whole. A response under way may answer an incident called before ``lo``, so a span's incidents are not
all that its responses answer; :mod:`core.study.span` says how wide a margin gives each call all its responses.

From Parquet whose times are typed, only those rows are decoded: a row group whose statistics rule it out is
skipped (:func:`core.io.dataset.write_dataset` writes small row groups). Otherwise the whole table is parsed and
the same rows chosen by the same expressions (:func:`parsed_source`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as pads

__all__ = ["SPAN_TABLES", "file_source", "parsed_source", "span_rows"]

SPAN_TABLES = {
    "incidents": ("incident_id", "call_time"),
    "responses": ("incident_id", "dispatch_time", "clear_time"),
    "shifts": ("start_time", "end_time"),
    "breaks": ("start_time", "end_time"),
}
"""The tables cut to a span, and the columns that choose their rows."""

_ROW = "__row"


def file_source(path: Path, table: str) -> pads.Dataset | None:
    """A Parquet file as a source whose rows are chosen as they are decoded.

    None where its choosing columns are not typed times: they are then parsed first (:func:`parsed_source`).
    """
    if path.suffix != ".parquet":
        return None
    source = pads.dataset(path, format="parquet")
    for name in SPAN_TABLES[table]:
        if name.endswith("_time") and (
            name not in source.schema.names or not pa.types.is_timestamp(source.schema.field(name).type)
        ):
            return None
    return source


def parsed_source(frame: pd.DataFrame, table: str) -> pads.Dataset:
    """A parsed table's choosing columns, with each row's position (column ``__row``), as a source."""
    columns = {name: frame[name] for name in SPAN_TABLES[table]}
    columns[_ROW] = pd.Series(np.arange(len(frame)), index=frame.index)
    return pads.dataset(pa.Table.from_pandas(pd.DataFrame(columns), preserve_index=False))


def span_rows(
    sources: dict[str, pads.Dataset], lo: pd.Timestamp, hi: pd.Timestamp, calls: list[str] | None = None
) -> dict[str, pa.Table]:
    """The rows of each of ``sources`` (tables of :data:`SPAN_TABLES`) that ``[lo, hi]`` needs, in file order.

    ``calls``: only these of its incidents (a worker's job: every response under way is still read). A source made
    by :func:`parsed_source` gives its rows' positions (column ``__row``), a file's source the rows.
    """
    t_lo, t_hi = (pa.scalar(pd.Timestamp(t).value, pa.timestamp("ns", "UTC")) for t in (lo, hi))
    field = pc.field
    chosen = {
        "incidents": (field("call_time") >= t_lo) & (field("call_time") <= t_hi),
        "responses": (field("dispatch_time") <= t_hi)
        & ((field("clear_time") >= t_lo) | field("clear_time").is_null()),
        "shifts": (field("start_time") <= t_hi) & (field("end_time") >= t_lo),
    }
    chosen["breaks"] = chosen["shifts"]
    if calls is not None:
        chosen["incidents"] &= field("incident_id").isin(pa.array(calls, pa.string()))
    return {table: source.to_table(filter=chosen[table]) for table, source in sources.items()}
