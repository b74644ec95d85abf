from __future__ import annotations

import concurrent.futures
import itertools
from datetime import UTC, datetime

import networkx as nx
import numpy as np
import pytest
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from core.coords import haversine_m
from core.io import open_engine
from core.routing.engine import NetworkRouter, RouteShape, RoutingEngine, StraightLineRouter, points_at
from core.routing.network import RoadNetwork, Snapped

MONDAY_0830 = datetime(2016, 1, 4, 8, 30)
MONDAY_0300 = datetime(2016, 1, 4, 3, 0)


def at_nodes(net: RoadNetwork, idx: np.ndarray) -> Snapped:
    idx = np.asarray(idx, dtype=np.int64)
    return Snapped(net.node_lat[idx], net.node_lon[idx], idx, np.zeros(len(idx)))


def nx_graph(net: RoadNetwork, weights_ms: np.ndarray) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(range(net.n_nodes))
    g.add_weighted_edges_from(
        zip(net.arc_tail.tolist(), net.arc_head.tolist(), weights_ms.tolist(), strict=True)
    )
    return g


def validate_route(
    net: RoadNetwork, router: NetworkRouter, src: Snapped, tgt: Snapped, depart: datetime
) -> None:
    """validate_path in networkx's style: the route is a connected walk whose cost is its arcs' sum."""
    arcs = router.path_arcs(src, tgt, depart=depart)
    route = router.route(src, tgt, depart=depart)
    w = router.arc_weights_ms(depart)
    if len(arcs):
        assert net.arc_tail[arcs[0]] == src.node_idx[0] and net.arc_head[arcs[-1]] == tgt.node_idx[0]
        assert (net.arc_head[arcs[:-1]] == net.arc_tail[arcs[1:]]).all()
    offroad = (src.snap_m[0] + tgt.snap_m[0]) / (router.profile.offroad_speed_kph / 3.6)
    assert route.travel_time_s == pytest.approx(w[arcs].sum() / 1000 + offroad)
    assert route.travel_time_s == pytest.approx(router.one_to_one(src, tgt, depart=depart))
    assert route.distance_m == pytest.approx(net.arc_length_m[arcs].sum() + src.snap_m[0] + tgt.snap_m[0])
    assert (route.lat[0], route.lon[0]) == (src.lat[0], src.lon[0])
    assert (route.lat[-1], route.lon[-1]) == (tgt.lat[0], tgt.lon[0])
    assert len(route.lat) >= len(arcs) + 1
    # the polyline follows the road shapes: each arc's interior vertices, then its head node
    drawn = [(src.lat[0], src.lon[0])] if src.snap_m[0] > 0 else []
    drawn.append((net.node_lat[src.node_idx[0]], net.node_lon[src.node_idx[0]]))
    for a in arcs:
        inner = slice(net.shape_ptr[a], net.shape_ptr[a + 1])
        drawn += list(zip(net.shape_lat[inner], net.shape_lon[inner], strict=True))
        drawn.append((net.node_lat[net.arc_head[a]], net.node_lon[net.arc_head[a]]))
    drawn += [(tgt.lat[0], tgt.lon[0])] if tgt.snap_m[0] > 0 else []
    assert list(zip(route.lat, route.lon, strict=True)) == drawn
    # and its steps are the straight distances between its consecutive points, to the bit
    assert np.array_equal(
        route.step_m, haversine_m(route.lat[:-1], route.lon[:-1], route.lat[1:], route.lon[1:])
    )


@pytest.mark.parametrize("profile", ["blue-light", "civilian"])
def test_tiny_networks_match_networkx_all_pairs(tiny: RoadNetwork, profile: str) -> None:
    """JEMSS's oracle: on every tiny network, every pair's time equals a plain Dijkstra's on the same weights."""
    router = open_engine(tiny).router(profile)
    assert isinstance(router, NetworkRouter)
    w = router.arc_weights_ms(MONDAY_0830)
    expected = dict(nx.all_pairs_dijkstra_path_length(nx_graph(tiny, w)))
    everyone = at_nodes(tiny, np.arange(tiny.n_nodes))
    for t in range(tiny.n_nodes):
        got = router.many_to_one(everyone, everyone[t], depart=MONDAY_0830)
        want = [expected[s].get(t, np.inf) / 1000 for s in range(tiny.n_nodes)]
        assert got == pytest.approx(want), (t, got, want)
        for s in range(tiny.n_nodes):
            validate_route(tiny, router, everyone[s], everyone[t], MONDAY_0830)


