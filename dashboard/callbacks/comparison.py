"""The experiments page's closed-loop comparison: submit it to the workers, follow it, show its figure and table."""

from __future__ import annotations

from typing import Any

import pandas as pd
from dash import Input, Output, State, dcc, html, no_update
from redis.exceptions import RedisError

from core.closed_loop.comparison import SHOWN, effect_texts
from core.errors import BluelightError
from dashboard import ids
from dashboard.figures import comparison_figure
from dashboard.registry import callback
from dashboard.services import services, user_message

__all__ = ["comparison_table", "poll_comparison", "submit_comparison"]


@callback(
    Output(ids.CMP_RUN, "data"),
    Output(ids.CMP_MESSAGE, "children"),
    Input(ids.CMP_BUTTON, "n_clicks"),
    State(ids.CMP_CASES, "value"),
    State(ids.CMP_CONFIGS, "value"),
    State(ids.CMP_SEEDS, "value"),
    prevent_initial_call=True,
)
def submit_comparison(_n: int, cases: Any, configs: Any, seeds: Any) -> tuple[Any, str]:
    """Enqueue the chosen comparison, a job per case and seed (the same choices: the same run); bad ones: a message."""
    if not (
        isinstance(cases, list)
        and isinstance(configs, list)
        and all(isinstance(x, str) for x in cases + configs)
    ):
        return no_update, "Choose cases and configurations from the lists."
    if not (isinstance(seeds, int) and not isinstance(seeds, bool)):
        return no_update, f"Seeds must be a whole number from 2 to 20 (got {seeds!r})."
    s = services()
    try:
        run = s.submit_comparison(cases, configs, seeds)
    except (BluelightError, RedisError) as err:
        return no_update, user_message(err, s.redis_url)
    runs = len(cases) * len(configs) * seeds
    return {"run_id": run.run_id}, (
        f"Comparison queued: {runs} closed-loop runs, and as many historical ones, in {len(run.job_ids)} jobs."
    )


@callback(
    Output(ids.CMP_RESULT, "children"),
    Output(ids.CMP_MESSAGE, "children", allow_duplicate=True),
    Input(ids.EXP_POLL, "n_intervals"),
    State(ids.CMP_RUN, "data"),
    State(ids.CMP_RESULT, "children"),
    prevent_initial_call=True,
)
def poll_comparison(_n: int, run: Any, shown: Any) -> tuple[Any, Any]:
    """Once the run is done, its figure and table (once); a failure's reason as a message."""
    if not isinstance(run, dict) or not isinstance(run.get("run_id"), str) or shown:
        return no_update, no_update
    s = services()
    try:
        progress = s.progress(run["run_id"])
        table = s.comparison(run["run_id"]) if progress.complete else None
    except (BluelightError, RedisError) as err:
        return no_update, user_message(err, s.redis_url)
    if progress.failures:
        return no_update, "The comparison failed: " + "; ".join(progress.failures.values())
    if table is None:
        return no_update, no_update
    return [dcc.Graph(figure=comparison_figure(table)), comparison_table(table)], "Comparison done."


def comparison_table(table: pd.DataFrame) -> html.Table:
    """Each case's configurations as rows: the Category A and lower-category effects with their CIs, and moves."""
    head = html.Tr([html.Th(h) for h in ("case", "configuration", *SHOWN, "relocations a run")])
    rows = [head]
    for (case, config), group in table.groupby(["case", "config"], sort=False):
        cells = effect_texts(group)
        rows.append(
            html.Tr(
                [
                    html.Td(str(case)),
                    html.Td(str(config)),
                    *map(html.Td, cells),
                    html.Td(f"{float(group['relocations'].iloc[0]):,.0f}"),
                ]
            )
        )
    return html.Table(rows, className="results")
