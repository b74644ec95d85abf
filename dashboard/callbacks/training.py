"""Training page callbacks: a session per browser tab (a session-storage ``dcc.Store``), scored against the auction.

The session's calls are evaluated by the workers like any replay (one run, with details); the logic of a session
(drawing calls, skipping those without a choice, scoring) is :mod:`core.live.training`.
"""

from __future__ import annotations

import math
import time
import uuid
from datetime import date
from typing import Any

import pandas as pd
from dash import Input, Output, State, ctx, html, no_update
from redis.exceptions import RedisError

from core.coords import haversine_m
from core.errors import BluelightError
from core.io.geography import load_geography
from core.live import training
from core.records.geography import area_ccgs
from core.study.call_detail import CallDetail
from dashboard import ids
from dashboard.figures import AUCTION_COLOUR, HISTORICAL_COLOUR
from dashboard.geojson import bidders_collection
from dashboard.glossary import explain
from dashboard.layout.review import detail_viewport, route_lines, seconds
from dashboard.registry import callback
from dashboard.services import services, user_message
from workers import classes

__all__ = ["export_session", "pick_on_map", "show_question", "update_session"]

EMPTY = {"type": "FeatureCollection", "features": []}


@callback(
    Output(ids.TRAIN_SESSION, "data"),
    Output(ids.TRAIN_PROMPT, "children", allow_duplicate=True),
    Input(ids.TRAIN_START, "n_clicks"),
    Input(ids.TRAIN_DISPATCH, "n_clicks"),
    Input(ids.TRAIN_NEXT, "n_clicks"),
    State(ids.TRAIN_DATE, "date"),
    State(ids.TRAIN_CHOICE, "value"),
    State(ids.TRAIN_SESSION, "data"),
    State(ids.TRAIN_CLASS, "value"),
    State(ids.TRAIN_ASKED, "data"),
    prevent_initial_call=True,
)
def update_session(
    _start: int,
    _dispatch: int,
    _next: int,
    day: str | None,
    choice: str | None,
    session: object,
    code: str | None = None,
    asked: object = None,
) -> tuple[Any, Any]:
    """New session (restart), dispatch the chosen vehicle (reveal, timed from ``asked``), or go on to the next call.

    In a class whose trainer set a plan, a new session asks the plan's calls (the same for every trainee, in the
    same order); otherwise calls of the chosen day drawn at random.
    """
    s = services()
    try:
        if ctx.triggered_id == ids.TRAIN_START and (day or code):
            plan = classes.plan_of(s.conn, classes.check_code(s.conn, code)) if code else None
            if plan is not None:
                the_day, n, seed = date.fromisoformat(plan["day"]), plan["length"], plan["seed"]
                calls = training.plan_calls(s.ds, plan, area_ccgs(plan["area"]))
                said = f"Class {code}: the trainer's {n} calls of {the_day:%-d %b %Y}. Preparing them…"
            elif day:
                seed = uuid.uuid4().int % 2**32
                the_day, n = date.fromisoformat(day[:10]), s.settings.training_calls
                calls = training.draw_calls(
                    s.ds, the_day, training.DRAW_PER_QUESTION * n, seed
                )  # some offer no choice
                said = "Preparing the calls…"
            else:
                return no_update, "Choose a day, or ask your trainer for a class with calls set."
            if not calls:
                return no_update, f"No call of {the_day} matches the class's area and categories."
            run = s.submit(calls, f"training {the_day}", detail=True)
            return training.new_session(f"{seed:08x}", the_day, calls, run.run_id, n), said
        if not session:
            return no_update, no_update
        session = training.parse_session(session)
        if (
            ctx.triggered_id == ids.TRAIN_DISPATCH
            and isinstance(choice, str)
            and choice
            and not session["revealed"]
        ):
            details = s.details(session["run_id"], session["calls"])
            current, _ = training.current_call(session, details)
            detail = details[current] if current else None
            took = (
                time.time() - asked
                if isinstance(asked, int | float) and not isinstance(asked, bool)
                else None
            )
            if detail is None:
                return no_update, no_update
            return training.answer(
                session, detail, choice, took if took is not None and took >= 0 else None
            ), no_update
        if ctx.triggered_id == ids.TRAIN_NEXT:
            return {**session, "revealed": None}, no_update
    except (RedisError, BluelightError) as err:
        return no_update, user_message(err, s.redis_url)
    return no_update, no_update


