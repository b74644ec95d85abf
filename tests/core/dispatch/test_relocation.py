from __future__ import annotations

import itertools
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.dispatch.coverage import CoverageSnapshot, DemandSurface, _Grid
from core.dispatch.policies import AuctionPolicy
from core.dispatch.relocation import (
    RelocationRules,
    compliance_ranking,
    compliance_targets,
    move_values,
    read_posts,
)
from core.errors import ConfigError, DataError
from core.io.geography import load_geography
from core.routing.engine import RoutingEngine
from core.simulation.synth.generate import SyntheticWorld, demand_history, generate_world
from core.simulation.true_positions import TruePositions


def snapshot(covers: np.ndarray, rate: np.ndarray) -> CoverageSnapshot:
    """A world of grid cells and demand cells given by hand: ``covers[g, c]`` and each demand cell's rate."""
    return CoverageSnapshot(
        rate.astype(float), covers.astype(bool), _Grid(51.5, -0.1, 0.0, 0.0, 1, 1), "by hand"
    )


def covered(snap: CoverageSnapshot, cells: list[int]) -> float:
    """Calls per hour within reach of at least one of ``cells``."""
    if not cells:
        return 0.0
    return float(snap.rate[snap.covers[cells].any(axis=0)].sum())


def test_a_move_is_worth_what_it_newly_covers_less_what_it_leaves_by_hand() -> None:
    # three cells in a row, each reaching itself and its neighbours; demand 1, 2 and 4 calls per hour
    covers = np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1]])
    snap = snapshot(covers, np.array([1.0, 2.0, 4.0]))
    values = move_values(snap, np.array([0]), np.array([2, 1]))
    # alone at cell 0 it covers 1 + 2; at cell 2 it would cover 2 + 4 (+3); at cell 1 all three (+4)
    np.testing.assert_allclose(values, [[3.0, 4.0]])
    # with a second ambulance at cell 1 everything is covered: no move adds anything, and the one at cell 1 moving
    # to cell 0 would leave cell 2 (4 calls per hour) uncovered
    np.testing.assert_allclose(
        move_values(snap, np.array([0, 1]), np.array([2, 0])), [[0.0, 0.0], [0.0, -4.0]]
    )


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(1, 5), st.integers(1, 4), st.integers(1, 4), st.integers(0, 2**31 - 1))
def test_move_values_are_the_change_in_covered_demand(g: int, c: int, n_v: int, n_p: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    snap = snapshot(rng.random((g, c)) < 0.5, rng.integers(0, 5, c).astype(float))
    where, posts = rng.integers(0, g, n_v), rng.integers(0, g, n_p)
    values = move_values(snap, where, posts)
    before = covered(snap, where.tolist())
    for i, p in itertools.product(range(n_v), range(n_p)):
        after = covered(snap, [*where[:i].tolist(), int(posts[p]), *where[i + 1 :].tolist()])
        assert values[i, p] == pytest.approx(after - before)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(1, 6), st.integers(0, 2**31 - 1))
