"""A span of the record, read with its margins, gives every call in it the whole record's evaluation."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pytest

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
        view = read_span(folder, day.iloc[0], day.iloc[-1], facts)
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


def test_a_span_from_csv_holds_what_the_same_span_from_parquet_does(demo: Dataset, tmp_path: Path) -> None:
    write_dataset(demo, tmp_path / "csv", fmt="csv")
    lo = demo.incidents["call_time"].min() + pd.Timedelta(days=2)
    span = (lo, lo + pd.Timedelta(hours=30))
    from_parquet = read_dataset(bundled_demo_path(), span=span)
    from_csv = read_dataset(tmp_path / "csv", span=span)
    assert 0 < len(from_parquet.incidents) < len(demo.incidents)
    assert 0 < len(from_parquet.responses) < len(demo.responses)
    assert from_csv.fingerprint() == from_parquet.fingerprint()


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


def test_only_evaluations_that_look_no_further_than_the_margins_are_local() -> None:
    study = {"travel_time": 1.0, "workload": 20.0, "leaving_home_ccg": 60.0}
    assert is_local(study, coverage=False)
    assert not is_local(study, coverage=True)
    assert not is_local({**study, "capability": 120.0}, coverage=False)
    assert not is_local({**study, "coverage_loss": 300.0}, coverage=False)
    assert not is_local(study, coverage=False, idle_model="interpolate")
