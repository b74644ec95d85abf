"""The live coverage factor on a tiny world whose answers are worked out by hand."""

from __future__ import annotations

from datetime import date

import numpy as np
import pandas as pd
import pytest

from core.clock import LONDON_TZ
from core.dispatch.coverage import DemandSurface, coverage_loss_per_hour, reach_m
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.evaluation import CallEvaluator
from tests.conftest import demo_day

# two places 12 km apart (much more than the 3.8 km reach): A in the City, B out west
A = (51.5155, -0.0922)
B = (51.5155, -0.2650)
NEAR_A = (51.5170, -0.0950)  # 0.3 km from A


def _incidents(rows: list[tuple[str, str, tuple[float, float], str]]) -> pd.DataFrame:
    """(local time, category, place, id) rows as an incidents table."""
    return pd.DataFrame(
        {
            "incident_id": [r[3] for r in rows],
            "call_time": pd.to_datetime([r[0] for r in rows]).tz_localize(LONDON_TZ).tz_convert("UTC"),
            "category": [r[1] for r in rows],
            "lat": [r[2][0] for r in rows],
            "lon": [r[2][1] for r in rows],
        }
    )


@pytest.fixture
def surface() -> DemandSurface:
    """Two days of history (4 and 5 January), then the day replayed (6 January)."""
    return DemandSurface(
        _incidents(
            [
                ("2016-01-04 10:05", "red1", A, "1"),
                ("2016-01-04 10:40", "red2", A, "2"),
                ("2016-01-05 10:15", "red2", A, "3"),
                ("2016-01-05 10:50", "red1", B, "4"),
                ("2016-01-05 10:20", "green2", B, "5"),  # not Category A: not demand for the 8-minute cover
                ("2016-01-06 10:30", "red1", B, "6"),  # the replayed day's own call: must not count
                ("2016-01-06 10:31", "red1", B, "7"),
            ]
        )
    )


def _rate_at(surface: DemandSurface, day: date, hour: int, place: tuple[float, float]) -> float:
    rates, _ = surface.rates(day, hour)
    cell = surface.grid.cell([place[0]], [place[1]])[0]
    return float(rates[np.searchsorted(surface.demand_cells, cell)])


def test_rates_by_hand_from_the_days_before(surface: DemandSurface) -> None:
    # 4 Category A calls at 10:xx over 2 days: London 2 calls/h at 10:00; A has 3 of 4, B 1 of 4
    wed_10 = 2 * 24 + 10  # Wednesday 6 January, 10:00, as hour of week
    assert _rate_at(surface, date(2016, 1, 6), wed_10, A) == pytest.approx(1.5)
    assert _rate_at(surface, date(2016, 1, 6), wed_10, B) == pytest.approx(0.5)
    assert surface.rates(date(2016, 1, 6), wed_10 + 1)[0].sum() == 0  # nothing was ever called at 11:00
    assert surface.rates(date(2016, 1, 6), wed_10)[1] == "days before"
    assert surface.days_of_history(date(2016, 1, 6)) == 2


def test_the_first_day_uses_the_other_days(surface: DemandSurface) -> None:
    # 4 January has no day before it: 5 and 6 January stand in (their Category A calls at 10:xx: A 1, B 3)
    mon_10 = 10
    rates, source = surface.rates(date(2016, 1, 4), mon_10)
    assert source == "other days"
    assert rates.sum() == pytest.approx(2.0)  # 4 calls at 10:xx over 2 days
    assert _rate_at(surface, date(2016, 1, 4), mon_10, B) == pytest.approx(1.5)


