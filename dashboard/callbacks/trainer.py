"""Training classes: a trainee's session copied under a class code, and the trainer's page that follows them."""

from __future__ import annotations

import math
from typing import Any

from dash import Input, Output, State, ctx, dcc, no_update
from redis.exceptions import RedisError

from core.errors import BluelightError
from core.live import training
from dashboard import ids
from dashboard.access import signed_in
from dashboard.layout.review import seconds
from dashboard.registry import callback
from dashboard.services import services, user_message
from workers import classes

__all__ = ["class_table", "export_class", "new_class_code", "share_session"]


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
    prevent_initial_call=True,
    role="trainer",
)
def new_class_code(_n: int) -> tuple[Any, str]:
    """A new class code to give the trainees."""
    s = services()
    try:
        code = classes.new_class(s.conn)
    except (RedisError, BluelightError) as err:
        return no_update, user_message(err, s.redis_url)
    return (
        code,
        f"Class {code} created: trainees enter it on the Training page (it expires after a week unused).",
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
    head = "| Trainee | Answered | Mean time lost | Matched the auction |\n|---|---|---|---|"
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
