"""Dispatcher training: a trainee picks a vehicle for a call, then sees the auction's and the historical choice.

A session is plain data (it lives in the trainee's browser tab, so trainees never see each other's): the calls
drawn for it, the answers so far and the call being revealed. A trainee who joins a class (a short code from the
trainer) also leaves a copy server-side, which the trainer's view reads (:func:`class_scores`). Calls come from a
day's Category A calls, drawn with a seed; a call with fewer than :data:`MIN_CHOICES` idle vehicles nearby offers
no choice and is skipped. The score is the time lost against the auction: the trainee's vehicle's simulated travel
time minus the winner's.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from datetime import date
from typing import NotRequired, TypedDict, cast

import numpy as np
import pandas as pd

from core.errors import DataError
from core.records.categories import CATEGORY_A
from core.records.incidents import Dataset
from core.study.call_detail import CallDetail, vehicle_of

__all__ = [
    "DRAW_PER_QUESTION",
    "MAX_LENGTH",
    "MIN_CHOICES",
    "Answer",
    "ClassPlan",
    "Session",
    "answer",
    "class_answers",
    "class_scores",
    "current_call",
    "debrief",
    "draw_calls",
    "new_session",
    "parse_plan",
    "parse_session",
    "plan_calls",
    "score",
    "usable",
]

MIN_CHOICES = 2
"""Idle vehicles a call needs to be worth asking about."""

DRAW_PER_QUESTION = 10
"""Calls drawn per question of a session, for the ones without a choice: in the synthetic demo week only about a
quarter of Category A calls have two idle vehicles within 20 km² (26%), so a session draws ten per question."""


class Answer(TypedDict):
    """One answered question: the trainee's vehicle beside the auction's and the historical one (seconds)."""

    incident_id: str
    call_time: str
    category: str
    chosen_vehicle: str
    chosen_s: float
    auction_vehicle: str
    auction_s: float
    historical_vehicle: str | None
    historical_s: float | None
    lost_s: float
    matched_auction: bool
    decision_s: NotRequired[float | None]
    """Seconds from the question shown to the vehicle dispatched (None: not timed, as before answers were)."""


class Session(TypedDict):
    """A training session as it lives in the trainee's browser tab (plain JSON)."""

    id: str
    day: str
    run_id: str
    calls: list[str]
    length: int
    answers: list[Answer]
    skipped: list[str]
    revealed: str | None


_SESSION_FIELDS: dict[str, type | tuple[type, ...]] = {
    "id": str,
    "day": str,
    "run_id": str,
    "calls": list,
    "length": int,
    "answers": list,
    "skipped": list,
    "revealed": (str, type(None)),
}


def parse_session(raw: object) -> Session:
    """A session as it comes back from the browser, checked: the browser may hold (or send) anything.

    Raises
    ------
    DataError
        Naming the first field that is missing or of the wrong type.
    """
    if not isinstance(raw, dict):
        msg = f"the training session is {type(raw).__name__}, not an object; start a new session"
        raise DataError(msg)
    for name, kind in _SESSION_FIELDS.items():
        if name not in raw or not isinstance(raw[name], kind) or isinstance(raw[name], bool):
            msg = f"the training session's field {name!r} is missing or malformed; start a new session"
            raise DataError(msg)
    if not all(isinstance(c, str) for c in raw["calls"]) or not all(
        isinstance(a, dict) for a in raw["answers"]
    ):
        msg = "the training session's calls or answers are malformed; start a new session"
        raise DataError(msg)
    return cast(Session, raw)


MAX_LENGTH = 30
"""The most questions a class may ask."""


class ClassPlan(TypedDict):
    """What a trainer sets for a class: every trainee answers the same calls, in the same order.

    ``area`` is a CCG slug or ``sector:NE`` ("" for all London); ``categories`` the calls asked about.
    """

    day: str
    area: str
    categories: list[str]
    length: int
    seed: int