def test_one_way_triangle_goes_round() -> None:
    from core.io import open_network
    from tests.conftest import NETWORKS

    tri = open_network(NETWORKS / "one-way-triangle")
    router = open_engine(tri).router("civilian")
    nodes = at_nodes(tri, np.arange(3))
    a_to_b = router.one_to_one(nodes[0], nodes[1], depart=MONDAY_0830)
    b_to_a = router.one_to_one(nodes[1], nodes[0], depart=MONDAY_0830)
    assert b_to_a > 2 * a_to_b  # B -> A must go round by C


@pytest.mark.parametrize("profile", ["blue-light", "civilian"])
def test_london_many_to_one_matches_networkx_and_scipy(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator, profile: str
) -> None:
    router = engine.router(profile)
    assert isinstance(router, NetworkRouter)
    w = router.arc_weights_ms(MONDAY_0830)
    targets = rng.choice(london.n_nodes, 8, replace=False)
    sources = at_nodes(london, rng.choice(london.n_nodes, 50, replace=False))
    # scipy: from each target on the reversed graph (no duplicate arcs, so no summed weights)
    rev = csr_array((w.astype(float), (london.arc_head, london.arc_tail)), shape=(london.n_nodes,) * 2)
    want = dijkstra(rev, indices=targets)[:, sources.node_idx] / 1000
    g = nx_graph(london, w)
    for k, t in enumerate(targets):
        got = router.many_to_one(sources, at_nodes(london, [t]), depart=MONDAY_0830)
        assert got == pytest.approx(want[k])
    for s, t in zip(sources.node_idx[:5], targets[:5], strict=True):
        assert nx.dijkstra_path_length(g, int(s), int(t)) / 1000 == pytest.approx(
            router.one_to_one(at_nodes(london, [s]), at_nodes(london, [t]), depart=MONDAY_0830)
        )


def test_london_routes_are_valid_walks(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator
) -> None:
    router = engine.router("blue-light")
    assert isinstance(router, NetworkRouter)
    for _ in range(20):
        i, j = rng.choice(london.n_nodes, 2, replace=False)
        lat = london.node_lat[[i, j]] + rng.normal(0, 0.001, 2)
        lon = london.node_lon[[i, j]] + rng.normal(0, 0.001, 2)
        pts = engine.snap(lat, lon)
        validate_route(london, router, pts[0], pts[1], MONDAY_0830)


def test_one_to_many_agrees_with_many_to_one(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator
) -> None:
    router = engine.router("civilian")
    src = at_nodes(london, rng.choice(london.n_nodes, 1))
    tgts = at_nodes(london, rng.choice(london.n_nodes, 30, replace=False))
    fwd = router.one_to_many(src, tgts, depart=MONDAY_0830)
    single = [router.one_to_one(src, tgts[k], depart=MONDAY_0830) for k in range(30)]
    assert fwd == pytest.approx(single)


def test_one_way_respected_on_westminster(westminster: RoadNetwork) -> None:
    router = open_engine(westminster).router("civilian")
    rng = np.random.default_rng(7)
    asym = 0
    for _ in range(40):
        a, b = at_nodes(westminster, rng.choice(westminster.n_nodes, 2, replace=False))
        ab = router.one_to_one(a, b, depart=MONDAY_0830)
        ba = router.one_to_one(b, a, depart=MONDAY_0830)
        asym += abs(ab - ba) > 1.0
    assert asym > 10  # A -> B differs from B -> A on many pairs


def test_rush_hour_is_slower_than_night_and_blue_light_beats_civilian(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator
) -> None:
    civ, blue = engine.router("civilian"), engine.router("blue-light")
    assert isinstance(civ, NetworkRouter) and isinstance(blue, NetworkRouter)
    target = at_nodes(london, rng.choice(london.n_nodes, 1))
    sources = at_nodes(london, rng.choice(london.n_nodes, 200, replace=False))
    peak = civ.many_to_one(sources, target, depart=MONDAY_0830)
    night = civ.many_to_one(sources, target, depart=MONDAY_0300)
    assert (peak >= night).all() and np.median(peak / night) > 1.25
    blue_peak = blue.many_to_one(sources, target, depart=MONDAY_0830)
    assert (blue_peak < peak).all() and np.median(peak / blue_peak) > 1.4
    # the same route (civilian's choice) driven under blue lights is faster, arc by arc
    arcs = civ.path_arcs(sources[0], target, depart=MONDAY_0830)
    assert blue.arc_weights_ms(MONDAY_0830)[arcs].sum() < civ.arc_weights_ms(MONDAY_0830)[arcs].sum()


