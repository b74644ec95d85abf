from __future__ import annotations

import numpy as np
import pytest

from core.coords import haversine_m
from core.errors import DataError, OutsideNetworkError
from core.io import open_network
from core.routing.network import ROAD_CLASSES, RawNetwork, RoadNetwork, build_network
from tests.conftest import NETWORKS


def validate_network(net: RoadNetwork) -> None:
    """Invariants of the canonical form, whatever the source."""
    assert net.arc_tail.min() >= 0 and net.arc_head.max() < net.n_nodes
    assert (net.arc_tail != net.arc_head).all(), "self-loops must be gone"
    assert (net.arc_length_m > 0).all() and (net.arc_maxspeed_kph > 0).all()
    pairs = net.arc_tail * net.n_nodes + net.arc_head
    assert len(np.unique(pairs)) == net.n_arcs, "parallel arcs must be gone"
    assert net.shape_ptr[0] == 0 and net.shape_ptr[-1] == len(net.shape_lat) == len(net.shape_lon)
    assert (np.diff(net.shape_ptr) >= 0).all()
    assert set(np.unique(net.arc_class)) <= set(range(len(ROAD_CLASSES)))


def test_bundled_london_is_the_documented_graph(london: RoadNetwork) -> None:
    validate_network(london)
    r = london.report
    # numbers from shared/data/README.md: 63,948 nodes in one component, 5,342 + 27 self-loops
    assert (r.nodes_in, r.edges_in, r.nodes) == (63_948, 97_800, 63_948)
    assert r.self_loops == 5_342 + 27
    assert r.nodes_outside_scc == 0
    assert london.cch_order is not None and sorted(london.cch_order.tolist()) == list(range(london.n_nodes))
    assert 12_000 < london.arc_length_m.sum() / 2000 < 12_800  # about 12,383 km of two-way road


def validate_shapes(net: RoadNetwork, *, tolerance: float) -> None:
    """Each arc's polyline (tail, its shape vertices, head) is as long as the arc: a shape stored backwards, or on
    the wrong arc, would zig-zag and come out longer."""
    n_shape = np.diff(net.shape_ptr)
    idx = np.arange(len(net.shape_lat))
    arc_of_vertex = np.repeat(np.arange(net.n_arcs), n_shape)
    first = np.zeros(len(idx), bool)
    first[net.shape_ptr[:-1][n_shape > 0]] = True
    prev_lat = np.where(first, net.node_lat[net.arc_tail[arc_of_vertex]], np.roll(net.shape_lat, 1))
    prev_lon = np.where(first, net.node_lon[net.arc_tail[arc_of_vertex]], np.roll(net.shape_lon, 1))
    length = np.bincount(
        arc_of_vertex, haversine_m(prev_lat, prev_lon, net.shape_lat, net.shape_lon), minlength=net.n_arcs
    )
    last = net.shape_ptr[1:] - 1
    has = n_shape > 0
    end_lat = np.where(has, net.shape_lat[np.maximum(last, 0)], net.node_lat[net.arc_tail])
    end_lon = np.where(has, net.shape_lon[np.maximum(last, 0)], net.node_lon[net.arc_tail])
    length += haversine_m(end_lat, end_lon, net.node_lat[net.arc_head], net.node_lon[net.arc_head])
    curved = n_shape >= 2
    ratio = length[curved] / net.arc_length_m[curved]
    assert curved.sum() > 1000
    assert np.quantile(np.abs(ratio - 1), 0.99) < tolerance, np.quantile(ratio, [0.01, 0.5, 0.99])


def test_bundled_shapes_follow_each_arc(london: RoadNetwork) -> None:
    validate_shapes(london, tolerance=0.02)


def test_an_arcs_walk_is_its_tail_then_its_points_with_their_lengths_summed_in_order(
    london: RoadNetwork, rng: np.random.Generator
) -> None:
    """arc_walk (what an idle vehicle is placed along) against arc_points, built arc by arc the plain way."""
    ptr, p_lat, p_lon, step = london.arc_points
    w_ptr, lat, lon, cum = london.arc_walk
    assert len(w_ptr) == london.n_arcs + 1
    longest = int(np.argmax(ptr[1:] - ptr[:-1]))
    for a in [0, london.n_arcs - 1, longest, *rng.integers(0, london.n_arcs, 300)]:
        lo, hi, w_lo, w_hi = ptr[a], ptr[a + 1], w_ptr[a], w_ptr[a + 1]
        tail = london.arc_tail[a]
        assert np.array_equal(lat[w_lo:w_hi], np.r_[london.node_lat[tail], p_lat[lo:hi]])
        assert np.array_equal(lon[w_lo:w_hi], np.r_[london.node_lon[tail], p_lon[lo:hi]])
        assert np.array_equal(cum[w_lo:w_hi], np.r_[0.0, np.cumsum(step[lo:hi])])  # to the bit
        assert cum[w_hi - 1] == pytest.approx(london.arc_polyline_m[a], rel=1e-12)


