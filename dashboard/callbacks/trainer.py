"""Training classes: a trainee's session copied under a class code, and the trainer's page that follows them."""

from __future__ import annotations

import math
import secrets
from html import escape as html_escape
from typing import Any

import pandas as pd
from dash import Input, Output, State, ctx, dcc, html, no_update
from redis.exceptions import RedisError

from core.errors import BluelightError
from core.live import training
from core.records.geography import area_ccgs
from dashboard import ids
from dashboard.access import signed_in
from dashboard.layout.map import DATA_ATTRIBUTION
from dashboard.layout.replay import area_options
from dashboard.layout.review import seconds
from dashboard.registry import callback
from dashboard.services import services, user_message
from workers import classes

__all__ = [
    "class_debrief",
    "class_table",
    "export_class",
    "export_debrief",
    "new_class_code",
    "share_session",
]


@callback(
    Output(ids.TRAIN_SHARED, "children"),
    Input(ids.TRAIN_SESSION, "data"),
    Input(ids.TRAIN_CLASS, "value"),
    Input(ids.TRAIN_NAME, "value"),
    prevent_initial_call=True,
)
def share_session(raw: object, code: str | None, name: str | None) -> str:
    """With a class code and a name, keep a copy of the trainee's session where the trainer sees it.

    Signed in, a trainee is the user's own name whatever is typed: nobody writes over another trainee's answers.
    """
    who = signed_in()
    name = who.name if who is not None else name
    if not code and not name:
        return ""
    s = services()
    try:
        found, trainee = classes.check_code(s.conn, code), classes.check_trainee(name)
        if not raw:
            return f"Joined class {found} as {trainee}: start a session."
        classes.save_session(s.conn, found, trainee, training.parse_session(raw))
    except (RedisError, BluelightError) as err:
        return user_message(err, s.redis_url)
    return f"Class {found}: your trainer sees your scores as {trainee}."


@callback(
    Output(ids.TRAINER_CODE, "value"),
    Output(ids.TRAINER_MESSAGE, "children"),
    Input(ids.TRAINER_NEW, "n_clicks"),
    State(ids.TRAINER_DATE, "date"),
    State(ids.TRAINER_AREA, "value"),
    State(ids.TRAINER_CATEGORIES, "value"),
    State(ids.TRAINER_LENGTH, "value"),
    State(ids.TRAINER_SEED, "value"),
    prevent_initial_call=True,
    role="trainer",
)
def new_class_code(
    _n: int,
    day: str | None = None,
    area: str | None = None,
    categories: list[str] | None = None,
    length: int | None = None,
    seed: int | None = None,
) -> tuple[Any, str]:
    """A new class code to give the trainees; with a day, the class's calls are set (the same for every trainee)."""
    s = services()
    try:
        plan = None
        if day:
            plan = training.parse_plan(
                {
                    "day": day,
                    "area": area or "",
                    "categories": categories,
                    "length": length,
                    "seed": secrets.randbelow(2**32) if seed is None else seed,
                }
            )
            calls = training.plan_calls(s.ds, plan, area_ccgs(plan["area"]))
            if not calls:
                return no_update, f"No call of {plan['day']} matches that area and those categories."
        code = classes.new_class(s.conn, plan)
    except (RedisError, BluelightError) as err:
        return no_update, user_message(err, s.redis_url)
    if plan is None:
        what = ""
    else:
        area_name = {o["value"]: o["label"] for o in area_options()}.get(plan["area"], plan["area"])
        cats = ", ".join(plan["categories"])
        what = f" {plan['length']} calls of {plan['day']}, {area_name}, {cats}, seed {plan['seed']};"
    return (
        code,
        f"Class {code} created:{what} trainees enter the code on the Training page (it expires after a week unused).",
    )


def _cell(x: float, fmt: str) -> str:
    return "–" if isinstance(x, float) and math.isnan(x) else fmt.format(x)


@callback(
    Output(ids.TRAINER_TABLE, "children"),
    Input(ids.TRAINER_POLL, "n_intervals"),
    Input(ids.TRAINER_CODE, "value"),
    role="trainer",
)
def class_table(_n: int | None, code: str | None) -> Any:
    """The class's trainees and their scores, best (least time lost) first."""
    if not code:
        return "Create a class code, or enter one."
    s = services()
    try:
        found = classes.check_code(s.conn, code)
        table = training.class_scores(classes.sessions_of(s.conn, found))
    except (RedisError, BluelightError) as err:
        return user_message(err, s.redis_url)
    if table.empty:
        return f"Class {found}: no trainee has joined yet."
    rows = [
        f"| {r['trainee']} | {r['answered']} of {r['of']} | {seconds(float(r['mean_lost_s']))} | "
        f"{_cell(float(r['matched']), '{:.0%}')} |"
        for r in table.to_dict("records")
    ]
    head = "| Trainee | Answered | Against the auction (simulated), mean | Matched the auction |\n|---|---|---|---|"
    return dcc.Markdown(f"Class {found}: {len(table)} trainee(s)\n\n{head}\n" + "\n".join(rows))


