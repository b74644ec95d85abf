from __future__ import annotations

import json
from dataclasses import replace
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from bluelight.beside import spare_core
from core.closed_loop.comparison import KPIS
from core.io import bundled_demo_path, read_dataset, write_dataset
from core.records.categories import CATEGORY_A
from core.records.kpis import response_times
from core.routing.engine import RoutingEngine
from tests.cli.runner import run

SUMMARY_KEYS = {
    "calls",
    "n_with_bidders",
    "n_without_bidders",
    "without_bidders_historical_mean_s",
    "all_calls_mean_difference_s",
    "paired_t",
    "paired_p",
    "student_t",
    "student_p",
    "welch_t",
    "welch_p",
    "wilcoxon_p",
    "mean_difference_ci95_s",
    "historical_among_bidders_share",
    "gain_historical_bidder",
    "gain_historical_not_bidder",
    "share_different",
}


def test_experiment_writes_text_tables_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "exp"
    # --no-bias: the method's bias (on by default on synthetic data) regenerates the week; its own test is
    # test_a_synthetic_experiment_shows_the_methods_bias_on_the_same_calls
    code, stdout, stderr = run(
        "experiment", "--condition", "1W-nC", "--sample", "30", "--seed", "2", "--no-bias", "--out", out
    )
    assert code == 0, stderr
    assert "SYNTHETIC" in stdout and "paired two-tailed t-test" in stdout and "different vehicle" in stdout
    calls = pd.read_parquet(out / "calls.parquet")
    summary = json.loads((out / "summary.json").read_text())
    assert len(calls) == 30 == summary["calls"] and summary["synthetic"] is True
    # the summary is the calls table's; the auction takes the engine's fastest, so it is never slower on its times
    assert summary["mean_a_s"] == pytest.approx(calls["historical_travel_s"].mean())
    assert summary["mean_b_s"] == pytest.approx(calls["winner_travel_s"].mean())
    assert summary["mean_b_s"] <= summary["mean_a_s"]
    assert summary["share_different"] == pytest.approx(calls["different"].mean())
    assert (out / "figure.html").stat().st_size > 1000 and (out / "plotly.min.js").exists()
    png = out / "figure.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_experiment_needs_enough_days() -> None:
    code, _, stderr = run("experiment", "--condition", "12M-1C")
    assert code == 1 and "needs 366 days" in stderr and "bluelight generate" in stderr


def test_benchmark_engines_command(tmp_path: Path) -> None:
    code, stdout, stderr = run("benchmark-engines", "--journeys", "200", "--out", tmp_path / "b")
    assert code == 0, stderr
    assert "observed" in stdout and "Wasserstein" in stdout and "study (LAS 2016)" in stdout
    assert len(pd.read_parquet(tmp_path / "b" / "journeys.parquet")) == 200


