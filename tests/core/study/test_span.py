"""A span of the record, read with its margins, gives every call in it the whole record's evaluation."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.io.dataset import bundled_demo_path, read_dataset, write_dataset
from core.records.categories import CATEGORY_A
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.calls import calls_fingerprint
from core.study.evaluation import CallEvaluator
from core.study.span import MIN_MARGIN, Known, is_local, known, margins_of, read_span

WAYS = {
    "corrected": {"estimator": "corrected", "neighbourhood": "london"},
    "study": {"estimator": "study", "neighbourhood": "study"},
}


def _category_a_by_day(ds: Dataset) -> list[pd.Series]:
    inc = ds.incidents[ds.incidents["category"].isin([c.value for c in CATEGORY_A])]
    times = inc.set_index("incident_id")["call_time"].sort_values(kind="stable")
    return [day for _, day in times.groupby(times.dt.tz_convert("Europe/London").dt.date)]


def _by_spans(
    folder: Path, facts: Known, days: list[pd.Series], engine: RoutingEngine, way: str
) -> pd.DataFrame:
    tables = []
    for day in days:
        view = read_span(folder, day.iloc[0], day.iloc[-1], facts, day.index.tolist())
        tables.append(CallEvaluator(view, engine, **WAYS[way]).evaluate_many(day.index.tolist()))
    return pd.concat(tables).sort_values("incident_id", kind="stable").reset_index(drop=True)


@pytest.mark.parametrize("way", sorted(WAYS))
def test_each_day_read_alone_with_its_margins_gives_the_whole_weeks_evaluation(
    demo: Dataset, engine: RoutingEngine, way: str
) -> None:
    folder = bundled_demo_path()
    before, after = margins_of(demo)
    facts = Known(demo.fingerprint(), before.total_seconds(), after.total_seconds(), demo.meta.label)
    days = _category_a_by_day(demo)
    ids = [i for day in days for i in day.index]
    whole = CallEvaluator(demo, engine, **WAYS[way]).evaluate_many(ids)
    whole = whole.sort_values("incident_id", kind="stable").reset_index(drop=True)
    assert calls_fingerprint(_by_spans(folder, facts, days, engine, way)) == calls_fingerprint(whole)
    # the control: without the margins, calls near each day's edges are evaluated otherwise (the test can fail)
    bare = Known(facts.fingerprint, 0.0, 0.0, facts.label)
    assert calls_fingerprint(_by_spans(folder, bare, days, engine, way)) != calls_fingerprint(whole)


def test_the_margins_cover_the_longest_shift_and_dispatch_lag(demo: Dataset) -> None:
    before, after = margins_of(demo)
    lag = (
        demo.responses.merge(demo.incidents[["incident_id", "call_time"]], on="incident_id")
        .eval("dispatch_time - call_time")
        .max()
    )
    assert demo.shifts is not None
    assert before == max(MIN_MARGIN, (demo.shifts["end_time"] - demo.shifts["start_time"]).max())
    assert after == max(before, lag)


@pytest.fixture(scope="module")
def demo_csv(demo: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("span") / "csv"
    write_dataset(demo, folder, fmt="csv")
    return folder


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(start_h=st.integers(-48, 24 * 8), length_h=st.integers(0, 72))
def test_a_span_holds_what_its_rule_says_read_from_parquet_or_csv(
    demo: Dataset, demo_csv: Path, start_h: int, length_h: int
) -> None:
    lo = demo.incidents["call_time"].min().floor("D") + pd.Timedelta(hours=start_h)
    hi = lo + pd.Timedelta(hours=length_h)
    from_parquet = read_dataset(bundled_demo_path(), span=(lo, hi))
    inc, resp = from_parquet.incidents, from_parquet.responses
    assert inc["call_time"].between(lo, hi).all()
    assert len(inc) == demo.incidents["call_time"].between(lo, hi).sum()
    under_way = (demo.responses["dispatch_time"] <= hi) & (demo.responses["clear_time"] >= lo)
    assert len(resp) == under_way.sum() and ((resp["dispatch_time"] <= hi) & (resp["clear_time"] >= lo)).all()
    assert len(from_parquet.vehicles) == len(demo.vehicles)  # the small tables whole
    assert read_dataset(demo_csv, span=(lo, hi)).fingerprint() == from_parquet.fingerprint()


def test_a_stamp_stands_for_the_folder_until_one_of_its_files_changes(
    demo: Dataset, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("BLUELIGHT_STAMPS", str(tmp_path / "stamps"))
    folder = tmp_path / "week"
    write_dataset(demo, folder)
    first, read = known(folder)
    assert read is not None and first.fingerprint == demo.fingerprint()
    again, read = known(folder)
    assert read is None and again == first  # the stamp, not the folder, was read
    stations = folder / "stations.parquet"
    os.utime(stations, ns=(stations.stat().st_atime_ns, stations.stat().st_mtime_ns + 1))
    _, read = known(folder)
    assert read is not None  # a file written since: read whole again
    monkeypatch.setenv("BLUELIGHT_STAMPS", "off")
    assert known(folder)[1] is not None
    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("BLUELIGHT_STAMPS", str(tmp_path / "a-file" / "stamps"))  # cannot be made: no failure
    facts, read = known(folder)
    assert read is not None and facts.fingerprint == first.fingerprint


def test_only_evaluations_that_look_no_further_than_the_margins_are_local() -> None:
    study = {"travel_time": 1.0, "workload": 20.0, "leaving_home_ccg": 60.0}
    assert is_local(study, coverage=False)
    assert not is_local(study, coverage=True)
    assert not is_local({**study, "capability": 120.0}, coverage=False)
    assert not is_local({**study, "coverage_loss": 300.0}, coverage=False)
    assert not is_local(study, coverage=False, idle_model="interpolate")