def test_the_compliance_table_adds_the_post_that_covers_most_of_what_is_left(
    g: int, c: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    snap = snapshot(rng.random((g, c)) < 0.4, rng.integers(0, 5, c).astype(float))
    posts = rng.permutation(g)
    order = compliance_ranking(snap, posts)
    assert sorted(order.tolist()) == list(range(g))  # every post once
    for k in range(g):
        chosen = [int(posts[p]) for p in order[:k]]
        gains = [covered(snap, [*chosen, int(posts[p])]) - covered(snap, chosen) for p in order[k:]]
        if max(gains) > 0:
            assert gains[0] == pytest.approx(max(gains))


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_compliance_posts_go_to_the_ambulances_by_least_total_distance(n_v: int, n_p: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    plat, plon = 51.5 + rng.random(n_p) * 0.1, -0.1 + rng.random(n_p) * 0.1
    lat, lon = 51.5 + rng.random(n_v) * 0.1, -0.1 + rng.random(n_v) * 0.1
    ranking = rng.permutation(n_p)
    got = compliance_targets(ranking, plat, plon, lat, lon)
    wanted = ranking[: min(n_v, n_p)]
    assert sorted(got[got >= 0].tolist()) == sorted(wanted.tolist()) and (got < 0).sum() == max(n_v - n_p, 0)

    def total(assign: np.ndarray) -> float:
        ok = assign >= 0
        dy = (plat[assign[ok]] - lat[ok]) * 111_320.0
        dx = (plon[assign[ok]] - lon[ok]) * 111_320.0 * np.cos(np.radians(51.5))
        return float(np.hypot(dx, dy).sum())

    best = min(
        total(np.array([*perm], dtype=np.int64))
        for perm in itertools.permutations([*wanted.tolist(), *[-1] * max(n_v - n_p, 0)], n_v)
    )
    assert total(got) == pytest.approx(best)


def test_posts_file_read_and_every_mistake_named(tmp_path: Path) -> None:
    geo = load_geography()
    good = tmp_path / "posts.csv"
    good.write_text("post_id,lat,lon\nwaterloo,51.5033,-0.1134\n\nking's cross, 51.5308 , -0.1238\n")
    posts = read_posts(good, geo)
    assert posts.post_id == ["waterloo", "king's cross"] and posts.lat[1] == pytest.approx(51.5308)
    for text, message in (
        ("id,lat,lon\na,51.5,-0.1\n", "row 1: missing column(s) post_id"),
        ("post_id,lat,lon\na,51.5,-0.1\na,51.51,-0.1\n", "row 3, field 'post_id': 'a' repeats"),
        ("post_id,lat,lon\na,north,-0.1\n", "row 2, field 'lat': 'north' is not a number"),
        ("post_id,lat,lon\na,51.5\n", "row 2, field 'lon': '' is not a number"),
        (
            "post_id,lat,lon\na,48.8566,2.3522\n",
            "row 2, fields 'lat', 'lon': (48.8566, 2.3522) is outside London",
        ),
        ("post_id,lat,lon\n", "no posts"),
        ("", "empty"),
    ):
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(DataError, match=message.replace("(", r"\(").replace(")", r"\)")):
            read_posts(bad, geo)
    with pytest.raises(ConfigError, match="unknown relocation 'teleport'"):
        RelocationRules("teleport")


@settings(max_examples=80, deadline=None)
@given(st.binary(max_size=300))
def test_any_posts_file_is_posts_or_our_error(tmp_path_factory: pytest.TempPathFactory, raw: bytes) -> None:
    path = tmp_path_factory.mktemp("posts") / "posts.csv"
    path.write_bytes(b"post_id,lat,lon\n" + raw if raw[:1] != b"!" else raw)
    try:
        posts = read_posts(path, load_geography())
    except DataError as err:
        assert str(path) in str(err)
        return
    assert len(posts) == len(set(posts.post_id)) > 0
    assert (load_geography().ccg_index(posts.lat, posts.lon) >= 0).all()


def closed_loop_world(
    engine: RoutingEngine, relocation: RelocationRules, *, known: bool = True
) -> SyntheticWorld:
    """6 January in the closed loop, its idle ambulances relocated, with the demand of the week before (if known)."""
    history = demand_history(engine, start=date(2016, 1, 6), days=7, seed=3)
    history = history if known else history.iloc[0:0]
    policy = AuctionPolicy(engine, {"travel_time": 1.0}, ccg_codes=load_geography().ccg_codes)
    return generate_world(
        engine,
        start=date(2016, 1, 6),
        days=1,
        seed=3,
        policy=policy,
        relocation=relocation,
        demand=DemandSurface(history),
    )


@pytest.fixture(scope="module")
def relocated(engine: RoutingEngine) -> dict[str, SyntheticWorld]:
    return {
        "compliance": closed_loop_world(engine, RelocationRules("compliance")),
        "compliance again": closed_loop_world(engine, RelocationRules("compliance")),
        "auction": closed_loop_world(engine, RelocationRules("auction", value_s=3600.0)),
        "none": closed_loop_world(engine, RelocationRules("none")),
        "no history": closed_loop_world(engine, RelocationRules("compliance"), known=False),
    }


@pytest.mark.parametrize("mode", ["compliance", "auction"])
def test_move_up_moves_only_idle_ambulances_within_the_cap(
    relocated: dict[str, SyntheticWorld], mode: str
) -> None:
    world = relocated[mode]
    sim = world.simulation
    moves = sim.moves[sim.moves["relocated"]]
    assert len(moves) == sim.relocations == world.data.meta.extra["relocations"] > 20
    jobs = sim.responses
    for v, group in moves.groupby("vehicle"):
        mine = jobs[jobs["vehicle"] == v]
        for t in group["start_s"]:  # never on a job: not between a dispatch and its clear
            assert not ((mine["dispatch_s"] <= t) & (t < mine["clear_s"])).any()
        starts = np.sort(group["start_s"].to_numpy())
        cap = RelocationRules().max_moves_per_hour
        assert (starts[cap:] - starts[:-cap] >= 3600.0).all()  # at most ``cap`` moves in any hour
    # the truth replays the moves: a vehicle sent while idle was sent from where its last move took it
    truth = TruePositions(
        world.data.vehicles["vehicle_id"].astype(str).tolist(),
        *_stations(world),
        sim.moves,
        pd.Timestamp("2016-01-06", tz="Europe/London").tz_convert("UTC"),
    )
    moved = set(moves["vehicle"])
    sent = jobs[jobs["vehicle"].isin(moved) & (jobs["decided_by"] == 0)].head(40)
    for row in sent.itertuples():
        vid = str(world.data.vehicles["vehicle_id"].iloc[int(row.vehicle)])
        lat, lon = truth.at([vid], truth.epoch + pd.Timedelta(seconds=float(row.dispatch_s)))
        assert abs(lat[0] - row.dispatch_lat) < 0.01 and abs(lon[0] - row.dispatch_lon) < 0.015


def _stations(world: SyntheticWorld) -> tuple[np.ndarray, np.ndarray]:
    st_ = world.data.stations.set_index("station_id")
    home = world.data.vehicles["home_station_id"]
    return st_.loc[home, "lat"].to_numpy(float), st_.loc[home, "lon"].to_numpy(float)


def test_move_up_is_deterministic_and_waiting_where_cleared_stays_put(
    relocated: dict[str, SyntheticWorld],
) -> None:
    pd.testing.assert_frame_equal(
        relocated["compliance"].simulation.moves, relocated["compliance again"].simulation.moves
    )
    pd.testing.assert_frame_equal(
        relocated["compliance"].data.responses, relocated["compliance again"].data.responses
    )
    assert relocated["no history"].simulation.relocations == 0  # no demand known: nobody moved on no evidence
    none = relocated["none"].simulation
    assert none.relocations == 0 and not none.moves["relocated"].any()
    drives = none.moves[none.moves["end_s"] > none.moves["start_s"]]
    lat, lon = _stations(relocated["none"])
    v = drives["vehicle"].to_numpy()
    # the only drives are back to the station for a meal break: otherwise a crew waits where it cleared
    assert (drives["to_lat"].to_numpy() == lat[v]).all() and (drives["to_lon"].to_numpy() == lon[v]).all()
    assert len(drives) < 0.5 * (none.moves["start_s"] > 0).sum()
    assert none.driving_s < relocated["compliance"].simulation.driving_s
