"""Control worlds kept on disk (:mod:`core.simulation.synth.kept`): read back, they give the very same controls."""

from __future__ import annotations

import dataclasses
import shutil
from datetime import date
from pathlib import Path

import numpy as np
import pytest

from core.errors import DataError
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.simulation.synth import generate_dataset
from core.simulation.synth.kept import code_digest, world_key
from core.study.calls import calls_fingerprint
from core.study.experiments import category_a_ids
from core.study.negative_control import bias_for, control_of
from core.study.positive_control import parse_error, run_positive_control

DAY = date(2016, 4, 4)


@pytest.fixture(scope="module")
def day(engine: RoutingEngine) -> Dataset:
    return generate_dataset(engine, start=DAY, days=1, seed=11)


def test_a_kept_control_world_gives_the_same_bias_as_one_simulated_now(
    engine: RoutingEngine, day: Dataset, tmp_path: Path
) -> None:
    ids = category_a_ids(day)
    now = bias_for(day, engine, ids, seed=0)
    first = bias_for(day, engine, ids, seed=0, keep=tmp_path)
    again = bias_for(day, engine, ids, seed=0, keep=tmp_path)
    assert (now.world_kept, first.world_kept, again.world_kept) == (False, False, True)
    assert len(list(tmp_path.iterdir())) == 1
    tables = [calls_fingerprint(c.result.calls) for c in (now, first, again)]
    assert tables[0] == tables[1] == tables[2]
    assert now.result.comparison.n > 50
    # the truth read back places every vehicle where the simulation had it
    simulated, kept = control_of(day, engine), control_of(day, engine, keep=tmp_path)
    vehicles = day.vehicles["vehicle_id"].astype(str).tolist()
    for hour in (3, 12, 20):
        when = day.incidents["call_time"].min() + np.timedelta64(hour, "h")
        assert np.array_equal(simulated.truth.at(vehicles, when), kept.truth.at(vehicles, when))


def test_a_kept_world_cut_short_is_simulated_again(
    engine: RoutingEngine, day: Dataset, tmp_path: Path
) -> None:
    control_of(day, engine, keep=tmp_path)
    (folder,) = tmp_path.iterdir()
    (folder / "responses.parquet").write_bytes(b"not parquet")
    again = control_of(day, engine, keep=tmp_path)
    assert not again.kept and len(again.data.responses) > 0
    assert control_of(day, engine, keep=tmp_path).kept  # and kept whole this time
    shutil.rmtree(folder)
    (tmp_path / "stray").mkdir()  # a folder that is no kept world is left alone
    assert not control_of(day, engine, keep=tmp_path).kept
    assert (tmp_path / "stray").is_dir()


def test_a_data_set_whose_calls_are_not_the_kept_worlds_is_refused(
    engine: RoutingEngine, day: Dataset, tmp_path: Path
) -> None:
    control_of(day, engine, keep=tmp_path)
    edited = dataclasses.replace(day, incidents=day.incidents.iloc[1:])
    with pytest.raises(DataError, match="gives other calls"):
        control_of(edited, engine, keep=tmp_path)


def test_the_positive_controls_worlds_kept_give_the_same_figures(
    engine: RoutingEngine, tmp_path: Path
) -> None:
    options = {"start": DAY, "days": 1, "seed": 11, "error": parse_error("kth:2:0.3")}
    first = run_positive_control(engine, **options, keep=tmp_path)
    again = run_positive_control(engine, **options, keep=tmp_path)
    assert len(list(tmp_path.iterdir())) == 2  # the erring world and the fastest one
    assert first.figures() == again.figures()
    assert first.calls.equals(again.calls)


def test_a_world_is_keyed_by_what_made_it_and_by_the_code(tmp_path: Path) -> None:
    span = {"world": "negative-control", "start": DAY, "days": 1, "seed": 11}
    assert world_key(**span) == world_key(**span)
    assert world_key(**span) != world_key(**{**span, "seed": 12})
    (tmp_path / "core").mkdir()
    source = tmp_path / "core" / "events.py"
    source.write_text("speed = 1\n")
    before = code_digest(tmp_path)
    source.write_text("speed = 2\n")
    code_digest.cache_clear()
    assert code_digest(tmp_path) != before


def test_keeping_a_world_drops_those_other_code_made(
    engine: RoutingEngine, day: Dataset, tmp_path: Path
) -> None:
    old = tmp_path / "made-by-another-version"
    old.mkdir()
    (old / "truth.json").write_text('{"code": "0000000000000000"}')
    control_of(day, engine, keep=tmp_path)
    assert not old.exists() and len(list(tmp_path.glob("*/truth.json"))) == 1
