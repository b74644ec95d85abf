from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from core.coords import haversine_m
from core.dispatch.batch import BatchRules
from core.dispatch.coverage import DemandSurface
from core.dispatch.policies import FastestPolicy
from core.dispatch.policy import Candidates, Request, VehicleType
from core.errors import ConfigError
from core.routing.engine import RoutingEngine
from core.simulation.events import simulate
from core.simulation.model import Calls, Fleet, Hospitals, JobCycle, SimulationResult
from core.simulation.true_positions import TruePositions

AEU, FRU = VehicleType.AEU, VehicleType.FRU
EPOCH = pd.Timestamp("2016-01-04 00:00", tz="UTC")
HORNSEY = (51.5904, -0.1097)
NO_NOISE = JobCycle(
    mobilise_station_s=60,
    mobilise_road_s=10,
    mobilise_sigma=0.0,
    travel_sigma=0.0,
    candidates_k=5,
    avl_lag_s=0.0,
)


def calls(*rows: dict[str, object]) -> Calls:
    base = {
        "ready_s": 0.0,
        "ccg_idx": 0,
        "priority": 1,
        "urgent": True,
        "want_fru": False,
        "n_aeu": 1,
        "scene_aeu_s": 600.0,
        "scene_fru_s": 300.0,
        "convey": False,
        "handover_s": 900.0,
        "second_hospital": False,
        "category_a": True,
    }
    full = [base | r for r in rows]
    col = lambda k, dt=float: np.array([r[k] for r in full], dtype=dt)  # noqa: E731
    return Calls(
        incident_id=[f"I{i}" for i in range(len(full))],
        t_s=col("t_s"),
        ready_s=col("ready_s"),
        lat=col("lat"),
        lon=col("lon"),
        ccg_idx=col("ccg_idx", np.int64),
        priority=col("priority", np.int64),
        urgent=col("urgent", bool),
        want_fru=col("want_fru", bool),
        n_aeu=col("n_aeu", np.int64),
        scene_aeu_s=col("scene_aeu_s"),
        scene_fru_s=col("scene_fru_s"),
        convey=col("convey", bool),
        handover_s=col("handover_s"),
        second_hospital=col("second_hospital", bool),
        category_a=col("category_a", bool),
    )


def fleet(types: list[int], *, shift_end_s: float = 86_400.0) -> Fleet:
    n = len(types)
    return Fleet(
        vehicle_id=[f"V{i}" for i in range(n)],
        vtype=np.array(types, dtype=np.int64),
        station_lat=np.full(n, HORNSEY[0]),
        station_lon=np.full(n, HORNSEY[1]),
        home_ccg_idx=np.zeros(n, np.int64),
        shift_start_s=np.zeros(n),
        shift_end_s=np.full(n, shift_end_s),
        shift_vehicle=np.arange(n),
    )


ROYAL_FREE = Hospitals(["RAL01"], np.array([51.5532]), np.array([-0.1654]))


def run(engine: RoutingEngine, c: Calls, f: Fleet, policy: object | None = None) -> pd.DataFrame:
    return simulate(
        engine,
        c,
        f,
        ROYAL_FREE,
        policy or FastestPolicy(engine),
        NO_NOISE,
        epoch=EPOCH,
        rng=np.random.default_rng(0),
    ).responses


def test_one_job_is_timed_by_the_router(engine: RoutingEngine) -> None:
    c = calls({"t_s": 3600.0, "ready_s": 60.0, "lat": 51.5800, "lon": -0.1100})
    r = run(engine, c, fleet([AEU])).iloc[0]
    pts = engine.snap([HORNSEY[0], 51.58], [HORNSEY[1], -0.11])
    drive = engine.router("blue-light").one_to_one(pts[0], pts[1], depart=1)  # Monday 01:00
    assert r["dispatch_s"] == 3660.0
    assert r["arrival_s"] == pytest.approx(3660.0 + 60.0 + drive)
    assert r["clear_s"] == pytest.approx(r["arrival_s"] + 600.0)
    assert not r["conveyed"] and r["first_responder"]


def test_a_waiting_call_takes_the_next_free_ambulance(engine: RoutingEngine) -> None:
    c = calls(
        {"t_s": 0.0, "lat": 51.5800, "lon": -0.1100},
        {"t_s": 100.0, "lat": 51.5700, "lon": -0.1000, "priority": 3},
    )
    r = run(engine, c, fleet([AEU])).set_index("call")
    assert r.loc[1, "dispatch_s"] == pytest.approx(r.loc[0, "clear_s"])  # queued until the only AEU cleared
    assert r.loc[1, "dispatch_lat"] == pytest.approx(51.58, abs=0.01)  # sent on from where it cleared


def test_conveyance_goes_to_hospital_and_clears_there(engine: RoutingEngine) -> None:
    c = calls({"t_s": 0.0, "lat": 51.5800, "lon": -0.1100, "convey": True})
    r = run(engine, c, fleet([AEU])).iloc[0]
    assert r["conveyed"] and r["hospital"] == 0
    assert (r["clear_lat"], r["clear_lon"]) == (51.5532, -0.1654)
    assert r["clear_s"] > r["arrival_s"] + 600.0 + 900.0  # scene, the drive, then the handover


