from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from core.dispatch.conveyance import conveyance_auction, read_conveyance_model
from core.errors import ConfigError
from core.io.reference import type1_hospitals
from core.routing.engine import RoutingEngine

WHEN = datetime(2016, 1, 4, 10, 0)
# Whittington Health (no stroke unit) is the nearest type-1 department to Archway; UCH (a HASU) is farther
ARCHWAY = ([51.5655], [-0.1350])


@pytest.fixture(scope="module")
def hospitals(engine: RoutingEngine) -> tuple[list[str], object]:
    h = type1_hospitals()
    return h["hospital_id"].tolist(), engine.snap(h["lat"].to_numpy(), h["lon"].to_numpy())


def test_stroke_goes_to_a_stroke_unit_not_the_nearest(
    engine: RoutingEngine, hospitals: tuple[list[str], object]
) -> None:
    ids, pts = hospitals
    model = read_conveyance_model()
    router = engine.router("blue-light")
    scene = engine.snap(*ARCHWAY)
    fall = conveyance_auction(router, scene, WHEN, "falls", ids, pts, model)
    assert (
        fall.needs is None and fall.winner == fall.nearest
    )  # no specialty: the nearest, handovers being equal
    stroke = conveyance_auction(router, scene, WHEN, "Stroke", ids, pts, model)
    assert stroke.needs == "stroke"
    assert stroke.nearest not in model.specialties["stroke"]
    assert stroke.winner in model.specialties["stroke"] and stroke.winner != stroke.nearest
    assert stroke.bids == pytest.approx((stroke.values * stroke.weights).sum(axis=1))


def test_handover_delays_move_the_patient(
    engine: RoutingEngine, hospitals: tuple[list[str], object], tmp_path: Path
) -> None:
    ids, pts = hospitals
    scene = engine.snap(*ARCHWAY)
    router = engine.router("blue-light")
    base = read_conveyance_model()
    nearest = conveyance_auction(router, scene, WHEN, None, ids, pts, base).nearest
    doc = json.loads(
        Path(str(Path(__file__).parents[3] / "core" / "data" / "auctions" / "conveyance.json")).read_text()
    )
    doc["expected_handover_s"][nearest] = 7200  # a two-hour queue at the nearest A&E
    path = tmp_path / "busy.json"
    path.write_text(json.dumps(doc))
    busy = conveyance_auction(router, scene, WHEN, None, ids, pts, read_conveyance_model(path))
    assert busy.winner != nearest
    assert np.argmin(busy.values[:, 0]) == ids.index(nearest)


def test_bad_conveyance_files(tmp_path: Path) -> None:
    (tmp_path / "c.json").write_text(
        json.dumps({"weights": {"travel_time": 1}, "expected_handover_s": {}, "specialties": {}})
    )
    with pytest.raises(ConfigError, match=r"c.json, field 'weights.handover_delay': missing"):
        read_conveyance_model(tmp_path / "c.json")
