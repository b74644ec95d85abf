"""Experiments page callbacks: submit conditions × engines (and the engine benchmark), follow them, show results."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd
from dash import Input, Output, State, ctx, dcc, html, no_update
from redis.exceptions import RedisError

from core.errors import BluelightError
from core.study.experiments import (
    CONDITIONS,
    LFB_CONDITION,
    LFB_NAMES,
    LFB_WHAT,
    EngineBenchmark,
    ExperimentResult,
    experiment_calls,
    experiment_result,
)
from core.study.negative_control import TOLERANCE_S, beyond_bias
from core.study.rank_check import expected_real_gain
from core.study.verdict import Estimate, Verdict, verdict
from dashboard import ids
from dashboard.figures import engine_benchmark_figure, experiment_figure
from dashboard.registry import callback
from dashboard.services import services, user_message

__all__ = ["download_results", "poll_experiments", "results_table", "submit_experiments"]

SEED = 0
"""The sampling seed of runs started from the page (the CLI's ``--seed`` default)."""


@callback(
    Output(ids.EXP_RUNS, "data"),
    Output(ids.EXP_MESSAGE, "children"),
    Input(ids.EXP_RUN_BUTTON, "n_clicks"),
    Input(ids.EXP_BENCH_BUTTON, "n_clicks"),
    State(ids.EXP_CONDITIONS, "value"),
    State(ids.EXP_ENGINES, "value"),
    State(ids.EXP_MECHANISM, "value"),
    State(ids.EXP_SAMPLE, "value"),
    State(ids.EXP_RUNS, "data"),
    prevent_initial_call=True,
)
def submit_experiments(
    _run: int,
    _bench: int,
    conditions: list[str],
    engines: list[str],
    mechanism: str,
    sample: int | None,
    runs: dict[str, Any] | None,
) -> tuple[Any, str]:
    """Enqueue each chosen condition × engine (or the benchmark); a condition the data cannot serve says why."""
    s = services()
    if not (sample is None or (isinstance(sample, int) and not isinstance(sample, bool) and sample >= 0)):
        return no_update, f"Calls per condition must be a whole number, 0 or more (got {sample!r})."
    if not all(isinstance(x, str) for x in [*(conditions or []), *(engines or []), mechanism]):
        return (
            no_update,
            "The conditions, engines or mechanism sent by the page are malformed: choose them again.",
        )
    runs = _runs(runs) or {"experiments": [], "benchmark": None}
    problems: list[str] = []
    try:
        if ctx.triggered_id == ids.EXP_BENCH_BUTTON:
            runs["benchmark"] = s.submit_benchmark().run_id
            return runs, ""
        runs["experiments"] = []
        for name in conditions or []:
            if name == LFB_CONDITION:  # REAL DATA: the bundled LFB records, one job per engine
                for engine in engines or []:
                    run = s.submit_lfb(engine, mechanism)
                    runs["experiments"].append(
                        {"condition": name, "engine": engine, "mechanism": mechanism, "run_id": run.run_id}
                    )
                continue
            try:
                calls = experiment_calls(s.ds, CONDITIONS[name], sample=sample or None, seed=SEED)
            except BluelightError as err:
                problems.append(f"{name}: {err}")
                continue
            for engine in engines or []:
                run = s.submit(
                    calls, f"experiment {name} {engine}", detail=False, engine=engine, mechanism=mechanism
                )
                entry = {"condition": name, "engine": engine, "mechanism": mechanism, "run_id": run.run_id}
                entry["study_run_id"] = s.submit(
                    calls,
                    f"experiment {name} {engine}, the study's method",
                    detail=False,
                    engine=engine,
                    mechanism=mechanism,
                    estimator="study",
                    neighbourhood="study",
                ).run_id
                if s.ds.meta.synthetic:  # the method's own bias on the same calls, beside the result
                    entry["control_run_id"] = s.submit_control(calls, engine, mechanism).run_id
                runs["experiments"].append(entry)
    except (RedisError, BluelightError) as err:
        return no_update, user_message(err, s.redis_url)
    return runs, "\n".join(problems)


_ENTRY_FIELDS = ("condition", "engine", "mechanism", "run_id")


def _runs(raw: object) -> dict[str, Any] | None:
    """The page's run list as the browser sent it back, if well formed (else None: it may hold anything)."""
    if not isinstance(raw, dict) or not isinstance(raw.get("experiments", []), list):
        return None
    bench = raw.get("benchmark")
    entries = raw.get("experiments", [])
    ok = all(
        isinstance(e, dict)
        and all(isinstance(e.get(k), str) for k in _ENTRY_FIELDS)
        and isinstance(e.get("control_run_id", ""), str)
        and isinstance(e.get("study_run_id", ""), str)
        for e in entries
    )
    return (
        {"experiments": entries, "benchmark": bench}
        if ok and (bench is None or isinstance(bench, str))
        else None
    )


def _share(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{x:.1%}"


def _calls(s: Any, run: dict[str, Any]) -> pd.DataFrame:
    """A finished run's evaluated calls (for the LFB run: its fires, stations as vehicles)."""
    if run["condition"] == LFB_CONDITION:
        calls = s.lfb_calls(run["run_id"])
        return pd.DataFrame() if calls is None else calls
    return pd.DataFrame(s.results(run["run_id"]))


def _result(s: Any, run: dict[str, Any]) -> ExperimentResult:
    real = run["condition"] == LFB_CONDITION
    return experiment_result(
        _calls(s, run),
        run["condition"],
        engine=run["engine"],
        mechanism=run["mechanism"],
        seed=SEED,
        **({"what": LFB_WHAT, "unit": "station"} if real else {}),
    )


def _condition_label(result: ExperimentResult) -> str:
    return (
        f"{result.condition} REAL DATA (LFB 2009)" if result.condition == LFB_CONDITION else result.condition
    )


def _ci(low_high: tuple[float, float] | list[float]) -> str:
    low, high = low_high
    return "–" if not (math.isfinite(low) and math.isfinite(high)) else f"{low:,.0f}–{high:,.0f}"


def results_table(
    results: list[Any],
    biases: list[str] | None = None,
    studies: list[str] | None = None,
    real: list[str] | None = None,
    verdicts: list[Verdict] | None = None,
) -> html.Div:
    """Each finished experiment's verdict in one sentence, then every statistic behind a toggle.

    The table has one row per experiment, every sampled call counted (the LFB row labelled REAL DATA), with the
    corrected estimator's figures. Per result, as text: ``biases``, its own bias on the same calls (the negative
    control) and whether that passes; ``studies``, the study's method on the same calls; ``real``, the expected
    real gain (the engine's error on real journeys carried in); ``verdicts``, :func:`core.study.verdict.verdict`.
    """
    head = [
        "Condition",
        "Engine",
        "Mechanism",
        "Calls",
        "With bidder",
        "Without (their historical mean)",
        "Historical mean",
        "Auction mean",
        "Difference (bootstrap 95% CI)",
        "Expected real gain (engine error from LFB fire engines, 95% CI)",
        "Method bias, same calls (negative control, 95% CI)",
        "The study's method, same calls (95% CI, n)",
        "Over all calls",
        "Paired t / p",
        "Student t / p (the study's)",
        "Welch p",
        "Wilcoxon p",
        "Different vehicle",
        "Historical among bidders (share of gain)",
    ]
    rows = []
    dashes = ["–"] * len(results)
    for r, bias, study, gain in zip(
        results, biases or dashes, studies or dashes, real or dashes, strict=True
    ):
        f, c = r.figures(), r.comparison
        rows.append(
            [
                _condition_label(r),
                r.engine,
                r.mechanism,
                f"{f['calls']:,}",
                f"{f['n_with_bidders']:,}",
                f"{f['n_without_bidders']:,} ({_seconds(f['without_bidders_historical_mean_s'])})",
                _seconds(c.mean_a_s),
                _seconds(c.mean_b_s),
                f"{_seconds(c.mean_difference_s)} ({_ci(c.mean_difference_ci95_s)})",
                gain,
                bias,
                study,
                _seconds(f["all_calls_mean_difference_s"]),
                f"{c.paired_t:.2f} / {c.paired_p:.3g}",
                f"{c.student_t:.2f} / {c.student_p:.3g}",
                f"{c.welch_p:.3g}",
                f"{c.wilcoxon_p:.3g}",
                _share(r.share_different),
                f"{_share(f['historical_among_bidders_share'])} "
                f"({_share(f['gain_historical_bidder']['share_of_gain'])})",
            ]
        )
    table = html.Table(
        [html.Tr([html.Th(h) for h in head]), *[html.Tr([html.Td(c) for c in row]) for row in rows]],
        className="kpi-table",
    )
    sentences = [
        html.Li(
            [html.Strong(f"{_condition_label(r)}, {r.engine}, {r.mechanism}: "), v.sentence],
            className=f"verdict {v.kind}",
        )
        for r, v in zip(results, verdicts or [], strict=False)
    ]
    return html.Div(
        [
            html.Ul(sentences, className="verdicts"),
            html.Details([html.Summary("Every statistic (n, CIs, the t-tests, the controls)"), table]),
        ]
    )


def _seconds(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{x:,.0f} s"


def _benchmark_view(journeys: pd.DataFrame, synthetic: bool) -> html.Div:
    rows = EngineBenchmark(journeys).rows()
    table = html.Table(
        [
            html.Tr([html.Th("Times"), html.Th("Mean"), html.Th("Wasserstein from observed")]),
            *[html.Tr([html.Td(n), html.Td(f"{m:,.0f} s"), html.Td(f"{w:,.1f} s")]) for n, m, w in rows],
        ],
        className="kpi-table",
    )
    figure = engine_benchmark_figure(
        journeys, title=f"Engine benchmark: {len(journeys):,} journeys", synthetic=synthetic
    )
    return html.Div([html.H3("Engine benchmark"), table, dcc.Graph(figure=figure)])


@callback(
    Output(ids.EXP_PROGRESS, "value"),
    Output(ids.EXP_PROGRESS, "max"),
    Output(ids.EXP_TABLE, "children"),
    Output(ids.EXP_FIGURES, "children"),
    Output(ids.EXP_MESSAGE, "children", allow_duplicate=True),
    Input(ids.EXP_POLL, "n_intervals"),
    State(ids.EXP_RUNS, "data"),
    State(ids.EXP_PROGRESS, "value"),
    prevent_initial_call=True,
)
def poll_experiments(_n: int, runs: dict[str, Any] | None, shown: str | None) -> tuple[Any, ...]:
    """Progress over all submitted runs; each finished run's row, figure (and the benchmark) as they complete."""
    if not runs:
        return (no_update,) * 5
    runs = _runs(runs)
    if runs is None:
        return (
            no_update,
            no_update,
            no_update,
            no_update,
            "The page's list of runs is malformed: run them again.",
        )
    s = services()
    run_ids = [
        e[k] for e in runs["experiments"] for k in ("run_id", "control_run_id", "study_run_id") if k in e
    ] + ([runs["benchmark"]] if runs.get("benchmark") else [])
    try:
        progress = {r: s.progress(r) for r in run_ids}
        done = sum(p.done for p in progress.values())
        if str(done) == str(shown):
            return (no_update,) * 5
        complete = [(e, _result(s, e)) for e in runs["experiments"] if progress[e["run_id"]].complete]
        controls = [_control(s, e, progress) for e, r in complete if r.comparison.n > 0]
        studies = [_study(s, e, progress) for e, r in complete if r.comparison.n > 0]
        real = [_real_gain(s, e, r) for e, r in complete if r.comparison.n > 0]
        journeys = s.benchmark(runs["benchmark"]) if runs.get("benchmark") else None
    except RedisError as err:
        return no_update, no_update, no_update, no_update, user_message(err, s.redis_url)
    finished = [r for _, r in complete if r.comparison.n > 0]
    biases = [_bias(c) for c in controls]
    verdicts = [_verdict(r, c) for r, c in zip(finished, controls, strict=True)]
    empty = [
        f"{r.condition} {r.engine}: none of the {len(r.calls):,} calls had a bidder; nothing to compare"
        for _, r in complete
        if r.comparison.n == 0
    ]
    synthetic = s.ds.meta.synthetic
    figures: list[Any] = [
        dcc.Graph(
            figure=experiment_figure(
                r.calls,
                title=f"{_condition_label(r)}, {r.engine}",
                synthetic=synthetic and r.condition != LFB_CONDITION,
                **({"names": LFB_NAMES} if r.condition == LFB_CONDITION else {}),
            )
        )
        for r in finished
    ]
    if journeys is not None:
        figures.append(_benchmark_view(journeys, synthetic))
    failures = "; ".join(
        [*empty, *(f"{j}: {why}" for p in progress.values() for j, why in p.failures.items())]
    )
    total = sum(p.total for p in progress.values())
    table = results_table(finished, biases, studies, real, verdicts)
    return str(done), str(max(total, 1)), table, figures, failures


def _control(s: Any, entry: dict[str, Any], progress: dict[str, Any]) -> ExperimentResult | str:
    """The negative control's result on the entry's calls; or, as text, why there is none (yet)."""
    control = entry.get("control_run_id")
    if control is None:
        return "–"  # real data: no truth to build a control from
    if progress[control].failures:
        return "not measured: " + "; ".join(progress[control].failures.values())
    calls = s.control_calls(control) if progress[control].complete else None
    if calls is None:
        return "running…"
    return experiment_result(
        calls, "negative control", engine=entry["engine"], mechanism=entry["mechanism"], seed=SEED
    )


def _bias(control: ExperimentResult | str) -> str:
    """The negative control's mean difference with its CI, and whether it passes; or why there is none yet."""
    if isinstance(control, str):
        return control
    c = control.comparison
    low, high = c.mean_difference_ci95_s
    verdict = (
        "passes"
        if low >= -TOLERANCE_S and high <= TOLERANCE_S
        else f"FAILS (outside ±{TOLERANCE_S:g} s): the gain is not a finding"
    )
    return f"{_seconds(c.mean_difference_s)} ({_ci(c.mean_difference_ci95_s)}, n {c.n:,}): {verdict}"


def _estimate(mean_s: float, ci95_s: Any, n: int) -> Estimate:
    return Estimate(float(mean_s), (float(ci95_s[0]), float(ci95_s[1])), int(n))


def _verdict(result: ExperimentResult, control: ExperimentResult | str) -> Verdict:
    """The row's sentence: the gain, its control and what may be concluded (:mod:`core.study.verdict`)."""
    c = result.comparison
    gain = _estimate(c.mean_difference_s, c.mean_difference_ci95_s, c.n)
    if isinstance(control, str):
        return verdict(gain, None, None, real_data=result.condition == LFB_CONDITION)
    b = control.comparison
    beyond = beyond_bias(result, control)
    return verdict(
        gain,
        _estimate(b.mean_difference_s, b.mean_difference_ci95_s, b.n),
        _estimate(beyond["mean_s"], beyond["ci95_s"], beyond["n"]),
    )


def _study(s: Any, entry: dict[str, Any], progress: dict[str, Any]) -> str:
    """The study's method on the entry's calls, labelled so; or why there is none yet."""
    run = entry.get("study_run_id")
    if run is None:
        return "–"  # the LFB row: its one method
    if not progress[run].complete:
        return "running…"
    c = experiment_result(
        pd.DataFrame(s.results(run)),
        entry["condition"],
        engine=entry["engine"],
        mechanism=entry["mechanism"],
        seed=SEED,
    ).comparison
    return f"{_seconds(c.mean_difference_s)} ({_ci(c.mean_difference_ci95_s)}, n {c.n:,})"


def _real_gain(s: Any, entry: dict[str, Any], result: ExperimentResult) -> str:
    """The engine gain through the engine's error on the bundled LFB records (in-sample for the LFB row)."""
    real = expected_real_gain(
        result.compared_gain().to_numpy(float), s.engine_error(entry["engine"]), seed=SEED
    )
    note = " (fitted on these fires)" if entry["condition"] == LFB_CONDITION else ""
    return f"{_seconds(real['mean_s'])} ({_ci(real['ci95_s'])}){note}"


@callback(
    Output(ids.EXP_DOWNLOAD, "data"),
    Input(ids.EXP_DOWNLOAD_BUTTON, "n_clicks"),
    State(ids.EXP_RUNS, "data"),
    prevent_initial_call=True,
)
def download_results(_n: int, runs: dict[str, Any] | None) -> Any:
    """Every evaluated call of the page's experiments, one row each, with its condition and engine."""
    runs = _runs(runs)
    if not runs or not runs.get("experiments"):
        return no_update
    s = services()
    frames = [
        _calls(s, e).assign(condition=e["condition"], engine=e["engine"], mechanism=e["mechanism"])
        for e in runs["experiments"]
    ]
    csv = pd.concat(frames, ignore_index=True).to_csv(index=False)
    return {"content": csv, "filename": "bluelight-experiments.csv", "type": "text/csv"}
