"""The experiments page's closed-loop comparison, through the real workers, its callbacks called directly."""

from __future__ import annotations

from dash import Dash, dcc, no_update

from dashboard import ids
from dashboard.callbacks.comparison import poll_comparison, submit_comparison
from tests.dashboard.conftest import find, finish, serving, text, triggered


def test_a_comparison_runs_in_a_worker_and_shows_its_effects(app: Dash, workers: None) -> None:
    with serving(app), triggered(ids.CMP_BUTTON, "n_clicks"):
        run, message = submit_comparison(1, ["surge"], ["closest", "ssi/60s"], 2)
    assert "4 closed-loop runs" in message
    finish(app, run["run_id"])
    with serving(app):
        shown, message = poll_comparison(1, run, None)
        again = poll_comparison(2, run, shown)
    assert message == "Comparison done." and again == (no_update, no_update)
    words = text(shown)
    assert (
        "surge (1 Jan)" in words
        and "closest" in words
        and "ssi/60s" in words
        and "A within 8 min (pp)" in words
    )
    (graph,) = find(shown, dcc.Graph)
    assert (
        "SYNTHETIC" in graph.figure.layout.title.text and len(graph.figure.data) == 4
    )  # four KPIs, one case
    # the same choices again are the same run, not a second one
    with serving(app), triggered(ids.CMP_BUTTON, "n_clicks"):
        assert submit_comparison(2, ["surge"], ["closest", "ssi/60s"], 2)[0] == run


def test_bad_comparison_choices_are_a_message_and_queue_nothing(app: Dash) -> None:
    for cases, configs, seeds, message in (
        (["surge"], ["closest"], 1, "a CI needs 2 at least"),
        (["surge"], ["closest"], "3", "Seeds must be a whole number"),
        (["monday"], ["closest"], 3, "unknown or no cases ['monday']"),
        (["surge"], ["psi"], 3, "psi needs decision epochs"),
        ([], ["closest"], 3, "unknown or no cases"),
        (["surge"], [{"mechanism": "ssi"}], 3, "Choose cases and configurations"),
    ):
        with serving(app), triggered(ids.CMP_BUTTON, "n_clicks"):
            run, said = submit_comparison(1, cases, configs, seeds)
        assert run is no_update and message in said, said
    with serving(app):
        assert poll_comparison(1, {"run_id": 7}, None) == (no_update, no_update)  # a malformed store
        assert poll_comparison(1, None, None) == (no_update, no_update)
