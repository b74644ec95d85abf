"""Experiments page: conditions and the engine benchmark through the workers, tables, figures and CSV."""

from __future__ import annotations

import io

import pandas as pd
from dash import Dash, dcc, html, no_update

from core.io.lfb import bundled_lfb_paths, read_lfb_records
from core.routing.engine import RoutingEngine
from core.study.evaluation import CallEvaluator
from core.study.experiments import (
    CONDITIONS,
    LFB_CONDITION,
    experiment_result,
    fastest_station_calls,
    run_experiment,
)
from core.study.negative_control import bias_for
from dashboard import ids
from dashboard.callbacks.experiments import download_results, poll_experiments, submit_experiments
from tests.dashboard.conftest import find, finish, serving, text, triggered


def test_conditions_run_in_the_workers_and_match_the_core(
    app: Dash, workers: None, engine: RoutingEngine
) -> None:
    with serving(app), triggered(ids.EXP_RUN_BUTTON, "n_clicks"):
        runs, message = submit_experiments(
            1, 0, ["1W-1C", "1M-nC"], ["blue-light", "civilian"], "ssi", 30, None
        )
    assert "1M-nC: condition 1M-nC needs 31 days" in message and "bluelight generate" in message
    assert [(e["condition"], e["engine"]) for e in runs["experiments"]] == [
        ("1W-1C", "blue-light"),
        ("1W-1C", "civilian"),
    ]
    for e in runs["experiments"]:
        finish(app, e["run_id"])
        finish(app, e["control_run_id"])  # the negative control on the same calls (synthetic data)
        finish(app, e["study_run_id"])  # and the study's method on them
    with serving(app):
        value, maximum, table, figures, failures = poll_experiments(1, runs, None)
    assert (value, maximum, failures) == ("122", "122", "")  # 2 x 30 calls twice, and 2 controls
    rows = find(table, html.Tr)
    assert len(rows) == 3 and len(find(figures, dcc.Graph)) == 2
    assert "Method bias, same calls (negative control" in text(rows[0])
    services = app.server.extensions["bluelight"]
    corrected = {"estimator": "corrected", "neighbourhood": "london"}  # the page's runs
    direct = run_experiment(
        CallEvaluator(services.ds, engine, **corrected), CONDITIONS["1W-1C"], sample=30, seed=0
    )
    assert f"{direct.comparison.mean_a_s:,.0f} s" in text(
        rows[1]
    ) and f"{direct.comparison.paired_t:.2f}" in text(rows[1])
    bias = bias_for(services.ds, engine, direct.calls["incident_id"].tolist(), seed=0, **corrected)
    c = bias.result.comparison
    assert f"{c.mean_difference_s:,.0f} s (" in text(rows[1]) and f"n {c.n:,}): " in text(rows[1])
    passes = c.mean_difference_ci95_s[0] >= -20 and c.mean_difference_ci95_s[1] <= 20
    assert ("passes" in text(rows[1])) == passes and ("not a finding" in text(rows[1])) != passes
    # each row leads with its verdict, the statistics behind a toggle
    verdicts = find(table, html.Li)
    assert len(verdicts) == 2 and " ".join(text(verdicts[0]).split()).startswith(
        "1W-1C, blue-light, ssi: On 30 "
    )
    assert f"{c.mean_difference_s:,.0f} s (95% CI" in text(verdicts[0])  # the control, in the sentence
    assert ("Not a finding" in text(verdicts[0])) == (not passes)
    assert "A gain beyond the method's bias" not in text(verdicts[0]) or passes
    assert find(table, html.Details) and rows[0] in find(find(table, html.Details)[0], html.Tr)
    # the study's method on the same calls, beside; the engine's error carried into the expected real gain
    study = CallEvaluator(services.ds, engine).evaluate_many(direct.calls["incident_id"].tolist())
    gain = (study["historical_travel_s"] - study["winner_travel_s"])[study["n_bidders"] > 0]
    assert f"{gain.mean():,.0f} s (" in text(rows[1]) and f"n {len(gain):,})" in text(rows[1])
    assert "Expected real gain" in text(rows[0]) and "The study's method, same calls" in text(rows[0])
    with serving(app):
        csv = pd.read_csv(io.StringIO(download_results(1, runs)["content"]))
    assert len(csv) == 60 and set(csv["engine"]) == {"blue-light", "civilian"}


