"""A call in Haringey on a Monday morning and four vehicles around it, for the bid and auction tests."""

from __future__ import annotations

from datetime import datetime

import numpy as np
import pytest

from core.dispatch.bids import Bidders, CallInfo
from core.routing.engine import RoutingEngine

WHEN = datetime(2016, 1, 4, 8, 30)


@pytest.fixture
def bidders(engine: RoutingEngine) -> Bidders:
    pts = engine.snap([51.5904, 51.5155, 51.5500, 51.6000], [-0.1097, -0.0922, -0.1400, -0.2000])
    return Bidders(
        vehicle_id=["A1", "F1", "A2", "A3"],
        vehicle_type=["AEU", "FRU", "AEU", "AEU"],
        position=pts,
        home_ccg=["haringey", "city-and-hackney", "camden", "barnet"],
        jobs_done=np.array([3, 1, 0, 6]),
    )


@pytest.fixture
def call(engine: RoutingEngine) -> CallInfo:
    return CallInfo("I1", engine.snap([51.5800], [-0.1100]), WHEN, "haringey", convey_probability=0.7)
