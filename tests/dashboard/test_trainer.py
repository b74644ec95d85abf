"""Training classes: a trainer's code, trainees' sessions kept under it (real Redis), the trainer's live table."""

from __future__ import annotations

import io
from typing import Any

import pandas as pd
from dash import Dash

from core.live import training
from dashboard import ids
from dashboard.callbacks.trainer import class_table, export_class, new_class_code, share_session
from tests.dashboard.conftest import serving, text, triggered


def session(sid: str, lost: list[float]) -> training.Session:
    s = training.new_session(sid, pd.Timestamp("2016-01-05").date(), ["I1", "I2", "I3"], "r1", 3)
    answers: list[training.Answer] = [
        {
            "incident_id": f"I{k}",
            "call_time": "2016-01-05T08:00:00+00:00",
            "category": "red1",
            "chosen_vehicle": "A",
            "chosen_s": 100 + x,
            "auction_vehicle": "A" if x == 0 else "B",
            "auction_s": 100.0,
            "historical_vehicle": None,
            "historical_s": None,
            "lost_s": x,
            "matched_auction": x == 0,
        }
        for k, x in enumerate(lost)
    ]
    return {**s, "answers": answers}


def test_class_scores_rank_trainees_by_time_lost() -> None:
    table = training.class_scores(
        {"Bo": session("b", [30, 10]), "Al": session("a", [0, 0]), "Cy": session("c", [])}
    )
    assert table["trainee"].tolist() == ["Al", "Bo", "Cy"]
    assert table["mean_lost_s"].tolist()[:2] == [0.0, 20.0] and pd.isna(table["mean_lost_s"].iloc[2])
    assert table["answered"].tolist() == [2, 2, 0] and table["matched"].tolist()[:2] == [1.0, 0.0]
    answers = training.class_answers({"Bo": session("b", [30, 10]), "Al": session("a", [0])})
    assert answers["trainee"].tolist() == ["Al", "Bo", "Bo"] and answers["lost_s"].tolist() == [0, 30, 10]


def test_a_trainer_follows_a_class_and_exports_it(app: Dash) -> None:
    with serving(app):
        assert "Create a class code" in class_table(0, None)
        code, said = new_class_code(1)
        assert len(code) == 6 and f"Class {code} created" in said
        assert "no trainee has joined yet" in class_table(1, code)
        assert "no class" in share_session(session("x", [5]), "ZZZZZZ", "Dee")
        assert "your name" in share_session(session("x", [5]), code, "")
        assert "Joined class" in share_session(None, code.lower(), "Dee")
        assert "your trainer sees your scores as Dee" in share_session(session("d", [5, 15]), code, "Dee")
        assert "as Eve" in share_session(session("e", [0]), code, " Eve ")
        shown = text(class_table(2, code))
        assert "2 trainee(s)" in shown and shown.index("Eve") < shown.index("Dee") and "2 of 3" in shown
        assert "session" in share_session({"id": 3}, code, "Dee")  # a tab's broken session: a message
        with triggered(ids.TRAINER_EXPORT, "n_clicks"):
            csv: dict[str, Any] = export_class(1, code)
        rows = pd.read_csv(io.StringIO(csv["content"]))
        assert csv["filename"] == f"bluelight-class-{code}.csv" and len(rows) == 3
        assert sorted(rows["trainee"]) == ["Dee", "Dee", "Eve"] and set(rows["session"]) == {"d", "e"}


def test_a_class_set_by_its_trainer_asks_everyone_the_same_calls_and_is_debriefed(
    app: Dash, workers: None
) -> None:
    from dashboard.callbacks.trainer import class_debrief, export_debrief
    from dashboard.callbacks.training import show_question, update_session
    from tests.conftest import demo_day
    from tests.dashboard.conftest import finish
    from workers import classes

    day = str(demo_day(2))
    s = app.server.extensions["bluelight"]
    with serving(app):
        code, said = new_class_code(1, day, "", ["red1", "red2"], 2, 1234)
        assert f"2 calls of {day}, All London, red1, red2, seed 1234" in said
        assert classes.plan_of(s.conn, code) == {
            "day": day,
            "area": "",
            "categories": ["red1", "red2"],
            "length": 2,
            "seed": 1234,
        }
        sessions = []
        for _ in ("Ann", "Ben"):
            with triggered(ids.TRAIN_START, "n_clicks"):
                started, message = update_session(1, 0, 0, str(demo_day(0)), None, None, code, None)
            sessions.append(started)
        assert "the trainer's 2 calls" in message
        a, b = sessions
        assert a["calls"] == b["calls"] and a["run_id"] == b["run_id"] and a["day"] == day  # the class's day
        finish(app, a["run_id"])
        answered = {}
        for name, session, pick in (("Ann", a, 0), ("Ben", b, -1)):
            prompt, options, *_, asked = show_question(session, None)
            answered[name] = (text(prompt), options[pick]["value"])
            with triggered(ids.TRAIN_DISPATCH, "n_clicks"):
                done, _ = update_session(1, 1, 0, None, options[pick]["value"], session, code, asked - 3)
            assert "your trainer sees your scores as" in share_session(done, code, name)
        assert answered["Ann"][0] == answered["Ben"][0]  # the same first question for both
        debrief = text(class_debrief(1, code))
        assert "Call 1:" in debrief and "Ann" in debrief and "Ben" in debrief
        assert "of 2 chose the auction's vehicle" in debrief and "decision times: median 3 s" in debrief
        with triggered(ids.TRAINER_DEBRIEF_EXPORT, "n_clicks"):
            page = export_debrief(1, code)
        assert (
            page["filename"] == f"bluelight-class-{code}-debrief.html" and "SYNTHETIC DATA" in page["content"]
        )
        assert all(v in page["content"] for _, v in answered.values()) and "<table" in page["content"]
        assert "choose at least one" in new_class_code(1, day, "", [], 2, 1)[1]  # a plan the page got wrong
        assert "1 to 30" in new_class_code(1, day, "", ["red1"], 99, 1)[1]
