"""Each incident's first allocation, first sent and first arrival, against the pandas definitions they replace.

The functions group responses by one factorisation of the incident ids (:func:`core.records.incidents.incident_codes`)
instead of grouping by the id strings; whatever the ids, ties and gaps, the rows chosen must be the same.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from core.records.incidents import as_text, first_allocation, first_arrived, first_row_of, first_sent

T0 = pd.Timestamp("2016-03-01 08:00", tz="UTC")

response = st.tuples(
    st.sampled_from(
        ["C1", "C2", "C10", "c1", "", None]
    ),  # None: no incident id (only unvalidated data has one)
    st.integers(0, 5),  # dispatch, in half seconds: two in one second are one allocation
    st.one_of(st.none(), st.integers(0, 4)),  # arrival, minutes after the dispatch; None: stood down
    st.one_of(st.none(), st.booleans()),  # first_responder
)


def frame(rows: list[tuple[str | None, int, int | None, bool | None]]) -> pd.DataFrame:
    dispatch = [T0 + pd.Timedelta(seconds=half / 2) for _, half, _, _ in rows]
    arrival = [
        None if r[2] is None else d + pd.Timedelta(minutes=r[2]) for d, r in zip(dispatch, rows, strict=True)
    ]
    return pd.DataFrame(
        {
            "incident_id": pd.Series([r[0] for r in rows], dtype=object),
            "vehicle_id": [f"V{k}" for k in range(len(rows))],
            "dispatch_time": pd.Series(dispatch, dtype="datetime64[ns, UTC]"),
            "arrival_time": pd.Series(arrival, dtype="datetime64[ns, UTC]"),
            "first_responder": pd.Series([r[3] for r in rows], dtype=object),
        }
    )


def by_strings_first_allocation(responses: pd.DataFrame) -> np.ndarray:
    """The definition: sent in the incident's earliest dispatch second (a groupby by the id strings)."""
    second = responses["dispatch_time"].astype("int64") // 10**9
    first = second.groupby(responses["incident_id"]).transform("min")
    return (second == first).to_numpy()


def by_strings_first_of_each(responses: pd.DataFrame, keys: list[np.ndarray]) -> pd.DataFrame:
    ordered = responses.iloc[np.lexsort(keys)]
    return ordered[~ordered["incident_id"].duplicated(keep="first").to_numpy()]


def tie_keys(responses: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    not_flagged = (~responses["first_responder"].fillna(False).astype(bool)).to_numpy()
    arrival = responses["arrival_time"].astype("int64").to_numpy().copy()
    arrival[responses["arrival_time"].isna().to_numpy()] = np.iinfo(np.int64).max
    return not_flagged, arrival, responses["dispatch_time"].astype("int64").to_numpy()


@settings(max_examples=300, deadline=None)
@given(st.lists(response, max_size=14))
def test_the_first_responses_are_those_grouping_by_id_strings_gives(
    rows: list[tuple[str | None, int, int | None, bool | None]],
) -> None:
    responses = frame(rows)
    not_flagged, arrival, dispatch = tie_keys(responses)
    second = dispatch // 10**9
    has_id = responses["incident_id"].notna().to_numpy()
    # a response without an incident id belongs to no allocation (groupby drops missing keys)
    assert (first_allocation(responses) == (by_strings_first_allocation(responses) & has_id)).all()
    sent = by_strings_first_of_each(responses, [arrival, not_flagged, dispatch])
    pd.testing.assert_frame_equal(first_sent(responses), sent)
    if responses["arrival_time"].notna().any():  # the corrected estimator refuses responses that never arrive
        arrived = by_strings_first_of_each(responses, [not_flagged, arrival, second])
        pd.testing.assert_frame_equal(first_arrived(responses), arrived)
    # the evaluator's numbering (rows of an incidents table) picks the same rows
    table = ["C10", "C1", "C2"]
    rows_of = first_row_of(as_text(responses["incident_id"].fillna("")), table)
    known = rows_of >= 0
    expected = by_strings_first_allocation(responses) & known
    assert (first_allocation(responses, rows_of)[known] == expected[known]).all()