def test_fru_then_aeu_and_car_replaced_by_ambulance(engine: RoutingEngine) -> None:
    both = run(engine, calls({"t_s": 0.0, "lat": 51.58, "lon": -0.11, "want_fru": True}), fleet([AEU, FRU]))
    assert both["vtype"].tolist() == [FRU, AEU] and both["first_responder"].tolist() == [True, False]
    # a car-only plan with no car on shift gets an ambulance
    alone = run(
        engine, calls({"t_s": 0.0, "lat": 51.58, "lon": -0.11, "want_fru": True, "n_aeu": 0}), fleet([AEU])
    )
    assert alone["vtype"].tolist() == [AEU]


def test_shift_end_waits_for_the_job_and_nobody_works_off_shift(engine: RoutingEngine) -> None:
    c = calls({"t_s": 0.0, "lat": 51.58, "lon": -0.11}, {"t_s": 5000.0, "lat": 51.57, "lon": -0.10})
    r = run(engine, c, fleet([AEU], shift_end_s=300.0))
    assert r["call"].tolist() == [0]  # the second call finds nobody on shift
    assert r["clear_s"].iloc[0] > 300.0  # the first job ran past the shift end


class SpyPolicy:
    """Records what it was offered; always takes the nearest."""

    def __init__(self) -> None:
        self.offers: list[tuple[float, list[int]]] = []

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        self.offers.append((request.t_s, candidates.vehicle.tolist()))
        return 0


def test_policies_are_only_offered_idle_vehicles(engine: RoutingEngine) -> None:
    rng = np.random.default_rng(1)
    rows = [
        {"t_s": float(t), "lat": 51.55 + rng.uniform(-0.03, 0.03), "lon": -0.1 + rng.uniform(-0.05, 0.05)}
        for t in np.sort(rng.uniform(0, 7200, 40))
    ]
    spy = SpyPolicy()
    r = run(engine, calls(*rows), fleet([AEU] * 6), spy)
    for t, offered in spy.offers:
        busy = r[(r["dispatch_s"] < t) & (r["clear_s"] > t)]["vehicle"]
        assert not set(offered) & set(busy)
    per_vehicle = r.sort_values("dispatch_s").groupby("vehicle")
    for _, jobs in per_vehicle:
        assert (jobs["dispatch_s"].to_numpy()[1:] >= jobs["clear_s"].to_numpy()[:-1]).all()


def two_stations(types: list[int], stations: list[tuple[float, float]]) -> Fleet:
    n = len(types)
    return Fleet(
        vehicle_id=[f"V{i}" for i in range(n)],
        vtype=np.array(types, dtype=np.int64),
        station_lat=np.array([s[0] for s in stations]),
        station_lon=np.array([s[1] for s in stations]),
        home_ccg_idx=np.zeros(n, np.int64),
        shift_start_s=np.zeros(n),
        shift_end_s=np.full(n, 86_400.0),
        shift_vehicle=np.arange(n),
    )


NEAR, FAR = (51.5800, -0.1150), (51.5300, -0.0500)


def test_the_first_unit_of_either_type_when_asked(engine: RoutingEngine) -> None:
    def sent(plan: dict[str, object], types: list[int], *, any_type: bool) -> list[int]:
        c = calls({"t_s": 0.0, "lat": 51.58, "lon": -0.11, **plan})
        out = simulate(
            engine,
            c,
            two_stations(types, [NEAR, FAR]),
            ROYAL_FREE,
            FastestPolicy(engine),
            NO_NOISE,
            epoch=EPOCH,
            rng=np.random.default_rng(0),
            first_unit_any_type=any_type,
        )
        return out.responses.sort_values("dispatch_s", kind="stable")["vtype"].tolist()

    # an ambulance-only plan with a car nearer: held to the plan, the far AEU; either type, the car first, then the AEU
    assert sent({}, [FRU, AEU], any_type=False) == [AEU]
    assert sent({}, [FRU, AEU], any_type=True) == [FRU, AEU]
    # car first then ambulance, with the ambulance nearer: either type sends the AEU, which stands for both
    assert sent({"want_fru": True}, [AEU, FRU], any_type=False) == [FRU, AEU]
    assert sent({"want_fru": True}, [AEU, FRU], any_type=True) == [AEU]
    # "either type" is for Category A's first unit only: a green call keeps its plan's types (issue 33)
    assert sent({"category_a": False}, [FRU, AEU], any_type=True) == [AEU]
    assert sent({"want_fru": True, "category_a": False}, [AEU, FRU], any_type=True) == [FRU, AEU]