@callback(
    Output(ids.TRAINER_DOWNLOAD, "data"),
    Input(ids.TRAINER_EXPORT, "n_clicks"),
    State(ids.TRAINER_CODE, "value"),
    prevent_initial_call=True,
    role="trainer",
)
def export_class(_n: int, code: str | None) -> Any:
    """Every answer of the class as CSV, one row per trainee and call."""
    s = services()
    try:
        found = classes.check_code(s.conn, code)
        answers = training.class_answers(classes.sessions_of(s.conn, found))
    except (RedisError, BluelightError):
        return no_update
    if ctx.triggered_id != ids.TRAINER_EXPORT or answers.empty:
        return no_update
    return {
        "content": answers.to_csv(index=False),
        "filename": f"bluelight-class-{found}.csv",
        "type": "text/csv",
    }


def _debrief_table(code: str) -> pd.DataFrame:
    s = services()
    return training.debrief(classes.sessions_of(s.conn, classes.check_code(s.conn, code)))


@callback(
    Output(ids.TRAINER_DEBRIEF, "children"),
    Input(ids.TRAINER_POLL, "n_intervals"),
    Input(ids.TRAINER_CODE, "value"),
    role="trainer",
)
def class_debrief(_n: int | None, code: str | None) -> Any:
    """The class call by call: each trainee's choice beside the auction's, against it (simulated), and their time."""
    if not code:
        return ""
    s = services()
    try:
        table = _debrief_table(code)
    except (RedisError, BluelightError) as err:
        return user_message(err, s.redis_url)
    if table.empty:
        return "No answer yet: the debrief fills in as the trainees answer."
    return [_question(q, rows) for q, rows in table.groupby("question", sort=True)]


def _decision(rows: pd.DataFrame) -> str:
    took = rows["decision_s"].dropna().astype(float)
    if took.empty:
        return "decision times: not recorded"
    return f"decision times: median {took.median():.0f} s, {took.min():.0f}-{took.max():.0f} s"


def _took(x: Any) -> str:
    return "–" if x is None or pd.isna(x) else f"{float(x):.0f} s"


def _question(q: Any, rows: pd.DataFrame) -> html.Div:
    first = rows.iloc[0]
    when = pd.Timestamp(first["call_time"]).tz_convert("Europe/London").strftime("%H:%M:%S")
    matched = int(rows["matched_auction"].sum())
    head = (
        f"Call {q}: {first['incident_id']} · {first['category']} at {when} · the auction sent "
        f"{first['auction_vehicle']}, the dispatcher of the day {first['historical_vehicle'] or 'none'} · "
        f"{matched} of {len(rows)} chose the auction's vehicle · {_decision(rows)}"
    )
    lines = [
        f"| {r['trainee']} | {r['chosen_vehicle']} | {seconds(float(r['against_auction_s']))} | "
        f"{_took(r['decision_s'])} |"
        for r in rows.to_dict("records")
    ]
    table = "| Trainee | Sent | Against the auction (simulated) | Took |\n|---|---|---|---|\n" + "\n".join(
        lines
    )
    return html.Div([html.H4(head), dcc.Markdown(table)], className="debrief-call")


@callback(
    Output(ids.TRAINER_DEBRIEF_DOWNLOAD, "data"),
    Input(ids.TRAINER_DEBRIEF_EXPORT, "n_clicks"),
    State(ids.TRAINER_CODE, "value"),
    prevent_initial_call=True,
    role="trainer",
)
def export_debrief(_n: int, code: str | None) -> Any:
    """The debrief as one HTML page to print or hand out (SYNTHETIC data says so)."""
    s = services()
    try:
        table = _debrief_table(code or "")
    except (RedisError, BluelightError):
        return no_update
    if table.empty:
        return no_update
    synthetic = " (SYNTHETIC DATA: no real call or patient)" if s.ds.meta.synthetic else ""
    body = table.to_html(index=False, na_rep="–", float_format=lambda x: f"{x:,.1f}", escape=True)
    page = (
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>Bluelight class {html_escape(str(code))} debrief</title>"
        "<style>body{font-family:system-ui,sans-serif;margin:2rem}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}@media print{body{margin:0}}</style></head><body>"
        f"<h1>Class {html_escape(str(code))}: debrief{html_escape(synthetic)}</h1>"
        f"<p>Data: {html_escape(s.ds.meta.label)}. Against the auction: the trainee's vehicle's simulated travel time "
        "minus the auction's (the routing engine's times, not observed drives). Decision time: from the question "
        "shown to the vehicle dispatched.</p>"
        f"{body}<p><small>{DATA_ATTRIBUTION}</small></p></body></html>"
    )
    return {"content": page, "filename": f"bluelight-class-{code}-debrief.html", "type": "text/html"}