def test_closed_loop_command(tmp_path: Path) -> None:
    code, stdout, stderr = run(
        "closed-loop",
        "--start",
        "2016-01-07",
        "--days",
        "1",
        "--seed",
        "9",
        "--out",
        tmp_path,
        "--batch-s",
        "120",
        "--mechanism",
        "closest",
        "--relocation",
        "auction",
    )
    assert code == 0, stderr
    assert (
        "historical" in stdout and "independent auction (study)" in stdout and "closed-loop auction" in stdout
    )
    assert "decision epochs every 120 s" in stdout and "relocation auction" in stdout
    assert "green2-3 closed-loop auction" in stdout
    epochs = int(stdout.split("decision epochs: ")[1].split()[0].replace(",", ""))
    assert epochs > 100
    loop = read_dataset(tmp_path / "closed-loop")
    summary = json.loads((tmp_path / "summary.json").read_text())  # valid JSON: no bare NaN
    assert summary["synthetic"] and summary["batch_s"] == 120 and summary["mechanism"] == "closest"
    assert summary["relocation"] == "auction" and summary["relocations"] == loop.meta.extra["relocations"] > 0
    assert summary["batches"]["total"] == epochs >= summary["batches"]["with_several_calls"] > 0
    times = response_times(loop)
    cat_a = times.loc[times["category"].isin(list(CATEGORY_A)), "response_s"].dropna()
    kpis = summary["kpis"]["closed_loop"]
    assert kpis["category_a"]["n"] == len(cat_a) and kpis["category_a"]["mean_s"] == pytest.approx(
        cat_a.mean()
    )
    assert set(kpis) == {"category_a", "green1", "green2-3", "green4"} <= set(summary["kpis"]["historical"])
    assert summary["movement_s"]["closed_loop"] > 0 < summary["movement_s"]["historical"]
    assert summary["factor_means"]["travel_time"] > 0 and summary["factor_bids"]["stack_priority"] > 0
    # every dispatch of the closed loop, once, with how it was decided
    d = pd.read_parquet(tmp_path / "dispatches.parquet")
    key = ["incident_id", "vehicle_id", "dispatch_time"]
    pd.testing.assert_frame_equal(
        d[key].sort_values(key, ignore_index=True),
        loop.responses[key].sort_values(key, ignore_index=True),
        check_dtype=False,
    )
    assert d.groupby("decided_by").size().to_dict() == summary["dispatches_by"]
    epoch, auction = d[d["decided_by"] == "epoch"], d[d["decided_by"].isin(["epoch", "policy"])]
    assert epoch["batch"].notna().all() and epoch["batch"].nunique() <= epochs
    assert d.loc[d["decided_by"] != "epoch", "batch"].isna().all()
    assert np.isfinite(auction["bid_s"]).all() and (auction["bids"] >= 1).all()
    assert d.loc[~d.index.isin(auction.index), "bid_s"].isna().all()


def test_every_sampled_call_is_counted_and_the_studys_test_recomputes(tmp_path: Path) -> None:
    out = tmp_path / "exp"
    code, stdout, stderr = run(
        "experiment", "--condition", "1W-nC", "--sample", "80", "--seed", "5", "--no-bias", "--out", out
    )
    assert code == 0, stderr
    summary = json.loads((out / "summary.json").read_text())  # valid JSON: no bare NaN
    assert set(summary) >= SUMMARY_KEYS
    calls = pd.read_parquet(out / "calls.parquet")
    bid = calls[calls["n_bidders"] > 0]
    assert summary["calls"] == 80 == summary["n_with_bidders"] + summary["n_without_bidders"]
    assert summary["n_with_bidders"] == len(bid)
    student = sps.ttest_ind(bid["historical_travel_s"], bid["winner_travel_s"])
    assert summary["student_t"] == pytest.approx(student.statistic, abs=1e-6)
    assert summary["student_p"] == pytest.approx(student.pvalue, rel=1e-6)
    gain = (calls["historical_travel_s"] - calls["winner_travel_s"]).where(calls["n_bidders"] > 0, 0.0)
    assert summary["all_calls_mean_difference_s"] == pytest.approx(gain.mean())
    assert summary["historical_among_bidders_share"] == pytest.approx(bid["historical_bidder"].mean())
    shares = [summary[k]["share_of_gain"] for k in ("gain_historical_bidder", "gain_historical_not_bidder")]
    if gain.sum() == 0:  # no gain to share out (in the 2016 world most calls had one vehicle free): no share
        assert shares == [None, None]
    else:
        assert sum(shares) == pytest.approx(1.0)
    low, high = summary["mean_difference_ci95_s"]
    assert low <= summary["mean_a_s"] - summary["mean_b_s"] <= high
    assert "Student's pooled (the study's)" in stdout and "Wilcoxon signed rank" in stdout
    assert f"without: {summary['n_without_bidders']}" in stdout