@callback(
    Output(ids.TRAIN_CHOICE, "value"), Input(ids.TRAIN_VEHICLES_LAYER, "clickData"), prevent_initial_call=True
)
def pick_on_map(feature: object) -> Any:
    """Clicking a vehicle on the map picks it (anything else the browser sends picks nothing)."""
    props = feature.get("properties") if isinstance(feature, dict) else None
    vehicle = props.get("id") if isinstance(props, dict) else None
    return vehicle if isinstance(vehicle, str) else no_update


def _score_text(session: training.Session) -> html.Div:
    sc = training.score(session)
    if not sc["answered"]:
        return html.Div(f"Session {session['id']}: no call answered yet.")
    mean = sc["mean_lost_s"]
    return html.Div(
        [
            html.P(f"Session {session['id']}: {sc['answered']} of {session['length']} calls answered."),
            html.P(f"Against the auction (simulated): {sc['lost_s']:,.0f} s in all, {mean:,.0f} s per call."),
            html.P(f"Same vehicle as the auction: {sc['matched']:.0%}."),
        ]
    )


def _reveal(detail: CallDetail, row: training.Answer) -> html.Div:
    def line(who: str, vehicle: str | None, t: float | None, colour: str) -> html.Tr:
        return html.Tr([html.Th(who, style={"color": colour}), html.Td(vehicle or "–"), html.Td(seconds(t))])

    lost = row["lost_s"]
    verdict = (
        "You chose the auction's vehicle."
        if row["matched_auction"]
        else (
            f"{lost:,.0f} s slower than the auction's choice (simulated)."
            if math.isfinite(lost)
            else "Your vehicle cannot reach the call."
        )
    )
    return html.Div(
        [
            html.H4(verdict),
            html.Table(
                [
                    html.Tr([html.Th(""), html.Th("Vehicle"), html.Th("Simulated travel")]),
                    line("You", row["chosen_vehicle"], row["chosen_s"], "#9467bd"),
                    line("Auction", row["auction_vehicle"], row["auction_s"], AUCTION_COLOUR),
                    line("Historical", row["historical_vehicle"], row["historical_s"], HISTORICAL_COLOUR),
                ],
                className="reveal-table",
            ),
            html.P(
                "The historical vehicle (the first to arrive of those sent first) bid too, from where it was sent: "
                "the fleet shown is the staffed fleet at that moment (the corrected estimator)."
                if detail.get("estimator") == "corrected"
                else "The historical vehicle may have been further away: it was sent from where it was at its "
                "dispatch time, not from among the idle vehicles shown (the study's method).",
                className="muted",
            ),
        ]
    )


def _screen(prompt: Any, **parts: Any) -> tuple[Any, ...]:
    """:func:`show_question`'s outputs in order; by default nothing to answer: no map, both buttons off, polling."""
    view = {
        "options": [],
        "choice": None,
        "call": [],
        "vehicles": EMPTY,
        "routes": [],
        "reveal": "",
        "score": no_update,
        "no_dispatch": True,
        "no_next": True,
        "viewport": no_update,
        "no_poll": False,
        "asked": no_update,
        **parts,
    }
    assert len(view) == 12, f"unknown part in {sorted(parts)}"
    return (prompt, *view.values())