def test_the_moves_replay_where_every_vehicle_was_when_sent(engine: RoutingEngine) -> None:
    rng = np.random.default_rng(7)
    rows = [
        {"t_s": float(t), "lat": 51.55 + rng.uniform(-0.03, 0.03), "lon": -0.1 + rng.uniform(-0.05, 0.05)}
        for t in np.sort(rng.uniform(0, 6 * 3600, 60))
    ]
    f = two_stations([AEU] * 3 + [FRU] * 2, [NEAR, FAR, HORNSEY, NEAR, FAR])
    result = simulate(
        engine,
        calls(*rows),
        f,
        ROYAL_FREE,
        FastestPolicy(engine),
        NO_NOISE,
        epoch=EPOCH,
        rng=np.random.default_rng(0),
    )
    truth = TruePositions(f.vehicle_id, f.station_lat, f.station_lon, result.moves, EPOCH)
    r = result.responses.sort_values("dispatch_s")
    from_queue = (
        r["dispatch_s"] == r.groupby("vehicle")["clear_s"].shift()
    )  # sent on as it cleared: never idle
    assert from_queue.any()
    on_road = 0
    for row in r[~from_queue].itertuples():
        v = int(row.vehicle)
        lat, lon = truth.at([f"V{v}"], EPOCH + pd.Timedelta(seconds=row.dispatch_s))
        home = (lat[0], lon[0]) == (f.station_lat[v], f.station_lon[v])
        if home:  # sent from its station: the station's snapped point
            pt = engine.snap([lat[0]], [lon[0]])
        else:  # sent from the road: the road node nearest its straight-line position
            pt = engine.net.on_road(lat, lon)
            on_road += 1
        assert haversine_m(pt.lat[0], pt.lon[0], row.dispatch_lat, row.dispatch_lon) < 1.0
    assert on_road >= 5  # the replay was tested on vehicles on their way home, not just at stations


def test_driving_counts_every_leg_and_not_the_rest_of_a_way_home_cut_short(engine: RoutingEngine) -> None:
    def sim(c: Calls) -> SimulationResult:
        return simulate(
            engine,
            c,
            fleet([AEU]),
            ROYAL_FREE,
            FastestPolicy(engine),
            NO_NOISE,
            epoch=EPOCH,
            rng=np.random.default_rng(0),
        )

    first = {"t_s": 0.0, "lat": 51.55, "lon": -0.05}
    alone = sim(calls(first))
    r0, home = alone.responses.iloc[0], alone.moves.iloc[-1]
    to_scene = r0["arrival_s"] - r0["dispatch_s"] - NO_NOISE.mobilise_station_s
    assert home["start_s"] == r0["clear_s"] and home["end_s"] > home["start_s"]
    assert alone.driving_s == pytest.approx(to_scene + home["end_s"] - home["start_s"])
    # a second call halfway home: the rest of the way is not driven; the new legs are
    t1 = float(home["start_s"] + home["end_s"]) / 2
    both = sim(calls(first, {"t_s": t1, "lat": 51.60, "lon": -0.12}))
    r1, last = both.responses.set_index("call").loc[1], both.moves.iloc[-1]
    assert r1["dispatch_s"] == t1
    driven = (
        to_scene
        + (t1 - home["start_s"])
        + (r1["arrival_s"] - t1 - NO_NOISE.mobilise_road_s)
        + (last["end_s"] - last["start_s"])
    )
    assert both.driving_s == pytest.approx(driven)


def test_decision_epochs_bid_coverage_when_weighted(engine: RoutingEngine) -> None:
    # a week of Category A calls all next to the near station: the near ambulance alone covers them
    history = pd.DataFrame(
        {
            "incident_id": [f"H{k}" for k in range(70)],
            "lat": NEAR[0] + 0.001,
            "lon": NEAR[1],
            "call_time": pd.date_range("2015-12-28", periods=70, freq="2h", tz="UTC"),
            "category": "red1",
        }
    )
    demand = DemandSurface(history, extra_lat=[FAR[0]], extra_lon=[FAR[1]])
    call = calls({"t_s": 100.0, "lat": 51.585, "lon": -0.11, "priority": 0})

    def sent(weights: tuple[tuple[str, float], ...]) -> tuple[int, SimulationResult]:
        rules = BatchRules(every_s=60.0, weights=weights)
        result = simulate(
            engine,
            call,
            two_stations([AEU, AEU], [NEAR, FAR]),
            ROYAL_FREE,
            FastestPolicy(engine),
            NO_NOISE,
            epoch=EPOCH,
            rng=np.random.default_rng(0),
            batch=rules,
            demand=demand,
        )
        return int(result.responses["vehicle"].iloc[0]), result

    assert sent(())[0] == 0  # travel time alone: the near ambulance
    vehicle, result = sent((("travel_time", 1.0), ("coverage_loss", 10_000.0)))
    assert vehicle == 1  # leaving the near station uncovered costs more than the longer drive
    assert result.epoch_factor_sums["coverage_loss"] > 0 and result.epoch_bids == 2
    blind = BatchRules(every_s=60.0, weights=(("coverage_loss", 1.0),))
    with pytest.raises(ConfigError, match="need a demand surface"):
        simulate(
            engine,
            call,
            fleet([AEU]),
            ROYAL_FREE,
            FastestPolicy(engine),
            NO_NOISE,
            epoch=EPOCH,
            rng=np.random.default_rng(0),
            batch=blind,
        )