def test_time_limit_cuts_off(london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator) -> None:
    router = engine.router("blue-light")
    target = at_nodes(london, rng.choice(london.n_nodes, 1))
    sources = at_nodes(london, rng.choice(london.n_nodes, 100, replace=False))
    free = router.many_to_one(sources, target, depart=MONDAY_0830)
    cut = router.many_to_one(sources, target, depart=MONDAY_0830, limit_s=900)
    assert np.isinf(cut[free > 900]).all() and (cut[free <= 900] == free[free <= 900]).all()
    assert 0 < (free > 900).sum() < 100


def test_offroad_leg_is_costed(london: RoadNetwork, engine: RoutingEngine) -> None:
    router = engine.router("blue-light")
    node = at_nodes(london, [5000])
    other = at_nodes(london, [6000])
    moved = Snapped(node.lat, node.lon, node.node_idx, np.array([100.0]))
    extra = router.one_to_one(moved, other, depart=MONDAY_0830) - router.one_to_one(
        node, other, depart=MONDAY_0830
    )
    assert extra == pytest.approx(100 / (router.profile.offroad_speed_kph / 3.6))
    assert extra > 0


def test_straight_line_profile(engine: RoutingEngine) -> None:
    router = engine.router("straight-line")
    assert isinstance(router, StraightLineRouter)
    pts = engine.snap([51.5007, 51.5155, 51.4826], [-0.1246, -0.0922, -0.0077])
    crow = haversine_m(pts.lat, pts.lon, pts.lat[0], pts.lon[0])
    assert router.many_to_one(pts, pts[0], depart=MONDAY_0830) == pytest.approx(crow * 1.4 / (40 / 3.6))
    assert router.route(pts[1], pts[0], depart=3).distance_m == pytest.approx(crow[1] * 1.4)


def test_departure_picks_the_hour_band(engine: RoutingEngine) -> None:
    router = engine.router("civilian")
    assert isinstance(router, NetworkRouter)
    same = router.arc_weights_ms(datetime(2016, 1, 5, 8, 10))  # Tuesday 08:10 is Monday 08:30's band
    assert router.arc_weights_ms(MONDAY_0830) is same
    # 07:30 UTC on a July Monday is 08:30 BST: the morning peak, not the shoulder hour
    july = router.arc_weights_ms(datetime(2016, 7, 4, 7, 30, tzinfo=UTC))
    assert np.array_equal(july, same)
    assert not np.array_equal(router.arc_weights_ms(MONDAY_0300), same)
    with pytest.raises(ValueError, match="hour of week 168"):
        router.arc_weights_ms(168)


def test_routers_can_be_shared_by_threads(london: RoadNetwork, engine: RoutingEngine) -> None:
    router = engine.router("blue-light")
    rng = np.random.default_rng(3)
    jobs = [
        (at_nodes(london, rng.choice(london.n_nodes, 20)), at_nodes(london, rng.choice(london.n_nodes, 1)))
        for _ in range(200)
    ]
    serial = [router.many_to_one(s, t, depart=MONDAY_0830) for s, t in jobs]
    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(lambda job: router.many_to_one(job[0], job[1], depart=MONDAY_0830), jobs))
    assert all(np.array_equal(a, b) for a, b in zip(serial, threaded, strict=True))


def test_a_snapped_point_is_a_view_and_out_of_range_is_an_index_error(london: RoadNetwork) -> None:
    pts = at_nodes(london, np.array([3, 5]))
    a, b = pts  # iteration stops at the end
    assert (int(a.node_idx[0]), int(b.node_idx[0]), int(pts[-1].node_idx[0])) == (3, 5, 5)
    with pytest.raises(IndexError):
        pts[2]


