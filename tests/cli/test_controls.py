"""The corrected estimator's controls end to end, on one simulated day, and the engine's ranking check on real data."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from tests.cli.runner import run

DAY = ("--start", "2016-01-05", "--days", "1")


def test_the_negative_control_of_the_corrected_estimator_passes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The truly fastest dispatcher's record: the corrected estimator's bias lies within ±20 s; the study's does
    not come near (docs/method/estimator.md). The world is simulated once: the second estimator reads it back."""
    monkeypatch.setenv("BLUELIGHT_WORLDS", str(tmp_path / "worlds"))
    biases = {}
    for estimator, neighbourhood in (("corrected", "london"), ("study", "study")):
        out = tmp_path / estimator
        code, stdout, stderr = run(
            "negative-control", *DAY, "--estimator", estimator, "--neighbourhood", neighbourhood, "--out", out
        )
        assert code == 0, stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["estimator"] == estimator and summary["neighbourhood"] == neighbourhood
        assert f"estimator: {estimator}, neighbourhood: {neighbourhood}" in stdout
        biases[estimator] = summary
    corrected, study = biases["corrected"], biases["study"]
    assert len(list((tmp_path / "worlds").glob("*/truth.json"))) == 1
    monkeypatch.setenv("BLUELIGHT_WORLDS", "off")  # simulated again, the figures are the same
    code, _, stderr = run("negative-control", *DAY, "--out", tmp_path / "again")
    assert code == 0, stderr
    assert json.loads((tmp_path / "again" / "summary.json").read_text()) == corrected
    low, high = corrected["method_bias_ci95_s"]
    assert -20 <= low <= high <= 20, (low, high)
    assert corrected["n_with_bidders"] == corrected["calls"]  # no call dropped for want of a bidder
    assert study["method_bias_ci95_s"][0] > 100 and study["n_with_bidders"] < study["calls"]


def test_the_positive_control_reports_the_true_and_the_estimated_loss(tmp_path: Path) -> None:
    out = tmp_path / "kth"
    code, stdout, stderr = run("positive-control", *DAY, "--error", "kth:2:0.3", "--out", out)
    assert code == 0, stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["synthetic"] is True and s["error"] == "kth:2:0.3" and s["estimator"] == "corrected"
    calls = pd.read_parquet(out / "calls.parquet")
    assert len(calls) == s["calls"] == s["n"] + s["dropped"] and s["erring_calls"] == int(calls["errs"].sum())
    assert 0.2 < s["erring_calls"] / s["calls"] < 0.4  # about 30% of the Category A calls erred
    for key in ("true_loss_s", "estimated_loss_s"):
        low, high = s[key]["ci95_s"]
        assert low < s[key]["mean_s"] < high
    assert s["true_loss_s"]["mean_s"] == pytest.approx(calls["true_loss_s"].mean())
    assert s["recovery_ratio"]["ratio"] == pytest.approx(
        s["estimated_loss_s"]["mean_s"] / s["true_loss_s"]["mean_s"]
    )
    # where the error struck, the estimator finds a loss; elsewhere, about its bias
    erred = calls[calls["errs"]]
    assert erred["estimated_loss_s"].mean() > 3 * calls.loc[~calls["errs"], "estimated_loss_s"].mean() > 0
    assert "true loss" in stdout and "recovery" in stdout and "SYNTHETIC" in stdout

    late = tmp_path / "delay"
    code, stdout, stderr = run("positive-control", *DAY, "--error", "delay:60", "--out", late)
    assert code == 0, stderr
    d = json.loads((late / "summary.json").read_text())
    assert d["erring_calls"] == 0 and d["true_loss_s"]["mean_s"] > 30  # every dispatch a minute late costs
    assert abs(d["estimated_loss_beyond_bias_s"]["mean_s"]) < 10  # and the choice of vehicle was no worse
    assert "cannot see it" in stdout


@pytest.mark.parametrize("error", ["kth:1:0.3", "kth:2:1.5", "delay:0", "nearest"])
def test_an_unknown_error_is_refused_before_anything_runs(tmp_path: Path, error: str) -> None:
    code, _, stderr = run("positive-control", *DAY, "--error", error, "--out", tmp_path / "o")
    assert code == 1 and "is not kth:K:SHARE" in stderr and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_controls_over_several_worlds_are_the_same_here_and_on_workers(tmp_path: Path) -> None:
    """Two worlds (seeds 2016 and 2017), in this process and on two embedded workers: one row each, the same rows."""
    for kind, extra in (("positive-control", ["--error", "kth:2:0.3"]), ("negative-control", [])):
        tables = []
        for where, workers in (("here", []), ("workers", ["--workers", "2"])):
            out = tmp_path / kind / where
            code, stdout, stderr = run(kind, *DAY, *extra, "--seeds", "2", *workers, "--out", out)
            assert code == 0, stderr
            tables.append(pd.read_csv(out / "seeds.csv"))
        here, there = tables
        assert here.equals(there) and list(here["seed"]) == [2016, 2017]
        summary = json.loads((tmp_path / kind / "here" / "summary.json").read_text())
        assert len(summary["worlds"]) == 2 and "over 2 world(s)" in stdout
        if kind == "positive-control":
            over = summary["over_seeds"]
            assert over["true_loss_s"]["mean_s"] == pytest.approx(here["true_loss_s"].mean(), rel=1e-4)
            r = over["recovery_ratio"]
            assert r["ratio"] == pytest.approx(
                here["estimated_loss_s"].mean() / here["true_loss_s"].mean(), rel=1e-4
            )
            assert "recovery beyond the bias" in stdout
        else:
            assert summary["over_seeds"]["method_bias_s"]["n"] == 2


def test_rank_check_on_the_bundled_lfb_records(tmp_path: Path) -> None:
    code, stdout, stderr = run("rank-check", "--out", tmp_path)
    assert code == 0, stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["label"] == "REAL DATA" and s["pairs"] == 2602  # the bundled fires with pumps from two stations
    assert 0.5 < s["ranking_accuracy"] < s["ranking_accuracy_gap_over_60s"] < 1
    assert s["observed_loss_when_wrong_s"] > 0 and s["claimed_saving_when_wrong_s"] > 0
    low, high = s["relation"]["slope_ci95"]
    assert low < s["relation"]["slope"] < high
    pairs = pd.read_csv(tmp_path / "pairs.csv")
    assert len(pairs) == s["pairs"] and (pairs["observed_gap_s"] >= 0).all()
    assert "fire engines, not ambulances" in stdout
