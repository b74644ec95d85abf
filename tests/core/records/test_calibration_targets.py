"""The figures calibrate-report adds for the 2016 world (issue 34), on a hand-built day."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from core.io.dataset import read_dataset
from core.records.calibration import (
    calibration_document,
    reap_level_by_hour,
    transport_within,
    utilisation,
)
from tests.core.study.test_estimator import World


def _day(tmp_path: Path, *, escalation: list[tuple[str, int]] | None = None) -> Path:
    w = World(
        vehicles={"F1": ("FRU", "bank"), "A1": ("AEU", "hornsey"), "A2": ("AEU", "rf")},
        roster=[
            ("F1", "07:00:00", "19:00:00", True),
            ("A1", "07:00:00", "19:00:00", True),
            ("A2", "07:00:00", "19:00:00", False),
        ],
    )
    w.call("C1", "10:00:00")  # red1: its clock starts at connect
    w.send("C1", "F1", "10:00:30", arrive="10:05:00", clear="10:30:00")
    w.send("C1", "A1", "10:00:30", arrive="10:15:00", clear="11:00:00", first=False)  # 15 min: within 19
    w.call("C2", "11:00:00")
    w.send("C2", "F1", "11:00:30", arrive="11:06:00", clear="11:30:00")
    w.send("C2", "A1", "11:05:00", arrive="11:25:00", clear="12:00:00", first=False)  # 25 min: missed
    folder = tmp_path / "day"
    w.read(folder)
    if escalation is not None:
        pd.DataFrame([{"start_time": f"2016-01-04T{t}", "level": lv} for t, lv in escalation]).to_csv(
            folder / "escalation.csv", index=False
        )
    return folder


def test_transport_utilisation_and_reap_levels_by_hand(tmp_path: Path) -> None:
    ds = read_dataset(_day(tmp_path, escalation=[("10:00:00", 2), ("11:00:00", 1)]))
    assert transport_within(ds) == pytest.approx(0.5)
    assert transport_within(ds, target_s=25 * 60) == pytest.approx(1.0)
    # busy: F1 29.5 + 29.5 min, A1 59.5 + 55 min; staffed: F1 and A1 12 h each (A2 never logged on)
    u = utilisation(ds)
    assert u == pytest.approx({"FRU": 59 / 720, "AEU": 114.5 / 720})
    levels = reap_level_by_hour(ds)
    assert levels is not None and levels[10] == pytest.approx(2.0) and levels[11] == 1.0 and levels[9] == 1.0
    doc = calibration_document(ds)
    assert doc["transport_within_19min_share"] == pytest.approx(0.5)
    by_name = {t["target"]: t for t in doc["targets"]}
    transport = by_name["transport-capable within 19 min"]
    assert transport["published"] == 0.95 and transport["residual"] == pytest.approx(0.5 - 0.95)
    assert by_name["AEU utilisation"]["published"] is None and by_name["AEU utilisation"]["residual"] is None
    assert (
        by_name["Category A first unit the nearest available"]["synthetic"] is None
    )  # real-style data: unknown


def test_without_roster_or_escalation_the_figures_say_unknown(tmp_path: Path) -> None:
    folder = _day(tmp_path)
    (folder / "shifts.csv").unlink()
    ds = read_dataset(folder)
    assert utilisation(ds) is None and reap_level_by_hour(ds) is None
    doc = calibration_document(ds)
    assert doc["utilisation"] is None and doc["reap_level_by_hour"] is None
