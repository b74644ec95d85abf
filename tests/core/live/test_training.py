"""Training sessions as plain data: drawing calls, skipping calls without a choice, scoring against the auction."""

from __future__ import annotations

import json
import math
from datetime import date
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.errors import DataError
from core.live import training
from core.live.training import new_session, parse_session
from core.records.categories import CATEGORY_A
from core.records.incidents import Dataset
from tests.conftest import demo_day


def detail(iid: str, bidders: list[tuple[str, float]], winner: str | None) -> dict[str, Any]:
    return {
        "incident_id": iid,
        "call_time": "2016-01-05T08:00:00+00:00",
        "category": "red2",
        "factors": ["travel_time", "workload"],
        "bidders": [{"vehicle_id": v, "values": [t, 0.0]} for v, t in bidders],
        "winner": None if winner is None else {"vehicle_id": winner, "travel_s": dict(bidders)[winner]},
        "historical": {"vehicle_id": "H", "travel_s": 500.0},
    }


def test_drawn_calls_are_category_a_of_the_day_in_order_and_seeded(demo: Dataset) -> None:
    day = demo_day(1)
    a = training.draw_calls(demo, day, 12, seed=7)
    assert a == training.draw_calls(demo, day, 12, seed=7) != training.draw_calls(demo, day, 12, seed=8)
    calls = demo.incidents.set_index("incident_id").loc[a]
    assert len(a) == 12 and calls["category"].isin([c.value for c in CATEGORY_A]).all()
    assert calls["call_time"].is_monotonic_increasing
    assert (calls["call_time"].dt.date == day).all()


def test_a_session_skips_calls_without_a_choice_and_scores_time_lost() -> None:
    s = training.new_session("s1", date(2016, 1, 5), ["a", "b", "c", "d"], "run", length=2)
    details = {
        "a": detail("a", [("V1", 300.0)], "V1"),  # one vehicle: no choice
        "b": detail("b", [("V1", 300.0), ("V2", 200.0)], "V2"),
        "c": None,  # still pending
        "d": detail("d", [("V3", 100.0), ("V4", 150.0)], "V3"),
    }
    current, skipped = training.current_call(s, details)
    assert (current, skipped) == ("b", ["a"])
    s = training.answer(s, details["b"], "V1")
    assert s["revealed"] == "b" and s["answers"][0]["lost_s"] == pytest.approx(100.0)
    assert s["answers"][0]["historical_s"] == 500.0 and not s["answers"][0]["matched_auction"]
    assert training.current_call(s, details) == (None, ["a"])  # waits for the pending call
    details["c"] = detail("c", [("V5", 90.0), ("V6", 80.0)], "V6")
    current, _ = training.current_call(s, details)
    s = training.answer({**s, "revealed": None}, details[current], "V6")
    assert training.score(s) == {"answered": 2, "lost_s": 100.0, "mean_lost_s": 50.0, "matched": 0.5}
    assert training.current_call(s, details) == (None, [])  # the session is over


def test_a_vehicle_that_was_not_idle_nearby_is_refused() -> None:
    s = training.new_session("s1", date(2016, 1, 5), ["b"], "run", length=1)
    with pytest.raises(ValueError, match="not idle near call b"):
        training.answer(s, detail("b", [("V1", 1.0), ("V2", 2.0)], "V1"), "V9")
    assert math.isnan(training.score(s)["mean_lost_s"])


@given(
    raw=st.recursive(
        st.none() | st.booleans() | st.integers() | st.text(max_size=6),
        lambda inner: (
            st.lists(inner, max_size=3)
            | st.dictionaries(
                st.sampled_from(
                    ["id", "day", "run_id", "calls", "length", "answers", "skipped", "revealed", "x"]
                ),
                inner,
                max_size=9,
            )
        ),
        max_leaves=10,
    )
)
def test_whatever_the_browser_sends_back_is_a_session_or_our_error(raw: object) -> None:
    try:
        session = parse_session(raw)
    except DataError as err:
        assert "start a new session" in str(err)
        return
    assert isinstance(session["calls"], list) and isinstance(session["length"], int)


def test_a_session_survives_its_round_trip_through_json() -> None:
    session = new_session("abc", date(2016, 1, 5), ["I1", "I2"], "r1", 2)
    assert parse_session(json.loads(json.dumps(session))) == session


def test_a_class_plan_is_checked_and_draws_the_same_calls_every_time(demo: Dataset) -> None:
    good = {"day": str(demo_day(1)), "area": "", "categories": ["red2", "red1"], "length": 3, "seed": 7}
    plan = training.parse_plan(good)
    assert plan["categories"] == ["red1", "red2"]
    for bad, word in (
        ({**good, "day": "soon"}, "day"),
        ({**good, "categories": []}, "categories"),
        ({**good, "length": 0}, "number of calls"),
        ({**good, "length": True}, "number of calls"),
        ({**good, "seed": -1}, "seed"),
        ({**good, "area": 3}, "area"),
        ("plan", "not an object"),
    ):
        with pytest.raises(DataError, match=word):
            training.parse_plan(bad)
    calls = training.plan_calls(demo, plan, None)
    assert calls == training.plan_calls(demo, plan, None) and len(calls) == 3 * training.DRAW_PER_QUESTION
    other = training.plan_calls(demo, {**plan, "seed": 8}, None)
    assert other != calls
    haringey = training.plan_calls(demo, plan, ["haringey"])
    incidents = demo.incidents.set_index("incident_id")
    assert set(incidents.loc[haringey, "ccg"]) == {"haringey"}


def test_the_debrief_lists_each_call_with_every_trainees_choice_in_the_order_asked() -> None:
    def answered(iid: str, at: str, chosen: str, lost: float, took: float | None) -> training.Answer:
        return {
            "incident_id": iid,
            "call_time": at,
            "category": "red1",
            "chosen_vehicle": chosen,
            "chosen_s": 100 + lost,
            "auction_vehicle": "A",
            "auction_s": 100.0,
            "historical_vehicle": "H",
            "historical_s": 150.0,
            "lost_s": lost,
            "matched_auction": chosen == "A",
            "decision_s": took,
        }

    base = training.new_session("s", date(2016, 4, 5), ["I1", "I2"], "r", 2)
    ann = {
        **base,
        "answers": [
            answered("I1", "2016-04-05T08:00:00+00:00", "A", 0, 4.0),
            answered("I2", "2016-04-05T09:00:00+00:00", "B", 30, 9.0),
        ],
    }
    ben = {**base, "answers": [answered("I1", "2016-04-05T08:00:00+00:00", "C", 12, None)]}
    table = training.debrief({"Ben": ben, "Ann": ann})
    assert table["question"].tolist() == [1, 1, 2] and table["trainee"].tolist() == ["Ann", "Ben", "Ann"]
    assert table["against_auction_s"].tolist() == [0, 12, 30] and table["decision_s"].isna().tolist() == [
        False,
        True,
        False,
    ]
    assert training.debrief({}).empty