@pytest.mark.parametrize("profile", ["civilian", "straight-line"])
def test_a_route_shape_reads_the_point_the_polyline_has_at_every_share(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator, profile: str
) -> None:
    """points_at (the idle fleet's positions) against np.interp along the whole polyline."""
    router = engine.router(profile)
    for _ in range(15):
        i, j = rng.choice(london.n_nodes, 2, replace=False)
        pts = engine.snap(
            london.node_lat[[i, j]] + rng.normal(0, 0.002, 2),
            london.node_lon[[i, j]] + rng.normal(0, 0.002, 2),
        )
        route, shape = (router.route(pts[0], pts[1], depart=8), router.shape(pts[0], pts[1], depart=8))
        cum = np.concatenate([[0.0], np.cumsum(route.step_m)])
        assert shape.cum_m[-1] == pytest.approx(cum[-1], rel=1e-9)
        fracs = np.array([0.0, 1.0, *rng.uniform(0, 1, 8)])
        got = points_at([shape] * len(fracs), fracs)
        expect = np.interp(fracs * cum[-1], cum, route.lat), np.interp(fracs * cum[-1], cum, route.lon)
        assert (haversine_m(*got, *expect) < 1e-3).all()  # a millimetre


def _point_at(shape: RouteShape, frac: float) -> tuple[float, float]:
    """One point the plain way: the piece by searchsorted, then the leg's share or np.interp along the arc's walk."""
    total = float(shape.cum_m[-1])
    if total <= 0:
        return shape.end
    d = frac * total
    j = min(int(np.searchsorted(shape.cum_m, d, side="right")) - 1, len(shape.arc) - 1)
    a, into = int(shape.arc[j]), d - float(shape.cum_m[j])
    if a < 0 or shape.net is None:
        piece = float(shape.cum_m[j + 1] - shape.cum_m[j])
        f = into / piece if piece > 0 else 1.0
        (lat0, lon0), (lat1, lon1) = shape._corner(j), shape._corner(j + 1)
        return lat0 + f * (lat1 - lat0), lon0 + f * (lon1 - lon0)
    ptr, lat, lon, cum = shape.net.arc_walk
    lo, hi = int(ptr[a]), int(ptr[a + 1])
    return float(np.interp(into, cum[lo:hi], lat[lo:hi])), float(np.interp(into, cum[lo:hi], lon[lo:hi]))


def test_points_along_many_routes_at_once_are_each_ones_point_to_the_bit(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator
) -> None:
    """At random shares, at the routes' exact knots, at both ends, on and off the road, crow-flies and of no length."""
    shapes, fracs = [], []
    for profile, n in (("civilian", 150), ("straight-line", 20)):
        router = engine.router(profile)
        for _ in range(n):
            i, j = rng.integers(london.n_nodes, size=2)
            off = rng.normal(0, 0.002, (2, 2)) * (rng.random() < 0.5)
            pts = engine.snap(london.node_lat[[i, j]] + off[0], london.node_lon[[i, j]] + off[1])
            shape = router.shape(pts[0], pts[1], depart=int(rng.integers(168)))
            knots = shape.cum_m[rng.integers(len(shape.cum_m), size=3)] / max(shape.cum_m[-1], 1e-9)
            for f in [0.0, 1.0, *rng.uniform(0, 1, 5), *knots.clip(0, 1)]:
                shapes.append(shape)
                fracs.append(float(f))
    here = engine.snap(london.node_lat[[5, 5]], london.node_lon[[5, 5]])
    shapes += [engine.router("civilian").shape(here[0], here[1], depart=3)] * 2
    fracs += [0.0, 0.7]
    lat, lon = points_at(shapes, np.array(fracs))
    want = np.array([_point_at(s, f) for s, f in zip(shapes, fracs, strict=True)])
    np.testing.assert_array_equal(np.c_[lat, lon], want)
    assert points_at([], np.zeros(0))[0].shape == (0,)


def test_path_times_are_the_routes_own_to_the_bit(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator
) -> None:
    """path_ms (one sweep for many starts) gives each route's network time exactly, and NaN where there is none."""
    router = engine.router("civilian")
    assert isinstance(router, NetworkRouter)
    target = int(rng.integers(london.n_nodes))
    sources = rng.choice(london.n_nodes, 40, replace=False)
    for hour in (3, 8, 17):
        ms = router.path_ms(sources, target, depart=hour)
        weights = router.arc_weights_ms(hour)
        for s, m in zip(sources, ms, strict=True):
            arcs = router.path_arcs(at_nodes(london, [s]), at_nodes(london, [target]), depart=hour)
            assert m == weights[arcs].sum()


