from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from bluelight.beside import spare_core
from core.io import bundled_demo_path, open_engine, read_dataset
from core.records.calibration import waiting_calls_by_hour
from core.records.kpis import response_times, summarise
from core.simulation.synth import generated_span
from core.simulation.synth.kept import is_kept
from core.study.negative_control import control_key, control_of
from core.study.positive_control import cheap_of, positive_worlds
from tests.cli.runner import run
from tests.conftest import DATA


def test_generate_validate_and_report(tmp_path: Path) -> None:
    out = tmp_path / "day"
    code, stdout, stderr = run(
        "generate", "--start", "2016-01-05", "--days", "1", "--seed", "3", "--out", out, "--format", "csv"
    )
    assert code == 0, stderr
    assert "(SYNTHETIC, seed 3)" in stdout and "simulating 1 days" in stderr
    assert (out / "incidents.csv").exists() and (out / "dataset.json").exists()
    code, stdout, _ = run("validate", out)
    assert code == 0 and "valid" in stdout and "SYNTHETIC" in stdout
    code, stdout, _ = run("calibrate-report", "--data", out)
    assert code == 0
    assert "Category A within 8 min" in stdout and "65.0%" in stdout and "responses per incident" in stdout


beside_only = pytest.mark.skipif(
    not spare_core(), reason="the control worlds are made beside only with a second core"
)


@pytest.fixture
def worlds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A worlds folder of the test's own (``BLUELIGHT_WORLDS``), not yet made."""
    folder = tmp_path / "worlds"
    monkeypatch.setenv("BLUELIGHT_WORLDS", str(folder))
    return folder


@beside_only
def test_generate_makes_the_control_worlds_beside_the_data_set(tmp_path: Path, worlds: Path) -> None:
    """The worlds experiment's controls read, kept under the very keys they look for: none is simulated again."""
    day = ("generate", "--start", "2016-01-05", "--days", "1", "--seed", "3")
    code, stdout, stderr = run(*day, "--out", tmp_path / "day")
    assert code == 0, stderr
    assert f"control worlds: simulated beside it and kept in {worlds}" in stdout
    kept = sorted(worlds.iterdir())
    assert len(kept) == 3  # the negative control's world, the positive control's pair
    ds, engine = read_dataset(tmp_path / "day"), open_engine()
    span = generated_span(ds)
    assert is_kept(worlds, control_key(span)) and control_of(ds, engine, keep=worlds).kept
    positive_worlds(engine, **cheap_of(span), keep=worlds)  # read back, not made again
    assert sorted(worlds.iterdir()) == kept
    code, stdout, stderr = run(*day, "--out", tmp_path / "again")
    assert code == 0 and f"control worlds: kept already in {worlds}" in stdout, stderr
    code, stdout, stderr = run(*day, "--seed", "4", "--out", tmp_path / "other", "--no-controls")
    assert code == 0 and "control worlds: not made (--no-controls)" in stdout, stderr
    assert sorted(worlds.iterdir()) == kept


@beside_only
def test_generate_leaves_the_control_worlds_out_when_memory_is_short(
    tmp_path: Path, worlds: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two processes that swap are slower than one after the other: the first experiment makes the worlds then."""
    import bluelight.ahead

    monkeypatch.setattr(bluelight.ahead, "free_memory_mb", lambda: 600.0)
    code, stdout, stderr = run("generate", "--start", "2016-01-05", "--days", "1", "--out", tmp_path / "day")
    assert code == 0, stderr
    assert "control worlds: not made (0.6 GB of memory free, and both at once need about 0.8 GB)" in stdout
    assert not worlds.exists() or not any(worlds.iterdir())


def test_generate_needs_start_and_days_together(tmp_path: Path) -> None:
    code, _, stderr = run("generate", "--start", "2016-01-05", "--out", tmp_path / "x")
    assert code == 2 and "give --start and --days together" in stderr


def test_validate_lists_every_problem_and_fails(tmp_path: Path) -> None:
    folder = tmp_path / "bad"
    shutil.copytree(DATA / "datasets" / "tiny", folder)
    inc = pd.read_csv(folder / "incidents.csv", dtype=str)
    inc["category"] = ["red9", "purple"]
    inc.to_csv(folder / "incidents.csv", index=False)
    code, _, stderr = run("validate", folder)
    assert code == 1
    assert "2 problem(s), nothing was loaded" in stderr
    assert "incidents.csv row 1 (line 2), field 'category': 'red9'" in stderr
    assert "incidents.csv row 2 (line 3), field 'category': 'purple'" in stderr


def test_calibrate_report_defaults_to_the_bundled_demo() -> None:
    code, stdout, _ = run("calibrate-report")
    assert code == 0 and "(SYNTHETIC): 7 days" in stdout


def test_calibrate_report_sets_every_category_beside_its_published_proxy(tmp_path: Path) -> None:
    code, stdout, stderr = run(
        "calibrate-report", bundled_demo_path(), "--json", tmp_path / "r" / "report.json"
    )
    assert code == 0, stderr
    doc = json.loads((tmp_path / "r" / "report.json").read_text())
    assert set(doc) >= {"incidents_per_day", "responses_per_incident", "categories", "waiting_calls_by_hour"}
    demo = read_dataset(bundled_demo_path())
    arrived = demo.responses["arrival_time"].notna().sum()
    assert doc["responses_per_incident"] == pytest.approx(arrived / len(demo.incidents))
    assert doc["dispatches_per_incident"] == pytest.approx(len(demo.responses) / len(demo.incidents))
    assert doc["categories"]["green1"]["published"] == {
        "proxy": "C2",
        "mean_s": 1263.0,
        "p90_s": 2624.0,
        "source": "AmbSYS, LAS 2019-07 (OGL v3)",
    }
    a = summarise(response_times(demo))["A"]
    assert doc["categories"]["A"]["mean_s"] == pytest.approx(a.mean_s) and doc["categories"]["A"]["n"] == a.n
    stack = doc["waiting_calls_by_hour"]
    assert len(stack) == 24 and min(stack) >= 0 and max(stack) > 0
    assert (tmp_path / "r" / "report_waiting.html").exists() and "published proxy" in stdout
    # the folder as the argument or as --data, not two different ones
    code, _, stderr = run("calibrate-report", bundled_demo_path(), "--data", tmp_path)
    assert code == 2 and "give the data set once" in stderr


def test_the_stack_counts_calls_between_answer_and_first_dispatch() -> None:
    demo = read_dataset(bundled_demo_path())
    one = demo.incidents.iloc[[0]]
    t0 = one["call_time"].iloc[0].floor("h")
    first = demo.responses[demo.responses["incident_id"] == one["incident_id"].iloc[0]].head(1)
    call = t0 + pd.Timedelta(minutes=10)
    first = first.assign(dispatch_time=call + pd.Timedelta(minutes=30))  # waits 30 minutes of that hour
    ds = dataclasses.replace(demo, incidents=one.assign(call_time=call), responses=first)
    stack = waiting_calls_by_hour(ds)
    hour = call.tz_convert("Europe/London").hour
    assert stack[hour] == pytest.approx(30 / 60, abs=1 / 60) and sum(stack) == pytest.approx(stack[hour])


def test_generate_the_median_week_names_its_rule(tmp_path: Path) -> None:
    code, _, stderr = run(
        "generate", "--median-week", "--start", "2016-01-05", "--days", "1", "--out", tmp_path
    )
    assert code == 2 and "--median-week chooses the week itself" in stderr
