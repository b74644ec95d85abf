"""Training mode: a session per browser tab, questions without answers, reveal, score and CSV export."""

from __future__ import annotations

import io
from typing import Any

import pandas as pd
import pytest
from dash import Dash, no_update

from core.live import training
from dashboard import ids
from dashboard.callbacks.training import export_session, pick_on_map, show_question, update_session
from tests.conftest import demo_day
from tests.dashboard.conftest import finish, serving, text, triggered

DAY = str(demo_day(1))


def start(app: Dash) -> dict[str, Any]:
    with serving(app), triggered(ids.TRAIN_START, "n_clicks"):
        session, prompt = update_session(1, 0, 0, DAY, None, None)
    assert prompt == "Preparing the calls…"
    finish(app, session["run_id"])
    return session


def test_a_session_from_question_to_score_and_csv(app: Dash, workers: None) -> None:
    session = start(app)
    assert (
        len(session["calls"]) == 3 * training.DRAW_PER_QUESTION and session["length"] == 3
    )  # more calls than questions: some offer no choice
    services = app.server.extensions["bluelight"]
    details = services.details(session["run_id"], session["calls"])
    questions = min(3, sum(training.usable(d) for d in details.values() if d is not None))
    assert questions >= 1
    with serving(app):
        for k in range(questions):
            prompt, options, value, call, vehicles, routes, reveal, _, no_dispatch, no_next, _, _, asked = (
                show_question(session, None)
            )
            assert f"Call {k + 1} of 3" in text(prompt) and value is None and routes == [] and reveal == ""
            assert not no_dispatch and no_next and len(options) >= 2 and len(call) == 1
            assert (
                " km · " in options[0]["label"] and "by the engine" in options[0]["label"]
            )  # the candidates
            labels = [f["properties"]["label"] for f in vehicles["features"]]  # each marker named on the map
            places = {tuple(f["geometry"]["coordinates"]) for f in vehicles["features"]}
            assert sorted(labels) == sorted(o["value"] for o in options) and len(places) == len(labels)
            tips = " ".join(f["properties"]["tooltip"] for f in vehicles["features"])
            assert "bid" not in tips and {f["properties"]["status"] for f in vehicles["features"]} == {
                "bidder"
            }
            chosen = options[-1]["value"]  # not necessarily the best
            with triggered(ids.TRAIN_VEHICLES_LAYER, "clickData"):
                assert pick_on_map({"properties": {"id": chosen}}) == chosen
            with triggered(ids.TRAIN_DISPATCH, "n_clicks"):
                session, _ = update_session(1, 1, 0, DAY, chosen, session, None, asked - 7)
            *_, reveal, score, no_dispatch, no_next, viewport, _, _ = show_question(session, None)
            row = session["answers"][-1]
            assert 7 <= row["decision_s"] < 60 and viewport is no_update  # timed; the reveal keeps the zoom
            assert row["chosen_vehicle"] == chosen and row["lost_s"] >= 0  # the auction picks the fastest
            assert row["auction_vehicle"] in text(reveal) and f"{k + 1} of 3 calls answered" in text(score)
            assert "the corrected estimator" in text(
                reveal
            )  # the staffed fleet when the historical vehicle went
            assert no_dispatch and not no_next
            with triggered(ids.TRAIN_DISPATCH, "n_clicks"):  # a second click on Dispatch changes nothing
                assert update_session(1, 2, 0, DAY, chosen, session) == (no_update, no_update)
            with triggered(ids.TRAIN_NEXT, "n_clicks"):
                session, _ = update_session(1, 1, 1, DAY, None, session)
        assert "Session complete" in text(show_question(session, None)[0])
    csv = pd.read_csv(io.StringIO(export_session(1, session)["content"]))
    assert len(csv) == questions and csv["lost_s"].sum() == pytest.approx(
        sum(a["lost_s"] for a in session["answers"])
    )
    assert {
        "chosen_vehicle",
        "auction_vehicle",
        "historical_vehicle",
        "chosen_s",
        "auction_s",
        "historical_s",
    } <= set(csv)


def test_trainees_get_their_own_sessions(app: Dash, workers: None) -> None:
    a, b = start(app), start(app)
    assert a["id"] != b["id"]  # seeded apart: each tab draws its own calls
    with serving(app):
        first = show_question(a, None)[1][0]["value"]
        with triggered(ids.TRAIN_DISPATCH, "n_clicks"):
            answered, _ = update_session(1, 1, 0, DAY, first, a)
    assert answered["answers"] and not b["answers"] and not a["answers"]  # sessions are values, never shared
    assert export_session(1, b) is no_update  # nothing to export yet


def test_whatever_the_map_sends_picks_a_vehicle_id_or_nothing() -> None:
    from dash import no_update

    from dashboard.callbacks.training import pick_on_map

    assert pick_on_map({"properties": {"id": "A1"}}) == "A1"
    for junk in (None, [], "x", {"properties": "x"}, {"properties": {"id": {"a": 1}}}):
        assert pick_on_map(junk) is no_update
