from __future__ import annotations

import json
import math
from typing import Any

import pandas as pd
from hypothesis import given
from hypothesis import strategies as st

from core.dispatch import read_weights
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.calls import CALL_COLUMNS
from core.study.evaluation import CallEvaluator
from core.study.experiments import CONDITIONS, calls_in
from workers.results import result_json


def test_a_tables_rows_are_stored_as_the_calls_own_records_are(demo: Dataset, engine: RoutingEngine) -> None:
    """A job stores rows made from the calls table; byte for byte the JSON of each call's record, for the study's
    auction (made as columns) and another (made from the records), with and without bidders or a vehicle sent."""
    ids = calls_in(demo, CONDITIONS["1W-nC"])["incident_id"].tolist()[::40]
    ids += sorted(set(demo.incidents["incident_id"]) - set(demo.responses["incident_id"]))[:10]
    study = CallEvaluator(demo, engine)
    for ev in (study, CallEvaluator(demo, engine, weights=read_weights("balanced"), idle=study.idle)):
        table = ev.evaluate_many(ids)
        assert table["n_bidders"].eq(0).any() and table["winner_vehicle"].isna().any()
        assert table["historical_vehicle"].isna().any()
        want = [  # each call's row as plain Python values, from its evaluation's own fields
            json.dumps(
                {**{c: getattr(e, c) for c in CALL_COLUMNS}, "call_time": str(e.call_time)}, default=str
            )
            for e in ev.evaluate_batch(ids)
        ]
        stored = result_json(table)
        assert list(stored) == table["incident_id"].tolist() and list(stored.values()) == want
    assert result_json(pd.DataFrame()) == {}


def _one_dict_a_row(calls: pd.DataFrame) -> list[str]:
    """The plain way: a dict per row, ``json.dumps`` of each (what :func:`result_json` must equal)."""
    rows = []
    for row in calls.to_dict(orient="records"):
        plain = {}
        for name, v in row.items():
            if name == "call_time":
                plain[name] = str(v)
            elif calls[name].dtype.kind in "biuf":
                plain[name] = v
            else:
                plain[name] = None if v is None or v != v else v
        rows.append(json.dumps(plain, default=str))
    return rows


texts = st.one_of(st.none(), st.just(float("nan")), st.text(max_size=12))
numbers = st.floats(allow_nan=True, allow_infinity=True)


@given(
    st.lists(
        st.tuples(
            st.text(min_size=1, max_size=8), numbers, st.integers(-(2**62), 2**62), st.booleans(), texts
        ),
        min_size=1,
        max_size=20,
        unique_by=lambda r: r[0],
    ),
    st.sampled_from(["2016-04-04T08:00:00Z", "2016-04-04T08:00:00.25Z", "2016-04-04T09:00:00+01:00"]),
)
def test_any_table_is_stored_as_a_dict_a_row_would_be(rows: list[tuple[Any, ...]], when: str) -> None:
    """Texts with quotes, commas, ", " and any character, NaN and infinite times, huge counts, flags, missing texts;
    call times in whole seconds of UTC (numpy's path), with a fraction, or in London time."""
    calls = pd.DataFrame(rows, columns=["incident_id", "winner_travel_s", "n_bidders", "different", "ccg"])
    stamp = pd.Timestamp(when)
    calls.insert(1, "call_time", stamp.tz_convert("Europe/London") if "+01" in when else stamp)
    calls["call_time"] += pd.to_timedelta(range(len(calls)), unit="s")
    stored = result_json(calls)
    assert list(stored.values()) == _one_dict_a_row(calls)
    assert all(json.loads(v)["incident_id"] == k for k, v in stored.items())
    assert all(
        math.isnan(json.loads(v)["winner_travel_s"]) == (r[1] != r[1])
        for v, r in zip(stored.values(), rows, strict=True)
    )