def test_the_engine_benchmark_runs_as_a_job(app: Dash, workers: None) -> None:
    with serving(app), triggered(ids.EXP_BENCH_BUTTON, "n_clicks"):
        runs, message = submit_experiments(0, 1, [], [], "ssi", 0, None)
    assert message == "" and runs["benchmark"]
    finish(app, runs["benchmark"])
    with serving(app):
        _, _, _, figures, _ = poll_experiments(1, runs, None)
    shown = text(figures)
    assert (
        "Engine benchmark" in shown and "observed" in shown and "blue-light" in shown and "civilian" in shown
    )


def test_the_real_lfb_row_runs_in_the_workers_and_is_labelled(
    app: Dash, workers: None, engine: RoutingEngine
) -> None:
    with serving(app), triggered(ids.EXP_RUN_BUTTON, "n_clicks"):
        runs, message = submit_experiments(1, 0, [LFB_CONDITION], ["blue-light"], "ssi", 30, None)
    assert message == "" and [e["condition"] for e in runs["experiments"]] == [LFB_CONDITION]
    finish(app, runs["experiments"][0]["run_id"])
    with serving(app):
        _, _, table, figures, failures = poll_experiments(1, runs, None)
    assert failures == ""
    rows = find(table, html.Tr)
    assert len(rows) == 2 and "LFB-2009 REAL DATA (LFB 2009)" in text(rows[1])
    records = read_lfb_records(*bundled_lfb_paths())
    direct = experiment_result(
        fastest_station_calls(engine, records.fires, records.stations),
        LFB_CONDITION,
        engine="blue-light",
        mechanism="ssi",
        seed=0,
    )
    assert f"{direct.share_different:.1%}" in text(rows[1]) and "6,708" in text(rows[1])
    assert "REAL DATA" in str(find(figures, dcc.Graph)[0].figure["layout"]["title"])
    assert "SYNTHETIC" not in str(find(figures, dcc.Graph)[0].figure["layout"]["title"])
    assert find(figures, dcc.Graph)[0].figure["data"][0]["name"] == "first pump's station"
    with serving(app):
        csv = pd.read_csv(io.StringIO(download_results(1, runs)["content"]))
    assert len(csv) == 6708 and set(csv["condition"]) == {LFB_CONDITION}


def test_an_unknown_engine_is_refused_before_anything_is_queued(app: Dash) -> None:
    with serving(app), triggered(ids.EXP_RUN_BUTTON, "n_clicks"):
        _, message = submit_experiments(1, 0, ["1W-1C"], ["warp-drive"], "ssi", 10, None)
    assert "unknown engine 'warp-drive'" in message


def test_a_malformed_run_list_from_the_browser_is_a_message(app: Dash) -> None:
    for junk in ("x", {"experiments": "x"}, {"experiments": [{"run_id": 3}]}, {"benchmark": 5}):
        with serving(app):
            *_, message = poll_experiments(1, junk, None)  # type: ignore[arg-type]
            assert message == "The page's list of runs is malformed: run them again."
            assert download_results(1, junk) is no_update  # type: ignore[arg-type]


def test_malformed_choices_from_the_page_are_a_message(app: Dash) -> None:
    with serving(app), triggered(ids.EXP_RUN_BUTTON, "n_clicks"):
        assert "whole number" in submit_experiments(1, 0, ["1W-1C"], ["blue-light"], "ssi", "ten", None)[1]  # type: ignore[arg-type]
        assert "malformed" in submit_experiments(1, 0, [{"a": 1}], ["blue-light"], "ssi", 10, None)[1]  # type: ignore[list-item]


def test_a_chart_with_nothing_to_draw_says_so_instead_of_bare_axes() -> None:
    from dashboard.figures import empty_figure, experiment_figure

    none_bid = pd.DataFrame(
        {"n_bidders": [0, 0], "historical_travel_s": [300.0, 400.0], "winner_travel_s": [0.0, 0.0]}
    )
    fig = experiment_figure(none_bid, title="1M-nC", synthetic=True).to_plotly_json()
    assert not fig["data"] and "no call had a bidder" in fig["layout"]["annotations"][0]["text"]
    assert fig["layout"]["xaxis"]["visible"] is False and fig["layout"]["yaxis"]["visible"] is False
    assert empty_figure("Choose a day", height=110)["layout"]["annotations"][0]["text"] == "Choose a day"
