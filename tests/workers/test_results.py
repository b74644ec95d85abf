from __future__ import annotations

import json

import pandas as pd

from core.dispatch import read_weights
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.calls import CALL_COLUMNS
from core.study.evaluation import CallEvaluator
from core.study.experiments import CONDITIONS, calls_in
from workers.results import result_rows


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
        assert [json.dumps(r, default=str) for r in result_rows(table)] == want
    assert result_rows(pd.DataFrame()) == []