def test_build_drops_and_reports_junk() -> None:
    net = open_network(NETWORKS / "parallel-roads-and-junk")
    validate_network(net)
    r = net.report
    assert (r.self_loops, r.zero_length, r.parallel_arcs) == (2, 1, 4)
    assert (r.nodes_outside_scc, r.arcs_outside_scc, r.nodes, r.arcs) == (2, 2, 3, 6)
    # of the three roads between 1 and 2 the A road (420 m at 64.4 km/h) is kept, both ways
    one, two = (int(np.flatnonzero(net.node_id == i)[0]) for i in (1, 2))
    kept = (net.arc_tail == one) & (net.arc_head == two)
    assert net.arc_length_m[kept].tolist() == [420.0]
    assert ROAD_CLASSES[int(net.arc_class[kept][0])] == "a_road"
    assert "dropped 2 self-loops" in r.summary()


def test_build_rejects_edges_to_missing_nodes() -> None:
    one = np.array([0])
    raw = RawNetwork(
        source="broken",
        node_id=one,
        node_lat=np.array([51.5]),
        node_lon=np.array([0.0]),
        edge_u=one,
        edge_v=np.array([5]),
        edge_length_m=np.array([10.0]),
        edge_class=np.array([3], np.uint8),
        edge_maxspeed_kph=np.array([30.0]),
        edge_oneway=np.array([False]),
        shape_ptr=np.array([0, 0]),
        shape_lat=np.zeros(0),
        shape_lon=np.zeros(0),
    )
    with pytest.raises(DataError, match="broken: edge 0 refers to a node that does not exist"):
        build_network(raw)


def test_snap_reports_distance_and_rejects_far_points(london: RoadNetwork) -> None:
    # a node itself snaps to itself at zero distance
    s = london.snap(london.node_lat[[100, 2000]], london.node_lon[[100, 2000]], max_snap_m=50)
    assert s.node_idx.tolist() == [100, 2000]
    assert s.snap_m.max() < 0.01
    # 200 m north of a node: snapped within 200 m, distance reported
    lat = london.node_lat[100] + 200 / 111_000
    s = london.snap([lat], [london.node_lon[100]], max_snap_m=500)
    assert 0 < s.snap_m[0] <= 201
    # Cambridge is far outside Greater London: an error naming the point, not a silent snap
    with pytest.raises(
        OutsideNetworkError, match=r"point 1 \(52\.205300, 0\.121800\) is \d+\.\d km from"
    ) as err:
        london.snap([51.5, 52.2053], [-0.12, 0.1218], max_snap_m=1500)
    assert err.value.index == 1 and err.value.distance_m > 50_000
    with pytest.raises(OutsideNetworkError, match="point 0"):
        london.snap([float("nan")], [0.0], max_snap_m=1500)


def test_snap_distance_agrees_with_great_circle(london: RoadNetwork, rng: np.random.Generator) -> None:
    """The local plane used for snapping keeps distances within 0.5% of the great-circle ones across London."""
    lat = rng.uniform(51.30, 51.68, 500)
    lon = rng.uniform(-0.50, 0.30, 500)
    near = london.distance_to_network_m(lat, lon) < 1500
    s = london.snap(lat[near], lon[near], max_snap_m=1500)
    exact = haversine_m(s.lat, s.lon, london.node_lat[s.node_idx], london.node_lon[s.node_idx])
    far_enough = exact > 20
    assert far_enough.sum() > 300
    assert np.abs(s.snap_m[far_enough] / exact[far_enough] - 1).max() < 0.005


def test_many_points_at_few_places_snap_as_each_alone(london: RoadNetwork, rng: np.random.Generator) -> None:
    """A data set's points repeat (stations, hospitals, scenes): snapped once per place, each as it would be alone."""
    places_lat, places_lon = rng.uniform(51.30, 51.68, 400), rng.uniform(-0.50, 0.30, 400)
    places_lat[:3] = np.nan
    pick = rng.integers(0, 400, 25_000)
    dist, node = london.nearest_nodes(places_lat[pick], places_lon[pick])
    one_lat, one_lon = places_lat[pick[:300]], places_lon[pick[:300]]
    alone = [london.nearest_nodes(one_lat[k : k + 1], one_lon[k : k + 1]) for k in range(300)]
    np.testing.assert_array_equal(dist[:300], [d[0] for d, _ in alone])
    np.testing.assert_array_equal(node[:300], [n[0] for _, n in alone])
    assert (
        np.isinf(dist[np.isnan(places_lat[pick])]).all()
        and np.isfinite(dist[~np.isnan(places_lat[pick])]).all()
    )