def test_an_experiment_with_nothing_to_compare_says_so(tmp_path: Path) -> None:
    demo = read_dataset(bundled_demo_path())
    write_dataset(replace(demo, responses=demo.responses.iloc[0:0]), tmp_path / "no-responses")
    code, stdout, stderr = run(
        "experiment", "--condition", "1W-nC", "--data", tmp_path / "no-responses", "--out", tmp_path / "o"
    )
    assert code == 1 and "the data set has no responses" in stderr and "nan" not in stdout.lower()
    assert not (tmp_path / "o" / "summary.json").exists()
    code, _, stderr = run("benchmark-engines", "--data", tmp_path / "no-responses", "--out", tmp_path / "b")
    assert code == 1 and "no Category A response with an arrival time" in stderr
    code, stdout, stderr = run(
        "experiment",
        "--condition",
        "1W-1C",
        "--sample",
        "10",
        "--area-km2",
        "0.1",
        "--estimator",
        "study",
        "--neighbourhood",
        "study",
        "--seed",
        "3",
        "--out",
        tmp_path / "o",
    )
    assert code == 1 and "none of the 10 calls had an idle vehicle within 0.1 km²" in stderr
    assert not (tmp_path / "o" / "summary.json").exists()


def test_only_mechanisms_that_can_differ_are_offered() -> None:
    code, _, stderr = run("experiment", "--condition", "1W-nC", "--mechanism", "osi")
    assert code == 2 and "'osi' is not one of 'ssi', 'closest', 'historical'" in stderr
    code, stdout, _ = run("experiment", "--help")
    assert "SSI, OSI and PSI all award the lowest bid" in " ".join(stdout.split())


def test_the_negative_control_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "control"
    code, stdout, stderr = run("negative-control", "--days", "1", "--out", out)
    assert code == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["synthetic"] is True and "negative control" in summary["data"]
    assert SUMMARY_KEYS | {"method_bias_s", "method_bias_ci95_s", "bias_same_type", "bias_other_type"} <= set(
        summary
    )
    low, high = summary["method_bias_ci95_s"]
    assert low < summary["method_bias_s"] < high
    assert summary["method_bias_s"] == pytest.approx(summary["mean_a_s"] - summary["mean_b_s"])
    same, other = summary["bias_same_type"], summary["bias_other_type"]
    assert same["n"] + other["n"] == summary["n_with_bidders"]
    assert same["share_of_gain"] + other["share_of_gain"] == pytest.approx(1.0)
    calls = pd.read_parquet(out / "calls.parquet")
    assert len(calls) == summary["calls"] and calls["category"].isin(["red1", "red2"]).all()
    assert "method bias:" in stdout and "SYNTHETIC" in stdout and "of either type" in summary["data"]
    # the oracle: the winner timed from where it really was
    compared = calls[(calls["n_bidders"] > 0) & calls["historical_vehicle"].notna()]
    assert summary["oracle_n"] == len(compared)
    bias = (compared["winner_true_travel_s"] - compared["winner_travel_s"]).mean()
    assert summary["estimation_bias_s"] == pytest.approx(bias)
    assert summary["oracle_mean_difference_s"] == pytest.approx(summary["method_bias_s"] - bias)
    # both idle models scored against the truth; the one with the lower median is named
    errors = summary["idle_position_error_m"]
    assert set(errors) == {"home-then-wait", "interpolate"} and errors["interpolate"]["n"] > 1000
    assert summary["closer_idle_model"] == min(errors, key=lambda m: errors[m]["p50"])
    assert "closer to the truth:" in stdout


