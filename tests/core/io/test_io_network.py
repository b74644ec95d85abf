from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from core.errors import DataError
from core.io import load_network, open_network, read_csv_network, read_graphml, read_os_network, save_network
from core.io.network import osm_road_class, parse_maxspeed_kph
from core.routing.network import ROAD_CLASSES, RoadNetwork, build_network
from tests.conftest import DATA, NETWORKS, WESTMINSTER
from tests.core.routing.test_network import validate_network, validate_shapes


@pytest.mark.parametrize(
    ("text", "kph"),
    [
        ("20 mph", 32.187),
        ("30", 30.0),
        ("50 km/h", 50.0),
        ("['20 mph', '30 mph']", 40.234),
        ("none", None),
        ("national", None),
        ("", None),
        (None, None),
    ],
)
def test_parse_maxspeed(text: str | None, kph: float | None) -> None:
    got = parse_maxspeed_kph(text)
    assert got == pytest.approx(kph, abs=1e-3) if kph is not None else got is None


@pytest.mark.parametrize(
    ("highway", "cls"),
    [
        ("primary", "a_road"),
        ("trunk_link", "a_road"),
        ("secondary", "b_road"),
        ("residential", "minor"),
        ("['residential', 'primary']", "a_road"),
        ("['tertiary', 'secondary']", "b_road"),
        (None, "minor"),
    ],
)
def test_osm_road_class(highway: str | None, cls: str) -> None:
    assert osm_road_class(highway) == cls


def test_graphml_respects_one_way(westminster: RoadNetwork) -> None:
    validate_network(westminster)
    raw = read_graphml(WESTMINSTER)
    assert (len(raw.node_lat), len(raw.edge_u)) == (3311, 7478)
    assert raw.edge_oneway.sum() == 1988
    # a one-way edge has no reverse arc, unless the file also holds the reverse street
    pairs = set(zip(westminster.arc_tail.tolist(), westminster.arc_head.tolist(), strict=True))
    one_way_only = [(u, v) for u, v in pairs if (v, u) not in pairs]
    assert len(one_way_only) > 500
    # speeds came from "20 mph" strings; highway lists were resolved
    assert np.isclose(westminster.arc_maxspeed_kph, 32.187, atol=0.01).mean() > 0.9
    assert set(np.unique(westminster.arc_class)) == {1, 2, 3}
    assert westminster.report.nodes < 3311 or westminster.report.nodes_outside_scc == 0


def test_graphml_shapes_follow_each_arc(westminster: RoadNetwork) -> None:
    validate_shapes(westminster, tolerance=0.02)


def test_csv_network_formats() -> None:
    grid = read_csv_network(NETWORKS / "grid-3-by-3" / "nodes.csv", NETWORKS / "grid-3-by-3" / "edges.csv")
    # easting/northing converted to WGS84; blank lengths are the great-circle distance (400 m), given ones kept
    assert 51.5 < grid.node_lat.min() < grid.node_lat.max() < 51.52
    assert grid.edge_length_m[0] == pytest.approx(400, abs=2)
    assert 450.0 in grid.edge_length_m.tolist()
    tri = build_network(
        read_csv_network(
            NETWORKS / "one-way-triangle" / "nodes.csv", NETWORKS / "one-way-triangle" / "edges.csv"
        )
    )
    assert tri.n_arcs == 3  # one-way: no reverse arcs


def _write(folder: Path, nodes: str, edges: str) -> Path:
    folder.mkdir()
    (folder / "nodes.csv").write_text(nodes)
    (folder / "edges.csv").write_text(edges)
    return folder


GOOD_NODES = "node_id,lat,lon\n1,51.5,-0.1\n2,51.5,-0.09\n"


