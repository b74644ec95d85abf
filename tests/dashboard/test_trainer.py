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
