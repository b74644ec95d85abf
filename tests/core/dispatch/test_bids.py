from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.dispatch import BidContext, Bidders, CallInfo, compute_bids, read_weights
from core.dispatch.bids import FACTORS
from core.dispatch.coverage import DemandSurface
from core.errors import ConfigError
from core.routing.engine import RoutingEngine
from tests.core.dispatch.conftest import WHEN


def test_study_weights_pick_the_fastest_and_breakdowns_sum(
    engine: RoutingEngine, bidders: Bidders, call: CallInfo
) -> None:
    ctx = BidContext(router=engine.router("blue-light"))
    table = compute_bids(bidders, call, ctx, read_weights("study"))
    times = engine.router("blue-light").many_to_one(bidders.position, call.target, depart=WHEN)
    assert table.bids == pytest.approx(times)  # travel time, weight 1: the study's bid
    assert table.winner == int(np.argmin(times))
    assert table.contributions.sum(axis=1) == pytest.approx(table.bids)
    assert table.factors[0] == "travel_time" and table.deliberation_s >= 0


def test_other_factors(engine: RoutingEngine, bidders: Bidders, call: CallInfo) -> None:
    ctx = BidContext(router=engine.router("blue-light"))
    table = compute_bids(bidders, call, ctx, read_weights("balanced"))
    col = {name: table.values[:, i] for i, name in enumerate(table.factors)}
    assert col["capability"].tolist() == [0.0, 0.7, 0.0, 0.0]  # the FRU cannot convey
    assert col["leaving_home_ccg"].tolist() == [0.0, 1.0, 1.0, 1.0]
    assert col["workload"].tolist() == [3.0, 1.0, 0.0, 6.0]
    assert table.contributions.sum(axis=1) == pytest.approx(table.bids)
    assert table.contributions[1, table.factors.index("capability")] == pytest.approx(0.7 * 120)


def test_late_risk_is_the_chance_of_missing_the_target(
    engine: RoutingEngine, bidders: Bidders, call: CallInfo
) -> None:
    """From the profile's spread: rising with the drive, and between 0 and 1; a point mass without a spread."""
    import dataclasses

    from core.dispatch.bids import late_risk_of

    router = engine.router("blue-light")
    timed = dataclasses.replace(call, target_s=480.0)
    table = compute_bids(bidders, timed, BidContext(router=router), {"travel_time": 1.0, "late_risk": 300.0})
    col = {name: table.values[:, i] for i, name in enumerate(table.factors)}
    travel, risk = col["travel_time"], col["late_risk"]
    assert ((risk >= 0) & (risk <= 1)).all()
    order = np.argsort(travel)
    assert (np.diff(risk[order]) >= -1e-12).all() and risk[order][-1] > risk[order][0]
    spread = router.profile.spread
    assert spread is not None
    assert risk == pytest.approx(1 - spread.within(travel, 480.0))
    assert table.bids == pytest.approx(travel + 300.0 * risk)
    assert (
        compute_bids(
            bidders, call, BidContext(router=router), {"travel_time": 1.0, "late_risk": 300.0}
        ).values[:, table.factors.index("late_risk")]
        == 0
    ).all()  # no target: no risk to weigh
    plain = engine.router("civilian")  # a profile with no spread: a point mass
    t = np.array([100.0, 480.0, 481.0, np.inf])
    assert late_risk_of(t, 480.0, plain).tolist() == [0.0, 0.0, 1.0, 1.0]


def test_coverage_loss_is_highest_for_the_only_cover(
    engine: RoutingEngine, bidders: Bidders, call: CallInfo
) -> None:
    rng = np.random.default_rng(0)
    # a day of Category A demand at 08:xx around Barnet, where only A3 is, and around central London, where F1
    # and another idle car are
    n = 100
    incidents = pd.DataFrame(
        {
            "incident_id": [str(i) for i in range(2 * n)],
            "call_time": pd.Timestamp("2016-01-03 08:00", tz="UTC")
            + pd.to_timedelta(rng.uniform(0, 3599, 2 * n), "s"),
            "category": "red2",
            "lat": np.r_[51.60 + rng.normal(0, 0.003, n), 51.515 + rng.normal(0, 0.003, n)],
            "lon": np.r_[-0.20 + rng.normal(0, 0.005, n), -0.092 + rng.normal(0, 0.005, n)],
        }
    )
    snap = DemandSurface(incidents).snapshot(WHEN.date(), 8)  # Monday 08:00, a day after the history
    ctx = BidContext(
        router=engine.router("blue-light"),
        coverage=snap,
        other_idle_lat=np.array([51.5160]),
        other_idle_lon=np.array([-0.0930]),
    )
    loss = compute_bids(bidders, call, ctx, {"coverage_loss": 1.0}).values[:, 1]
    assert loss[3] == pytest.approx(
        100, rel=0.05
    )  # A3 alone covers (nearly) all of Barnet's 100 calls an hour
    assert loss[1] == 0.0  # F1's area stays covered by the other car
    assert (loss >= 0).all() and loss.sum() <= 2 * n + 1e-9


def test_unknown_factor_and_preset(engine: RoutingEngine, bidders: Bidders, call: CallInfo) -> None:
    with pytest.raises(ConfigError, match="unknown bid factor"):
        compute_bids(bidders, call, BidContext(router=engine.router("blue-light")), {"charisma": 1.0})
    with pytest.raises(ConfigError, match="every bid weight is zero"):
        compute_bids(bidders, call, BidContext(router=engine.router("blue-light")), {})
    with pytest.raises(ConfigError, match="no weights preset 'greedy'"):
        read_weights("greedy")


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ('{"study": {"travel_time": NaN}}', "'travel_time' is nan"),
        ('{"study": {"travel_time": 1e309}}', "'travel_time' is inf"),
        ('{"study": {"travel_time": 1.0, "workload": -20}}', "'workload' is -20"),
        ('{"study": {"travel_time": true}}', "'travel_time' is True"),
        ('{"study": {"travel_time": "1"}}', "'travel_time' is '1'"),
        ('{"study": [1, 2]}', "must be an object of factor: weight"),
        ("[1, 2]", "no weights preset 'study'"),
        ('{"travel_time": 1.0, "charisma": 2}', "unknown bid factor(s) charisma"),
        ("{not json", "not a valid weights file"),
    ],
)
def test_weights_files_that_are_not_a_policy_are_refused(tmp_path: Path, text: str, why: str) -> None:
    path = tmp_path / "w.json"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(why)) as err:
        read_weights(path=path)
    assert str(path) in str(err.value)


def test_a_flat_weights_file_is_one_preset(tmp_path: Path) -> None:
    path = tmp_path / "w.json"
    path.write_text('{"travel_time": 1, "workload": 20.5}')
    assert read_weights(path=path) == {"travel_time": 1.0, "workload": 20.5}


_JSON = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=12),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.sampled_from([*FACTORS, "study", "x"]), inner, max_size=5)
    ),
    max_leaves=12,
)


@settings(max_examples=200, deadline=None)
@given(doc=_JSON)
def test_any_weights_file_gives_valid_weights_or_a_config_error(
    tmp_path_factory: pytest.TempPathFactory, doc: object
) -> None:
    path = tmp_path_factory.mktemp("w") / "w.json"
    path.write_text(json.dumps(doc))
    try:
        weights = read_weights(path=path)
    except ConfigError:
        return
    assert set(weights) <= set(FACTORS) and any(weights.values())
    assert all(math.isfinite(w) and w >= 0 for w in weights.values())