def test_a_synthetic_experiment_shows_the_methods_bias_on_the_same_calls(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out, worlds = tmp_path / "exp", tmp_path / "worlds"
    monkeypatch.setenv("BLUELIGHT_WORLDS", str(worlds))
    args = ("experiment", "--condition", "1W-1C", "--sample", "40", "--seed", "4", "--oracle")
    code, stdout, stderr = run(*args, "--out", out)
    assert code == 0, stderr
    beside = "beside the evaluation, on a second core, " if spare_core() else ""  # bluelight.ahead
    assert f"control world: simulated {beside}and kept in {worlds}" in stdout
    summary = json.loads((out / "summary.json").read_text())
    # run again, the control worlds are read back, and every figure is the same
    code, again, stderr = run(*args, "--out", tmp_path / "again")
    assert code == 0, stderr
    assert f"control world: read back from {worlds}" in again
    assert json.loads((tmp_path / "again" / "summary.json").read_text()) == summary
    assert summary["idle_model"] == "home-then-wait" and summary["method_bias_n"] > 0
    low, high = summary["method_bias_ci95_s"]
    assert low <= summary["method_bias_s"] <= high
    left = summary["gain_beyond_bias"]
    assert 0 < left["n"] <= min(summary["n_with_bidders"], summary["method_bias_n"])
    assert "method bias (SYNTHETIC negative control" in stdout and "oracle (SYNTHETIC truth)" in stdout
    # the corrected estimator by default, every call compared, both controls and the study's figure beside it
    assert summary["estimator"] == "corrected" and summary["neighbourhood"] == "london"
    assert summary["n_with_bidders"] == summary["calls"] == 40
    negative = summary["negative_control_bias_s"]
    assert negative["mean_s"] == summary["method_bias_s"] and negative["tolerance_s"] == 20
    assert negative["passes"] == (negative["ci95_s"][0] >= -20 and negative["ci95_s"][1] <= 20)
    assert ("the negative control passes" in stdout) == negative["passes"]
    assert ("NOT A FINDING" in stdout) != negative["passes"]
    positive = summary["positive_control_recovery"]
    assert positive["error"] == "kth:2:0.3" and positive["days"] == 1 and "recovery_ratio" in positive
    assert positive["measurable"] == (positive["true_loss_s"]["ci95_s"][0] > 0)
    assert ("inconclusive" in stdout) != positive["measurable"]
    assert "positive control (SYNTHETIC, cheap" in stdout
    real = summary["expected_real_gain_s"]
    assert real["n"] == summary["n_with_bidders"] and "fire stations" in real["relation"]
    assert "expected real gain" in stdout and "fire engines, not ambulances" in stdout
    assert summary["study_method"]["n"] < 40 and "the study's method on the same calls" in stdout
    calls = pd.read_parquet(out / "calls.parquet")
    assert {"winner_true_travel_s", "winner_position_error_m"} <= set(calls.columns)
    # real (non-synthetic) data has no truth: the oracle is refused, and no bias is claimed
    demo = read_dataset(bundled_demo_path())
    real = replace(demo, meta=replace(demo.meta, synthetic=False, seed=None, extra={}))
    write_dataset(real, tmp_path / "unlabelled")
    code, _, stderr = run("experiment", "--condition", "1W-1C", "--oracle", "--data", tmp_path / "unlabelled")
    assert code == 2 and "--oracle needs synthetic data" in stderr


@pytest.fixture(scope="module")
def sensitivity_here(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``sensitivity --days 1`` in this process, run once for the tests that read it (about 30 s)."""
    out = tmp_path_factory.mktemp("sensitivity") / "here"
    code, stdout, stderr = run("sensitivity", "--days", "1", "--out", out)
    assert code == 0, stderr
    return out, stdout


def test_the_sensitivity_sweep_changes_one_assumption_at_a_time(sensitivity_here: tuple[Path, str]) -> None:
    from core.study.sensitivity import SENSITIVITY_COLUMNS, settings

    out, stdout = sensitivity_here
    table = pd.read_csv(out / "sensitivity.csv")
    sweep = settings()
    assert list(table.columns) == list(SENSITIVITY_COLUMNS) and len(table) == len(sweep)
    assert (table["calls"] == table["calls"].iloc[0]).all()  # the same Category A calls in every setting
    assert (
        (table["gain_ci95_low_s"] <= table["gain_s"]) & (table["gain_s"] <= table["gain_ci95_high_s"])
    ).all()
    by = table.set_index("value")["gain_s"]
    # a dispatcher model with every error off is the perfect dispatcher of 2016's rule, the nearest of either type
    # first: two ways to the same record, so the same gain (the negative control's)
    assert (
        by["none (blue-light estimates, no lag, no preference, no noise, returning crews offered)"]
        == by["truly fastest of either type (negative control)"]
    )
    assert by["truly fastest of either type (negative control)"] != by[sweep[0].value]
    # the negative control: the corrected estimator's bias is small, the study's method's is not
    assert abs(by["truly fastest of either type (negative control)"]) < 20
    assert by["truly fastest of either type, the study's method"] > 100
    summary = json.loads((out / "summary.json").read_text())
    assert summary["synthetic"] is True and len(summary["rows"]) == len(sweep)
    assert (out / "figure.html").exists() and "SYNTHETIC" in stdout and "method's own bias" in stdout


@pytest.mark.slow
def test_the_sensitivity_sweep_on_embedded_workers_writes_the_in_process_table(
    tmp_path: Path, sensitivity_here: tuple[Path, str]
) -> None:
    code, _, stderr = run("sensitivity", "--days", "1", "--workers", "2", "--out", tmp_path / "workers")
    assert code == 0, stderr
    here = pd.read_csv(sensitivity_here[0] / "sensitivity.csv")
    assert pd.read_csv(tmp_path / "workers" / "sensitivity.csv").equals(here) and len(here) > 10


@pytest.mark.slow
def test_an_experiment_over_generated_worlds_gives_each_worlds_figures_and_their_mean(
    tmp_path: Path, engine: RoutingEngine
) -> None:
    """Two worlds on two embedded workers; the second, made again in this process, gives the worker's row exactly.

    One world here, not both (the command once ran here too): a world is a week simulated twice, its own and its
    negative control's, 24 s. The command's in-process path is :func:`core.simulation.sweep.in_process`, which
    every sweep command shares and which the sensitivity, closed-loop and control tests run through the CLI.
    """
    from core.study.seeds import SEED_COLUMNS, experiment_items, simulate_experiment

    args = ["experiment", "--condition", "1W-nC", "--seeds", "2", "--start", "2016-02-01"]
    code, stdout, stderr = run(*args, "--workers", "2", "--out", tmp_path / "workers")
    assert code == 0, stderr
    there = pd.read_csv(tmp_path / "workers" / "seeds.csv")
    summary = json.loads((tmp_path / "workers" / "summary.json").read_text())
    assert list(there["seed"]) == [1, 2] and [r["seed"] for r in summary["rows"]] == [1, 2]
    # two draws of the world, not one twice
    assert (there["calls"] > 5000).all() and there["calls"].nunique() == 2
    assert (there["study_method_s"] > 100).all()  # the study's method's bias, as on one world
    gain = summary["over_seeds"]["gain_s"]
    assert gain["n"] == 2 and gain["ci95_s"][0] <= gain["mean_s"] <= gain["ci95_s"][1]
    assert gain["mean_s"] == pytest.approx(there["gain_s"].mean())
    assert "SYNTHETIC" in stdout and "gain beyond the bias" in stdout
    names = ("profile", "mechanism", "weights", "area_km2", "idle_model", "estimator", "neighbourhood")
    options = {k: summary[k] for k in names}  # the command's, as its summary has them
    item = experiment_items("1W-nC", date(2016, 2, 1), 2, options)[1]
    here = simulate_experiment(engine, item)
    assert {c: here[c] for c in SEED_COLUMNS} == summary["rows"][1]  # the worker's row, every float exactly
    code, _, stderr = run(*args, "--data", tmp_path, "--out", tmp_path / "x")
    assert code == 2 and "--seeds generates its own worlds" in stderr


COMPARE = (
    "closed-loop-compare",
    "--seeds",
    "2",
    "--cases",
    "surge",
    "--configs",
    "closest,ssi/60s+compliance",
)


@pytest.fixture(scope="module")
def compare_here(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """:data:`COMPARE` in this process, run once for the tests that read it."""
    out = tmp_path_factory.mktemp("compare") / "here"
    code, stdout, stderr = run(*COMPARE, "--out", out)
    assert code == 0, stderr
    return out, stdout


def test_closed_loop_compare_command(compare_here: tuple[Path, str]) -> None:
    out, stdout = compare_here
    assert "surge (1 Jan)" in stdout and "historical (value)" in stdout and "ssi/60s+compliance" in stdout
    table = pd.read_csv(out / "comparison.csv")
    assert len(table) == 2 * len(KPIS) and set(table["n_seeds"]) == {2}
    assert (table.groupby("kpi")["historical"].nunique() == 1).all()  # both compared with the same record
    assert ((table["ci_low"] <= table["effect"]) & (table["effect"] <= table["ci_high"])).all()
    per = table.drop_duplicates("config").set_index("config")
    assert per.at["closest", "relocations"] == 0 == per.at["closest", "epochs"]
    assert per.at["ssi/60s+compliance", "relocations"] > 0 < per.at["ssi/60s+compliance", "epochs"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["synthetic"] and summary["configs"] == ["closest", "ssi/60s+compliance"]
    assert (out / "figure.html").exists()
    code, _, stderr = run("closed-loop-compare", "--cases", "monday", "--out", out / "x")
    assert code == 1 and "--cases: unknown monday (cases: week, surge, heatwave)" in stderr


@pytest.mark.slow
def test_closed_loop_compare_on_embedded_workers_writes_the_in_process_table(
    tmp_path: Path, compare_here: tuple[Path, str]
) -> None:
    code, _, stderr = run(*COMPARE, "--workers", "2", "--out", tmp_path / "workers")
    assert code == 0, stderr
    tables = [
        pd.read_csv(d / "comparison.csv").drop(columns="simulate_s")
        for d in (compare_here[0], tmp_path / "workers")
    ]
    assert tables[0].equals(tables[1]) and len(tables[0]) == 2 * len(KPIS)
    code, _, stderr = run(
        *COMPARE, "--workers", "2", "--url", "redis://127.0.0.1:1/0", "--out", tmp_path / "x"
    )
    assert code == 2 and "give one" in stderr


def test_tune_weights_chooses_the_best_on_training_days_and_tests_it_on_others(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With decision epochs (``--batch-s``), which must reach every configuration; the one-call auction's
    ``ssi`` is the epochs' case at 0 s (:class:`core.closed_loop.comparison.Config`, named and parsed in
    test_comparison)."""
    from datetime import date

    import core.closed_loop.weight_search as ws
    from core.closed_loop.comparison import Case

    monkeypatch.setattr(ws, "GRID", {"workload": (0.0, 30.0)})  # a small grid, so that the test is quick
    monkeypatch.setattr(ws, "TRAIN", (Case("training", date(2016, 1, 5)),))
    monkeypatch.setattr(ws, "TEST", (Case("test", date(2016, 1, 6)),))
    batch_s, study = 60, "ssi/60s"
    code, stdout, stderr = run("tune-weights", "--seeds", "2", "--batch-s", str(batch_s), "--out", tmp_path)
    assert code == 0, stderr
    training = pd.read_csv(tmp_path / "training.csv")
    weighed = f"{study}[workload=30]"
    assert set(training["config"]) == {study, weighed} and set(training["case"]) == {"training"}
    scores = training[training["kpi"] == KPIS[0]].set_index("config")["effect"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    best = study if scores[study] >= scores[weighed] else weighed
    assert summary["chosen"] == (
        {"travel_time": 1.0} if best == study else {"travel_time": 1.0, "workload": 30.0}
    )
    assert summary["batch_s"] == batch_s
    test = pd.read_csv(tmp_path / "test.csv")
    assert set(test["case"]) == {"test"} and set(test["config"]) == {study, best}
    assert "(not used to choose)" in stdout and "chosen:" in stdout