def test_a_weeks_history_gives_each_hour_of_week_its_own_rate() -> None:
    rows = [(f"2016-01-{4 + d:02d} 09:10", "red1", A, f"a{d}") for d in range(7)]
    rows += [("2016-01-04 09:20", "red1", A, "extra"), ("2016-01-04 09:30", "red1", A, "extra2")]
    s = DemandSurface(_incidents(rows))
    # Mondays at 09:00 saw 3 calls in one Monday; Tuesdays 1
    assert _rate_at(s, date(2016, 1, 11), 9, A) == pytest.approx(3.0)
    assert _rate_at(s, date(2016, 1, 11), 24 + 9, A) == pytest.approx(1.0)


def test_coverage_loss_by_hand(surface: DemandSurface) -> None:
    snap = surface.snapshot(date(2016, 1, 6), 2 * 24 + 10)
    lat = np.array([NEAR_A[0], B[0]])
    lon = np.array([NEAR_A[1], B[1]])
    alone = coverage_loss_per_hour(snap, lat, lon, np.zeros(0), np.zeros(0))
    assert alone.tolist() == pytest.approx([1.5, 0.5])  # each is the only cover of its place
    # another idle vehicle at A, London-wide (not a bidder): A's cover stays, B's does not
    backed = coverage_loss_per_hour(snap, lat, lon, np.array([A[0]]), np.array([A[1]]))
    assert backed.tolist() == pytest.approx([0.0, 0.5])
    # two bidders at the same place cover each other
    both = coverage_loss_per_hour(snap, lat[[0, 0]], lon[[0, 0]], np.zeros(0), np.zeros(0))
    assert both.tolist() == [0.0, 0.0]
    # a vehicle outside the grid reaches nothing and is no cover
    far = coverage_loss_per_hour(snap, np.array([53.0]), np.array([-2.0]), np.zeros(0), np.zeros(0))
    assert far.tolist() == [0.0]


def test_reach_is_the_documented_straight_line() -> None:
    assert reach_m() == pytest.approx(480 * 40 / 3.6 / 1.4)  # 3.81 km
    lat0 = 51.5155
    lon_at = A[1] + np.array([3.0, 4.6]) / (111.195 * np.cos(np.radians(lat0)))  # 3.0 km and 4.6 km east of A
    s = DemandSurface(_incidents([("2016-01-04 10:05", "red1", A, "1")]))
    snap = s.snapshot(date(2016, 1, 5), 24 + 10)
    loss = coverage_loss_per_hour(snap, np.full(2, lat0), lon_at, np.zeros(0), np.zeros(0))
    assert loss[0] == pytest.approx(1.0) and loss[1] == 0.0


def test_the_evaluator_bids_with_live_coverage(demo: Dataset, engine: RoutingEngine) -> None:
    study = CallEvaluator(demo, engine)
    assert study.demand is None  # weight 0 and not asked for: not computed
    shown = CallEvaluator(demo, engine, coverage=True)
    calls = demo.calls_on(demo_day(4), categories=["red1", "red2"])["incident_id"].iloc[::8].tolist()
    values = []
    for iid in calls:
        plain, live = study.evaluate(iid), shown.evaluate(iid)
        assert live.winner_vehicle == plain.winner_vehicle  # weight 0: shown, never deciding
        if live.bids is not None:
            col = live.bids.values[:, live.bids.factors.index("coverage_loss")]
            values.append(col)
            # a bidder sharing its cell with another idle vehicle covers nothing alone
            road = engine.net.on_road(live.idle.lat, live.idle.lon)  # where they bid from
            cells = shown.demand.grid.cell(road.lat, road.lon)
            shared = np.array([np.sum(cells == c) > 1 for c in cells])
            assert (col[shared] == 0).all()
    v = np.concatenate(values)
    assert len(v) > 100 and (v >= 0).all() and np.isfinite(v).all()
    assert 0.02 < (v > 0).mean() < 0.9  # live: some bidders alone cover demand, most do not
    # in calls per hour of Category A demand: at most London's whole rate at that hour
    assert v.max() < shown.demand.snapshot_at(pd.Timestamp(f"{demo_day(4)} 12:00", tz="UTC")).rate.sum() * 2