@pytest.mark.parametrize(
    ("nodes", "edges", "message"),
    [
        (GOOD_NODES, "u,v,road_class\n1,2,minor\n", r"edges.csv: missing column\(s\) 'maxspeed_kph'"),
        (
            GOOD_NODES,
            "u,v,road_class,maxspeed_kph\n1,2,minor,fast\n",
            r"edges.csv row 1 \(line 2\), field 'maxspeed_kph': 'fast' is not a number",
        ),
        (
            GOOD_NODES,
            "u,v,road_class,maxspeed_kph\n1,2,minor,30\n1,7,minor,30\n",
            r"edges.csv row 2 \(line 3\), field 'v': node 7 is not in the nodes file",
        ),
        (
            GOOD_NODES,
            "u,v,road_class,maxspeed_kph\n1,2,footpath,30\n",
            r"edges.csv row 1 \(line 2\), field 'road_class': 'footpath' is not a road class",
        ),
        (
            GOOD_NODES,
            "u,v,road_class,maxspeed_kph\n1,2,minor,0\n",
            r"edges.csv row 1 \(line 2\), field 'maxspeed_kph': '0' must be greater than zero",
        ),
        (
            GOOD_NODES,
            "u,v,road_class,maxspeed_kph,oneway\n1,2,minor,30,yes\n",
            r"edges.csv row 1 \(line 2\), field 'oneway': 'yes' is not a number",
        ),
        (
            "node_id,lat,lon\n1,51.5,-0.1\n1,51.5,-0.09\n",
            "u,v,road_class,maxspeed_kph\n1,1,minor,30\n",
            r"nodes.csv row 2 \(line 3\), field 'node_id': node 1 already appears in row 1",
        ),
        (
            "node_id,x,y\n1,5,5\n",
            "u,v,road_class,maxspeed_kph\n",
            r"nodes.csv: needs columns 'lat' and 'lon'",
        ),
        (
            "node_id,lat,lon\n1,,-0.1\n",
            "u,v,road_class,maxspeed_kph\n",
            r"nodes.csv row 1 \(line 2\), field 'lat': is empty",
        ),
    ],
)
def test_csv_network_errors_name_file_row_and_field(
    tmp_path: Path, nodes: str, edges: str, message: str
) -> None:
    folder = _write(tmp_path / "net", nodes, edges)
    with pytest.raises(DataError, match=message):
        open_network(folder)


def test_os_reader_on_a_sample(tmp_path: Path) -> None:
    """The OS format's reader on a few rows in its real layout: shape points are placed per segment, in order."""
    (tmp_path / "n.csv").write_text(
        "node_id,lon,lat,x_bng,y_bng\n0,-0.10,51.50,0,0\n1,-0.09,51.50,0,0\n2,-0.09,51.51,0,0\n"
    )
    (tmp_path / "e.csv").write_text(
        "seg_id,u,v,length_m,road_class,os_class,speed_mph,maxspeed_kph,oneway\n"
        "7,0,1,700,a_road,a,30,48.3,0\n9,1,2,1100,minor,m,20,32.2,0\n8,2,2,0,minor,m,20,32.2,0\n"
    )
    (tmp_path / "s.csv").write_text(
        "seg_id,seq,x_bng,y_bng,lon,lat\n9,2,0,0,-0.091,51.507\n9,1,0,0,-0.092,51.503\n"
    )
    raw = read_os_network(tmp_path / "n.csv", tmp_path / "e.csv", tmp_path / "s.csv")
    assert raw.shape_ptr.tolist() == [0, 0, 2, 2]
    assert raw.shape_lat.tolist() == [51.503, 51.507]
    net = build_network(raw)
    assert net.report.self_loops == 1 and net.n_arcs == 4
    back = int(np.flatnonzero((net.arc_tail == 2) & (net.arc_head == 1))[0])
    assert net.shape_lat[net.shape_ptr[back] : net.shape_ptr[back + 1]].tolist() == [51.507, 51.503]


def test_artefact_round_trip(tmp_path: Path, westminster: RoadNetwork) -> None:
    path = tmp_path / "w.npz"
    save_network(dataclasses.replace(westminster, cch_order=np.arange(westminster.n_nodes)), path)
    back = load_network(path)
    assert back.report == westminster.report and back.name == westminster.name
    for field in ("node_lat", "node_lon", "arc_tail", "arc_head", "arc_class", "shape_ptr", "shape_lat"):
        assert np.array_equal(getattr(back, field), getattr(westminster, field)), field
    assert np.allclose(back.arc_length_m, westminster.arc_length_m, rtol=1e-6)
    assert back.cch_order is not None and back.cch_order.tolist() == list(range(westminster.n_nodes))


def test_open_network_rejects_unknown_things(tmp_path: Path) -> None:
    (tmp_path / "roads.shp").write_text("")
    with pytest.raises(DataError, match=r"roads.shp: not a network"):
        open_network(tmp_path / "roads.shp")
    (tmp_path / "bad.npz").write_text("nonsense")
    with pytest.raises(DataError, match=r"bad\.npz: not a Bluelight network file"):
        open_network(tmp_path / "bad.npz")
    with pytest.raises(DataError, match="file not found"):
        open_network(DATA / "missing.graphml")


def test_road_classes_are_stable() -> None:
    # the artefact stores class codes: reordering ROAD_CLASSES would silently re-class every road
    assert ROAD_CLASSES == ("motorway", "a_road", "b_road", "minor")