@callback(
    Output(ids.TRAIN_PROMPT, "children"),
    Output(ids.TRAIN_CHOICE, "options"),
    Output(ids.TRAIN_CHOICE, "value", allow_duplicate=True),
    Output(ids.TRAIN_CALL_LAYER, "children"),
    Output(ids.TRAIN_VEHICLES_LAYER, "data"),
    Output(ids.TRAIN_ROUTES_LAYER, "children"),
    Output(ids.TRAIN_REVEAL, "children"),
    Output(ids.TRAIN_SCORE, "children"),
    Output(ids.TRAIN_DISPATCH, "disabled"),
    Output(ids.TRAIN_NEXT, "disabled"),
    Output(ids.TRAIN_MAP, "viewport"),
    Output(ids.TRAIN_POLL, "disabled"),
    Output(ids.TRAIN_ASKED, "data"),
    Input(ids.TRAIN_SESSION, "data"),
    Input(ids.TRAIN_POLL, "n_intervals"),
    prevent_initial_call="initial_duplicate",
)
def show_question(raw: object, _n: int | None) -> tuple[Any, ...]:
    """The current question (no answers shown), or the revealed answer, or why there is nothing to answer yet."""
    if not raw:
        return _screen("Choose a day and start a session.", score="No session yet.", no_poll=True)
    s = services()
    try:
        session = training.parse_session(raw)
        details = s.details(session["run_id"], session["calls"])
    except (RedisError, BluelightError) as err:
        return _screen(user_message(err, s.redis_url), no_poll=True)
    score = _score_text(session)
    if session["revealed"]:
        detail = details[session["revealed"]]
        assert detail is not None
        row = session["answers"][-1]
        incident, *routes = route_lines(detail)
        return _screen(
            f"{detail['incident_id']} · {detail['category']}",
            options=no_update,
            choice=no_update,
            call=[incident],
            vehicles=bidders_collection(detail, chosen=row["chosen_vehicle"], labelled=True),
            routes=routes,
            reveal=_reveal(detail, row),
            score=score,
            no_next=False,
            no_poll=True,  # the map stays where the question put it
        )
    current, skipped = training.current_call(session, details)
    if current is None:
        over = len(session["answers"]) >= session["length"] or all(d is not None for d in details.values())
        text = (
            "Session complete: export it, or start a new one."
            if over
            else "Preparing the calls in the workers…"
        )
        return _screen(text, score=score, no_poll=over)
    detail = details[current]
    assert detail is not None
    when = pd.Timestamp(detail["call_time"]).tz_convert("Europe/London").strftime("%H:%M:%S")
    k = detail["factors"].index("travel_time")

    def candidate(b: Any) -> str:
        km = haversine_m(detail["lat"], detail["lon"], b["lat"], b["lon"]) / 1000
        return f"{b['vehicle_id']} ({b['vehicle_type']}) · {float(km):.1f} km · {seconds(b['values'][k])} by the engine"

    options = [
        {"label": candidate(b), "value": b["vehicle_id"], "title": explain(b["vehicle_type"]) or ""}
        for b in sorted(detail["bidders"], key=lambda b: b["vehicle_id"])
    ]
    prompt = html.Div(
        [
            html.H4(
                f"Call {len(session['answers']) + 1} of {session['length']}: {detail['category']} at {when}, "
                f"{load_geography().name_of(detail['ccg'])}"
            ),
            html.P(
                f"{len(options)} idle vehicles nearby. Pick one on the map or below, then Dispatch."
                + (f" ({len(skipped)} call(s) without a choice skipped.)" if skipped else "")
            ),
        ]
    )
    return _screen(
        prompt,
        options=options,
        call=route_lines(detail)[:1],
        vehicles=bidders_collection(detail, reveal=False, labelled=True),
        score=score,
        no_dispatch=False,
        viewport=detail_viewport({**detail, "historical": None, "winner": None}),
        no_poll=True,
        asked=time.time(),
    )


@callback(
    Output(ids.TRAIN_DOWNLOAD, "data"),
    Input(ids.TRAIN_EXPORT, "n_clicks"),
    State(ids.TRAIN_SESSION, "data"),
    prevent_initial_call=True,
)
def export_session(_n: int, raw: object) -> Any:
    """The session's answers as CSV, one row per call."""
    try:
        session = training.parse_session(raw) if raw else None
    except BluelightError:
        return no_update
    if not session or not session["answers"]:
        return no_update
    csv = pd.DataFrame(session["answers"]).to_csv(index=False)
    return {"content": csv, "filename": f"bluelight-training-{session['id']}.csv", "type": "text/csv"}