@pytest.mark.parametrize("profile", ["blue-light", "civilian"])
def test_a_path_length_bound_holds_for_every_fastest_path_of_a_tiny_network(
    tiny: RoadNetwork, profile: str
) -> None:
    """Every pair's bound is at least the longest of all its fastest paths (networkx lists them all)."""
    router = open_engine(tiny).router(profile)
    assert isinstance(router, NetworkRouter)
    w = router.arc_weights_ms(MONDAY_0830)
    g = nx_graph(tiny, w)  # the fastest of parallel arcs: the longest of those as fast
    hop_m: dict[tuple[int, int], float] = {}
    for a, b, ms_ab in zip(tiny.arc_tail, tiny.arc_head, w, strict=True):
        g.add_edge(int(a), int(b), weight=min(int(ms_ab), g.edges[a, b]["weight"]))
    for a, b, ms_ab, m in zip(tiny.arc_tail, tiny.arc_head, w, tiny.arc_polyline_m, strict=True):
        if ms_ab == g.edges[a, b]["weight"]:
            hop_m[int(a), int(b)] = max(float(m), hop_m.get((int(a), int(b)), 0.0))
    everyone = np.arange(tiny.n_nodes)
    for t in range(tiny.n_nodes):
        ms = router.path_ms(everyone, t, depart=MONDAY_0830)
        bound = router.path_length_bound_m(everyone, t, ms, depart=MONDAY_0830)
        for s in np.flatnonzero(np.isfinite(ms)):
            longest = max(
                sum(hop_m[a, b] for a, b in itertools.pairwise(path))
                for path in nx.all_shortest_paths(g, int(s), t, weight="weight")
            )
            assert bound[s] >= longest, (s, t)
        assert np.isnan(bound[~np.isfinite(ms)]).all()  # no path: no bound


@pytest.mark.parametrize("profile", ["blue-light", "civilian"])
def test_a_path_length_bound_holds_on_london_and_is_close(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator, profile: str
) -> None:
    """The bound is at least each fastest path's length and, in the median, within 15% of it.

    Without the slack sweep (the fastest arc's speed times the path's time) the median length is 34-78% of the bound.
    """
    router = engine.router(profile)
    assert isinstance(router, NetworkRouter)
    for hour in (3, 8, 17):
        target, sources = int(rng.integers(london.n_nodes)), rng.choice(london.n_nodes, 60, replace=False)
        ms = router.path_ms(sources, target, depart=hour)
        bound = router.path_length_bound_m(sources, target, ms, depart=hour)
        length = np.array(
            [
                london.arc_polyline_m[
                    router.path_arcs(at_nodes(london, [s]), at_nodes(london, [target]), depart=hour)
                ].sum()
                for s in sources
            ]
        )
        assert (bound >= length).all()
        assert np.median(length / bound) >= 0.85, hour


@pytest.mark.parametrize("profile", ["civilian", "straight-line"])
def test_routes_shaped_together_are_each_routes_own_shape_to_the_bit(
    london: RoadNetwork, engine: RoutingEngine, rng: np.random.Generator, profile: str
) -> None:
    """shapes() of many pairs (the idle fleet's, lengths as rows of a table) against shape() of each alone."""
    router = engine.router(profile)
    i, j = rng.integers(london.n_nodes, size=(2, 300))
    j[:10] = i[:10]  # routes of no length
    off = rng.normal(0, 0.002, (4, 300)) * (rng.random(300) < 0.5)
    src = engine.snap(london.node_lat[i] + off[0], london.node_lon[i] + off[1])
    dst = engine.snap(london.node_lat[j] + off[2], london.node_lon[j] + off[3])
    departs = rng.integers(168, size=300).tolist()
    together = router.shapes(src, dst, departs)
    for k, shape in enumerate(together):
        alone = router.shape(src[k], dst[k], depart=departs[k])
        np.testing.assert_array_equal(shape.arc, alone.arc)
        np.testing.assert_array_equal(shape.cum_m, alone.cum_m)
        assert (shape.start, shape.end, shape.first_node) == (alone.start, alone.end, alone.first_node)
    if profile == "civilian":  # (a crow-flies route is one leg)
        assert len({len(s.arc) for s in together}) > 50  # many lengths of route, so many tables
