"""The calibration search (core.simulation.synth.calibrate): on a tiny world it finds the parameter that made
the targets."""

from __future__ import annotations

import math
from datetime import date

import pytest

from core.errors import ConfigError
from core.routing.engine import RoutingEngine
from core.simulation.synth import generate_dataset, read_synth_config
from core.simulation.synth.calibrate import apply_parameters, grid_points, grid_search, loss, pooled_figures

TINY = {"demand.incidents_per_day": 400.0, "fleet.min_aeu_per_station": 0, "fleet.fru_units": 12}
"""A London with a seventh of the calls and cars (and no per-station minimum), so a day generates in a second."""


def test_a_known_fleet_size_is_recovered_from_another_seed(engine: RoutingEngine) -> None:
    tiny = apply_parameters(read_synth_config(), TINY)
    day = date(2016, 3, 8)

    def evaluate(point: dict[str, float]) -> dict[str, float]:
        return pooled_figures(
            [generate_dataset(engine, start=day, days=1, seed=2, config=apply_parameters(tiny, point))]
        )

    truth = apply_parameters(tiny, {"fleet.aeu_units": 40})
    made = pooled_figures([generate_dataset(engine, start=day, days=1, seed=1, config=truth)])
    targets = {k: {"value": v} for k, v in made.items() if k.endswith(("mean_s", "p90_s"))}
    rows, best = grid_search(evaluate, {"fleet.aeu_units": [25, 40, 70]}, targets)
    assert best.parameters == {"fleet.aeu_units": 40}
    assert [r.parameters["fleet.aeu_units"] for r in rows] == [25, 40, 70]
    assert rows[0].loss > best.loss and rows[2].loss > best.loss


def test_grid_points_and_the_distance() -> None:
    assert grid_points({"a": [1, 2], "b": [5]}) == [{"a": 1, "b": 5}, {"a": 2, "b": 5}]
    targets = {"x": {"value": 100.0}, "s": {"value": 0.65, "tolerance": 0.05, "weight": 2}}
    assert loss({"x": 100.0, "s": 0.65}, targets) == 0
    assert loss({"x": 200.0, "s": 0.70}, targets) == pytest.approx(math.log(2) ** 2 + 2 * 1.0)
    assert loss({"x": math.nan, "s": 0.65}, targets) == math.inf


def test_parameters_keep_their_type_and_unknown_ones_are_refused() -> None:
    config = apply_parameters(
        read_synth_config(), {"fleet.aeu_units": 301.6, "job_cycle.handover_median_s": 900}
    )
    assert config.fleet.aeu_units == 302 and isinstance(config.fleet.aeu_units, int)
    assert config.job_cycle["handover_median_s"] == 900
    with pytest.raises(ConfigError, match=r"'fleet\.wheels'"):
        apply_parameters(config, {"fleet.wheels": 4})
    handling = apply_parameters(config, {"job_cycle.call_handling_median_s.green3": 1500}).job_cycle
    assert handling["call_handling_median_s"]["green3"] == 1500
    assert (
        handling["call_handling_median_s"]["green4"] == config.job_cycle["call_handling_median_s"]["green4"]
    )
    with pytest.raises(ConfigError, match=r"'job_cycle\.call_handling_median_s\.green9'"):
        apply_parameters(config, {"job_cycle.call_handling_median_s.green9": 1})
    triggers = apply_parameters(config, {"reap.stack_calls": [20, 40, 60]}).reap.stack_calls
    assert triggers == (20.0, 40.0, 60.0)  # one per level, a tuple as the rules keep it
    with pytest.raises(ConfigError, match=r"'reap\.stack_calls': a list expected"):
        apply_parameters(config, {"reap.stack_calls": 20})
    with pytest.raises(ConfigError, match=r"'fleet\.aeu_units': a number expected"):
        apply_parameters(config, {"fleet.aeu_units": [300]})


def test_the_bundled_configuration_is_the_searchs_chosen_point() -> None:
    """What the world runs with is exactly what the last search chose (``--apply``), not a value set beside it."""
    import json
    from importlib import resources
    from pathlib import Path

    synth = Path(str(resources.files("core") / "data" / "synth"))
    result = json.loads((synth / "calibration_result.json").read_text())
    config = read_synth_config()
    assert apply_parameters(config, result["best"]["parameters"]) == config
    search = json.loads((synth / "calibration_search.json").read_text())
    assert result["search"] == "calibration_search.json" and set(result["best"]["parameters"]) == set(
        search["grid"]
    )