def parse_plan(raw: object) -> ClassPlan:
    """A class plan as stored or sent by the page, checked.

    Raises
    ------
    DataError
        Naming the field that is missing or wrong.
    """
    if not isinstance(raw, dict):
        msg = "the class plan is not an object"
        raise DataError(msg)
    try:
        day = date.fromisoformat(str(raw["day"])[:10])
    except (KeyError, ValueError) as err:
        msg = "the class plan's day: a date (YYYY-MM-DD) is needed"
        raise DataError(msg) from err
    cats, length, seed = raw.get("categories"), raw.get("length"), raw.get("seed")
    if not isinstance(cats, list) or not cats or not all(isinstance(c, str) for c in cats):
        msg = "the class plan's categories: choose at least one"
        raise DataError(msg)
    if not isinstance(length, int) or isinstance(length, bool) or not 1 <= length <= MAX_LENGTH:
        msg = f"the class plan's number of calls: 1 to {MAX_LENGTH}"
        raise DataError(msg)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**32:
        msg = "the class plan's seed: a whole number from 0"
        raise DataError(msg)
    area = raw.get("area") or ""
    if not isinstance(area, str):
        msg = "the class plan's area: a CCG or a sector"
        raise DataError(msg)
    return {"day": str(day), "area": area, "categories": sorted(cats), "length": length, "seed": seed}


def plan_calls(ds: Dataset, plan: ClassPlan, ccgs: Collection[str] | None) -> list[str]:
    """The calls a class's sessions ask about (``ccgs``: the plan's area), the same for every trainee."""
    day = date.fromisoformat(plan["day"])
    return draw_calls(
        ds, day, DRAW_PER_QUESTION * plan["length"], plan["seed"], ccgs=ccgs, categories=plan["categories"]
    )


def draw_calls(
    ds: Dataset,
    day: date,
    n: int,
    seed: int,
    *,
    ccgs: Collection[str] | None = None,
    categories: Collection[str] | None = None,
) -> list[str]:
    """``n`` calls of ``day`` (by default its Category A calls anywhere) drawn with ``seed``, in call order."""
    calls = ds.calls_on(day, ccgs=ccgs, categories=categories or [c.value for c in CATEGORY_A])
    ids = calls["incident_id"].tolist()
    if len(ids) > n:
        picked = set(np.random.default_rng(seed).choice(len(ids), size=n, replace=False).tolist())
        ids = [iid for k, iid in enumerate(ids) if k in picked]
    return ids


def new_session(session_id: str, day: date, calls: list[str], run_id: str, length: int) -> Session:
    """A fresh session of ``length`` questions over ``calls`` (more than ``length``, for the ones skipped)."""
    return {
        "id": session_id,
        "day": str(day),
        "run_id": run_id,
        "calls": calls,
        "length": length,
        "answers": [],
        "skipped": [],
        "revealed": None,
    }


def usable(detail: CallDetail) -> bool:
    """Whether a call offers a real choice (and a winner to compare with)."""
    return len(detail["bidders"]) >= MIN_CHOICES and detail["winner"] is not None


def current_call(session: Session, details: dict[str, CallDetail | None]) -> tuple[str | None, list[str]]:
    """The next unanswered call (None when the session is over or its call is still pending) and newly skipped ones.

    ``details`` maps incident ids to their evaluations (None while pending).
    """
    if len(session["answers"]) >= session["length"]:
        return None, []
    done = {a["incident_id"] for a in session["answers"]} | set(session["skipped"])
    skipped: list[str] = []
    for iid in session["calls"]:
        if iid in done:
            continue
        detail = details.get(iid)
        if detail is None:
            return None, skipped
        if usable(detail):
            return iid, skipped
        skipped.append(iid)
    return None, skipped


def _travel(detail: CallDetail, vehicle_id: str) -> float:
    k = detail["factors"].index("travel_time")
    for b in detail["bidders"]:
        if b["vehicle_id"] == vehicle_id:
            v = b["values"][k]
            return float("inf") if v is None else float(v)
    msg = f"vehicle {vehicle_id!r} was not idle near call {detail['incident_id']}"
    raise DataError(msg)


