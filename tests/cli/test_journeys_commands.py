"""The observed-journeys commands end to end: convert, benchmark, calibrate, and the study's question on LFB data."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from core.io import read_profile
from core.io.lfb import bundled_lfb_paths
from core.routing.profiles import NetworkProfile
from tests.cli.runner import run

RECORDS, STATIONS = bundled_lfb_paths()


@pytest.fixture(scope="module")
def journeys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("journeys") / "lfb.csv"
    code, stdout, stderr = run("journeys", "lfb", "--out", out)
    assert code == 0, stderr
    assert "wrote 6,708 journeys (REAL DATA" in stdout and "6,708 usable, 0 skipped" in stderr
    return out


def _first(journeys: Path, n: int, tmp_path: Path) -> Path:
    path = tmp_path / f"first{n}.csv"
    pd.read_csv(journeys).head(n).to_csv(path, index=False)
    return path


def test_journeys_lfb_reports_skipped_rows(tmp_path: Path) -> None:
    records = pd.read_csv(RECORDS).head(5)
    records.loc[1, "first_pump_station"] = "Atlantis"
    records.loc[3, "first_pump_attendance_s"] = None
    records.to_csv(tmp_path / "records.csv", index=False)
    code, _, stderr = run(
        "journeys", "lfb", "--records", tmp_path / "records.csv", "--out", tmp_path / "j.csv"
    )
    assert code == 0, stderr
    assert "5 rows, 3 usable, 2 skipped" in stderr
    assert "skipped records.csv row 2 (line 3), field 'first_pump_station': the station is not in" in stderr
    assert "skipped records.csv row 4 (line 5), field 'first_pump_attendance_s'" in stderr
    assert len(pd.read_csv(tmp_path / "j.csv")) == 3


def test_benchmark_on_observed_journeys(journeys: Path, tmp_path: Path) -> None:
    out = tmp_path / "bench"
    code, stdout, stderr = run("benchmark-engines", "--observed", journeys, "--folds", "5", "--out", out)
    assert code == 0, stderr
    assert "REAL DATA: 6,708 observed journeys" in stdout and "noise floor" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["folds"] == 5 and summary["label"] == "REAL DATA" and summary["delay_model"] == "band"
    assert set(summary["profiles"]) == {"blue-light", "blue-light-literature", "civilian", "straight-line"}
    keys = {"n", "fixed_delay_s", "bias_s", "mae_s", "rmse_s", "median_abs_s", "spearman", "wasserstein_s"}
    for figures in summary["profiles"].values():
        assert keys <= set(figures) and figures["n"] == 6708
    # the bundled blue-light profile was fitted to these journeys: flagged, never passed off as a validation
    assert summary["profiles"]["blue-light"]["in_sample"] is True
    assert summary["profiles"]["straight-line"]["in_sample"] is False
    assert "blue-light *" in stdout and "in-sample, not a validation" in stdout
    bands = {row["band"] for row in summary["by_distance"]["straight-line"]}
    assert {"0-1 km", "1-2 km", "5+ km"} <= bands and len(summary["by_hour"]["civilian"]) == 24
    table = pd.read_parquet(out / "journeys.parquet")
    assert len(table) == 6708 and {"blue-light_s", "fold"} <= set(table.columns)
    assert (out / "figure.html").exists()


def test_calibrate_profile_writes_a_profile_with_its_provenance(journeys: Path, tmp_path: Path) -> None:
    subset = _first(journeys, 1600, tmp_path)
    out = tmp_path / "mine.json"
    code, stdout, stderr = run(
        "calibrate-profile",
        "--observed",
        subset,
        "--base",
        "blue-light-literature",
        "--out",
        out,
        "--folds",
        "3",
    )
    assert code == 0, stderr
    assert "cross-validated" in stdout and "blue-light-literature" in stdout and "mine" in stdout
    profile = read_profile(out)
    assert isinstance(profile, NetworkProfile) and profile.name == "mine" and profile.speed_kph is not None
    provenance = json.loads(out.read_text())["provenance"]
    assert (
        provenance["journeys"] == 1600
        and provenance["folds"] == 3
        and provenance["base"] == "blue-light-literature"
    )
    assert set(provenance["cross_validated"]) == {"blue-light-literature", "mine (fitted)"}
    assert len(provenance["fold_parameters"]) == 3
    # its spread around the predictions, fitted on all 1,600 journeys, read back; scored held-out in provenance
    assert profile.spread is not None and sum(profile.spread.n) == 1600 and profile.spread.offset_s > 0
    held_out = provenance["cross_validated"]["mine (fitted)"]
    assert 0.7 < held_out["coverage_80"] < 0.9 and held_out["crps_s"] < held_out["point_crps_s"]
    assert "spread (held-out, as distributions): CRPS" in stdout
    # scored again on its own journeys, it is in-sample and said to be
    code, stdout, _ = run(
        "benchmark-engines", "--observed", subset, "--profile", out, "--folds", "3", "--out", tmp_path / "b"
    )
    assert code == 0 and "mine *" in stdout
    assert "as distributions" in stdout
    scored = json.loads((tmp_path / "b" / "summary.json").read_text())["profiles"]["mine"]
    assert {"crps_s", "coverage_80", "coverage_50", "pit_ks", "w1_sampled_s", "point_crps_s"} <= set(scored)


def test_a_calibration_with_too_few_journeys_writes_nothing(journeys: Path, tmp_path: Path) -> None:
    out = tmp_path / "never.json"
    code, _, stderr = run(
        "calibrate-profile", "--observed", _first(journeys, 150, tmp_path), "--out", out, "--folds", "2"
    )
    assert code == 1 and "too few to fit" in stderr and "nothing was fitted" in stderr
    assert not out.exists()


def test_bad_journeys_file_names_file_row_and_field(journeys: Path, tmp_path: Path) -> None:
    frame = pd.read_csv(journeys).head(20)
    frame.loc[3, "observed_s"] = -4
    frame.loc[7, "depart_time"] = "soon"
    frame.to_csv(tmp_path / "bad.csv", index=False)
    code, _, stderr = run("benchmark-engines", "--observed", tmp_path / "bad.csv", "--out", tmp_path / "o")
    assert code == 1
    assert "bad.csv row 4 (line 5), field 'observed_s': -4 is not in (0, 7200] seconds" in stderr
    assert "bad.csv row 8 (line 9), field 'depart_time': 'soon' is not an ISO date-time" in stderr
    assert not (tmp_path / "o" / "summary.json").exists()


def test_experiment_on_real_lfb_dispatches(tmp_path: Path) -> None:
    records = tmp_path / "records.csv"
    pd.read_csv(RECORDS).head(400).to_csv(records, index=False)
    out = tmp_path / "lfb"
    code, stdout, stderr = run("experiment", "--observed-lfb", records, "--stations", STATIONS, "--out", out)
    assert code == 0, stderr
    assert "REAL DATA" in stdout and "every station available" in stdout and "own ground" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["label"] == "REAL DATA" and summary["calls"] == 400
    split = summary["split"]
    assert split["own ground"]["calls"] + split["outside own ground"]["calls"] == 400
    assert split["outside own ground"]["share_different"] > split["own ground"]["share_different"]
    low, high = summary["paired_ci95_s"]
    assert low <= summary["mean_a_s"] - summary["mean_b_s"] <= high
    calls = pd.read_parquet(out / "calls.parquet")
    assert (calls["winner_travel_s"] <= calls["historical_travel_s"] + 1e-9).all()
    # both figures: the engine's gain, and the gain expected once its error on these records' pairs is carried in
    real = summary["expected_real_gain_s"]
    assert real["in_sample"] is True and real["n"] == 400 and "expected real gain" in stdout
    assert real["ci95_s"][0] <= real["mean_s"] <= real["ci95_s"][1]


def test_experiment_needs_a_condition_or_observed_data() -> None:
    code, _, stderr = run("experiment")
    assert code == 2 and "give --condition or --observed-lfb" in stderr