def answer(session: Session, detail: CallDetail, chosen: str, decision_s: float | None = None) -> Session:
    """The session with the trainee's choice for ``detail``'s call recorded and revealed.

    ``decision_s``: how long the trainee took, from the question shown to the vehicle dispatched.
    """
    winner, hist = detail["winner"], detail["historical"]
    if winner is None or winner["travel_s"] is None:
        msg = f"call {detail['incident_id']} has no auction winner to compare the choice with"
        raise DataError(msg)
    chosen_s = _travel(detail, chosen)
    row: Answer = {
        "incident_id": detail["incident_id"],
        "call_time": detail["call_time"],
        "category": detail["category"],
        "chosen_vehicle": chosen,
        "chosen_s": chosen_s,
        "auction_vehicle": winner["vehicle_id"],
        "auction_s": winner["travel_s"],
        "historical_vehicle": vehicle_of(hist),
        "historical_s": None if hist is None else hist["travel_s"],
        "lost_s": chosen_s - winner["travel_s"],
        "matched_auction": chosen == winner["vehicle_id"],
        "decision_s": None if decision_s is None else round(float(decision_s), 1),
    }
    return {**session, "answers": [*session["answers"], row], "revealed": detail["incident_id"]}


def score(session: Session) -> dict[str, float]:
    """Questions answered, total and mean time lost against the auction (s), share matching the auction."""
    answers = pd.DataFrame(session["answers"])
    if answers.empty:
        return {"answered": 0, "lost_s": 0.0, "mean_lost_s": math.nan, "matched": math.nan}
    lost = answers["lost_s"].astype(float)
    return {
        "answered": len(answers),
        "lost_s": float(lost.sum()),
        "mean_lost_s": float(lost.mean()),
        "matched": float(answers["matched_auction"].mean()),
    }


def class_scores(sessions: Mapping[str, Session]) -> pd.DataFrame:
    """One row per trainee of a class (``sessions``: trainee -> session), best first: what a trainer watches.

    Columns ``trainee, answered, of, mean_lost_s, lost_s, matched`` (:func:`score`; ``of`` the session's length).
    """
    rows = [{"trainee": name, **score(s), "of": s["length"]} for name, s in sessions.items()]
    table = pd.DataFrame(rows, columns=["trainee", "answered", "of", "mean_lost_s", "lost_s", "matched"])
    return table.sort_values(["mean_lost_s", "trainee"], na_position="last", ignore_index=True)


def class_answers(sessions: Mapping[str, Session]) -> pd.DataFrame:
    """Every answer of a class, one row each with its trainee and session id (the trainer's CSV)."""
    rows = [
        {"trainee": name, "session": s["id"], **a}
        for name, s in sorted(sessions.items())
        for a in s["answers"]
    ]
    return pd.DataFrame(rows, columns=["trainee", "session", *Answer.__annotations__])


_DEBRIEF_COLUMNS = [
    "question",
    "incident_id",
    "call_time",
    "category",
    "trainee",
    "chosen_vehicle",
    "auction_vehicle",
    "historical_vehicle",
    "against_auction_s",
    "matched_auction",
    "decision_s",
]


def debrief(sessions: Mapping[str, Session]) -> pd.DataFrame:
    """The class call by call, in the order asked: each trainee's choice beside the auction's (the trainer's debrief).

    Columns ``question, incident_id, call_time, category, trainee, chosen_vehicle, auction_vehicle,
    historical_vehicle, against_auction_s, matched_auction, decision_s``; ``against_auction_s`` is the trainee's
    vehicle's simulated travel time minus the auction's (SIMULATED: the engine's times, not observed drives).
    """
    table = pd.DataFrame(
        [
            {
                "incident_id": a["incident_id"],
                "call_time": a["call_time"],
                "category": a["category"],
                "trainee": name,
                "chosen_vehicle": a["chosen_vehicle"],
                "auction_vehicle": a["auction_vehicle"],
                "historical_vehicle": a["historical_vehicle"],
                "against_auction_s": a["lost_s"],
                "matched_auction": a["matched_auction"],
                "decision_s": a.get("decision_s"),
            }
            for name, s in sessions.items()
            for a in s["answers"]
        ],
        columns=_DEBRIEF_COLUMNS[1:],
    )
    # a class asks its calls in call order, so the question number is the call's rank in time
    table.insert(0, "question", table["call_time"].rank(method="dense").astype("Int64"))
    return table.sort_values(["call_time", "trainee"], ignore_index=True)
