"""Readers and writers of road networks: every file format Bluelight reads a network from.

- :func:`read_os_network`: the Greater London OS road centre-lines (nodes, edges and shape points as CSV), the
  source of the bundled network; it has no one-way data, so every edge is two-way.
- :func:`read_graphml`: an OSMnx GraphML export of OpenStreetMap (``oneway``, ``maxspeed`` strings such as
  ``"20 mph"`` and lists of ``highway`` values are understood).
- :func:`read_csv_network`: the plain format a service can bring its own network in
  (``docs/data/networks.md``, "Network CSV").
- :func:`save_network` / :func:`load_network`: the compact ``.npz`` artefact of a built network.

Readers return a :class:`~core.routing.network.RawNetwork`; :func:`open_network` also builds it.
"""

from __future__ import annotations

import ast
import json
import re
import zipfile
from dataclasses import asdict
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.bundled import bundled_path
from core.coords import haversine_m, to_wgs84
from core.errors import DataError
from core.io._tables import numeric_column, read_table, require_columns, where
from core.routing.network import ROAD_CLASSES, BuildReport, RawNetwork, RoadNetwork, build_network

__all__ = [
    "bundled_network_path",
    "load_london",
    "load_network",
    "open_network",
    "read_csv_network",
    "read_graphml",
    "read_os_network",
    "save_network",
]

MPH_TO_KPH = 1.609344
"""Kilometres per hour in one mile per hour."""

DEFAULT_MAXSPEED_KPH: dict[str, float] = {
    "motorway": 70 * MPH_TO_KPH,
    "a_road": 30 * MPH_TO_KPH,
    "b_road": 30 * MPH_TO_KPH,
    "minor": 30 * MPH_TO_KPH,
}
"""Speed limit assumed where an OSM way has none: the UK national motorway limit, and the 30 mph limit of a
built-up area for everything else (Highway Code rule 124)."""

OSM_HIGHWAY_CLASS: dict[str, str] = {
    "motorway": "motorway",
    "motorway_link": "motorway",
    "trunk": "a_road",
    "trunk_link": "a_road",
    "primary": "a_road",
    "primary_link": "a_road",
    "secondary": "b_road",
    "secondary_link": "b_road",
}
"""OSM ``highway`` values to road classes as UK mappers use them (trunk and primary are A roads, secondary are
B roads); every other drivable value is ``minor``."""

_FORMAT_VERSION = 1
_BUNDLED = "london_os_roads.npz"


def _class_codes(names: pd.Series, path: Path, field: str) -> npt.NDArray[np.uint8]:
    code = names.map({c: i for i, c in enumerate(ROAD_CLASSES)})
    bad = np.flatnonzero(code.isna().to_numpy())
    if bad.size:
        i = int(bad[0])
        msg = f"{where(path, i, field)}: {names.iloc[i]!r} is not a road class ({', '.join(ROAD_CLASSES)})"
        raise DataError(msg)
    return np.asarray(code.to_numpy(), dtype=np.uint8)


def _positions(
    node_ids: npt.NDArray[np.int64], refs: npt.NDArray[np.float64], path: Path, field: str
) -> npt.NDArray[np.int64]:
    """Positions in ``node_ids`` (sorted or not) of the node ids ``refs``; unknown ids are an error."""
    order = np.argsort(node_ids, kind="stable")
    pos = np.searchsorted(node_ids, refs, sorter=order)
    pos = np.clip(pos, 0, len(node_ids) - 1)
    found = order[pos]
    bad = np.flatnonzero(node_ids[found] != refs)
    if bad.size:
        i = int(bad[0])
        msg = f"{where(path, i, field)}: node {refs[i]:.0f} is not in the nodes file"
        raise DataError(msg)
    return found.astype(np.int64)


def _node_ids(df: pd.DataFrame, path: Path) -> npt.NDArray[np.int64]:
    ids = numeric_column(df, path, "node_id")
    frac = np.flatnonzero(ids != np.round(ids))
    if frac.size:
        msg = f"{where(path, int(frac[0]), 'node_id')}: {df['node_id'].iloc[int(frac[0])]!r} is not a whole number"
        raise DataError(msg)
    out = ids.astype(np.int64)
    _, first, counts = np.unique(out, return_index=True, return_counts=True)
    if (counts > 1).any():
        dup = int(np.sort(first[counts > 1])[0])
        rows = np.flatnonzero(out == out[dup])
        msg = f"{where(path, int(rows[1]), 'node_id')}: node {out[dup]} already appears in row {int(rows[0]) + 1}"
        raise DataError(msg)
    return out


def _no_shapes(
    n_edges: int,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    return np.zeros(n_edges + 1, dtype=np.int64), np.zeros(0), np.zeros(0)


def read_os_network(nodes_csv: Path, edges_csv: Path, shapes_csv: Path | None = None) -> RawNetwork:
    """Read the OS road centre-lines (``london_os_roads2001_*.csv.gz``; see ``shared/data/README.md``).

    The source has no direction, so every edge is two-way; ``maxspeed_kph`` is TfL's speed limit.
    """
    nodes = read_table(nodes_csv)
    edges = read_table(edges_csv)
    require_columns(nodes, nodes_csv, ["node_id", "lat", "lon"])
    require_columns(edges, edges_csv, ["seg_id", "u", "v", "length_m", "road_class", "maxspeed_kph"])
    node_id = _node_ids(nodes, nodes_csv)
    u = _positions(node_id, numeric_column(edges, edges_csv, "u"), edges_csv, "u")
    v = _positions(node_id, numeric_column(edges, edges_csv, "v"), edges_csv, "v")
    ptr, s_lat, s_lon = _no_shapes(len(edges))
    if shapes_csv is not None:
        shapes = read_table(shapes_csv)
        require_columns(shapes, shapes_csv, ["seg_id", "seq", "lat", "lon"])
        seg = numeric_column(shapes, shapes_csv, "seg_id")
        seq = numeric_column(shapes, shapes_csv, "seq")
        edge_pos = _positions(
            numeric_column(edges, edges_csv, "seg_id").astype(np.int64), seg, shapes_csv, "seg_id"
        )
        order = np.lexsort((seq, edge_pos))
        np.cumsum(np.bincount(edge_pos, minlength=len(edges)), out=ptr[1:])
        s_lat = numeric_column(shapes, shapes_csv, "lat")[order]
        s_lon = numeric_column(shapes, shapes_csv, "lon")[order]
    return RawNetwork(
        source=nodes_csv.name.removesuffix(".gz").removesuffix(".csv").removesuffix("_nodes"),
        node_id=node_id,
        node_lat=numeric_column(nodes, nodes_csv, "lat"),
        node_lon=numeric_column(nodes, nodes_csv, "lon"),
        edge_u=u,
        edge_v=v,
        edge_length_m=numeric_column(edges, edges_csv, "length_m"),
        edge_class=_class_codes(edges["road_class"], edges_csv, "road_class"),
        edge_maxspeed_kph=numeric_column(edges, edges_csv, "maxspeed_kph", positive=True),
        edge_oneway=np.zeros(len(edges), dtype=bool),
        shape_ptr=ptr,
        shape_lat=s_lat,
        shape_lon=s_lon,
    )


def read_csv_network(nodes_csv: Path, edges_csv: Path) -> RawNetwork:
    """Read a network in Bluelight's plain CSV format (``docs/data/networks.md``, "Network CSV").

    ``nodes.csv``: ``node_id`` and either ``lat,lon`` (WGS84) or ``easting,northing`` (EPSG:27700 metres).
    ``edges.csv``: ``u, v, road_class, maxspeed_kph`` and optionally ``length_m`` (default: the great-circle
    distance between the ends) and ``oneway`` (``1`` = only ``u -> v``; default ``0``).
    """
    nodes = read_table(nodes_csv)
    edges = read_table(edges_csv)
    require_columns(nodes, nodes_csv, ["node_id"])
    if {"lat", "lon"} <= set(nodes.columns):
        lat, lon = numeric_column(nodes, nodes_csv, "lat"), numeric_column(nodes, nodes_csv, "lon")
    elif {"easting", "northing"} <= set(nodes.columns):
        lat, lon = to_wgs84(
            numeric_column(nodes, nodes_csv, "easting"), numeric_column(nodes, nodes_csv, "northing")
        )
    else:
        msg = f"{nodes_csv.name}: needs columns 'lat' and 'lon', or 'easting' and 'northing'"
        raise DataError(msg)
    require_columns(edges, edges_csv, ["u", "v", "road_class", "maxspeed_kph"])
    node_id = _node_ids(nodes, nodes_csv)
    ptr, s_lat, s_lon = _no_shapes(len(edges))
    u = _positions(node_id, numeric_column(edges, edges_csv, "u"), edges_csv, "u")
    v = _positions(node_id, numeric_column(edges, edges_csv, "v"), edges_csv, "v")
    crow = haversine_m(lat[u], lon[u], lat[v], lon[v])
    length = numeric_column(edges, edges_csv, "length_m", default=np.nan) if "length_m" in edges else crow
    length = np.where(np.isnan(length), crow, length)
    oneway = numeric_column(edges, edges_csv, "oneway", default=0.0)
    bad = np.flatnonzero(~np.isin(oneway, (0.0, 1.0)))
    if bad.size:
        msg = (
            f"{where(edges_csv, int(bad[0]), 'oneway')}: {edges['oneway'].iloc[int(bad[0])]!r} is not 0 or 1"
        )
        raise DataError(msg)
    return RawNetwork(
        source=edges_csv.parent.name or edges_csv.stem,
        node_id=node_id,
        node_lat=lat,
        node_lon=lon,
        edge_u=u,
        edge_v=v,
        edge_length_m=length,
        edge_class=_class_codes(edges["road_class"].str.strip(), edges_csv, "road_class"),
        edge_maxspeed_kph=numeric_column(edges, edges_csv, "maxspeed_kph", positive=True),
        edge_oneway=oneway.astype(bool),
        shape_ptr=ptr,
        shape_lat=s_lat,
        shape_lon=s_lon,
    )


_SPEED = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*(mph|km/h|kph|kmh)?\s*$", re.IGNORECASE)


def _osm_list(value: str | None) -> list[str]:
    """OSMnx writes merged attributes as Python list literals (``"['20 mph', '30 mph']"``)."""
    if value is None or value == "":
        return []
    text = value.strip()
    if text.startswith("["):
        try:
            return [str(x) for x in ast.literal_eval(text)]
        except (ValueError, SyntaxError):
            return [text]
    return [text]


def parse_maxspeed_kph(value: str | None) -> float | None:
    """An OSM ``maxspeed`` in km/h, or None where it gives no number.

    ``"20 mph"`` → 32.2, ``"50"`` → 50 (km/h is OSM's default unit); a list is averaged as OSMnx does;
    ``"none"``, ``"signals"`` or nothing gives None.

    >>> round(parse_maxspeed_kph("20 mph"), 1), parse_maxspeed_kph("['30', '50']"), parse_maxspeed_kph("national")
    (32.2, 40.0, None)
    """
    speeds = []
    for item in _osm_list(value):
        m = _SPEED.match(item)
        if m:
            speeds.append(float(m.group(1)) * (MPH_TO_KPH if (m.group(2) or "").lower() == "mph" else 1.0))
    return sum(speeds) / len(speeds) if speeds else None


def osm_road_class(highway: str | None) -> str:
    """The road class of an OSM ``highway`` value, or of the most important value in a list of them."""
    classes = [OSM_HIGHWAY_CLASS.get(h, "minor") for h in _osm_list(highway)] or ["minor"]
    return min(classes, key=ROAD_CLASSES.index)


def _linestring(wkt: str | None) -> list[tuple[float, float]]:
    if not wkt:
        return []
    inner = wkt[wkt.index("(") + 1 : wkt.rindex(")")]
    return [(float(p.split()[1]), float(p.split()[0])) for p in inner.split(",")]


def read_graphml(path: Path) -> RawNetwork:
    """Read an OSMnx GraphML file (a directed MultiDiGraph in EPSG:4326).

    OSMnx already stores a two-way street as two edges and a one-way street as one, so each edge becomes one arc;
    an edge not marked ``oneway`` whose reverse is missing (a cut at the area's edge) gets its reverse too.
    """
    import networkx as nx  # only this reader needs it

    if not path.exists():
        msg = f"{path}: file not found"
        raise DataError(msg)
    try:
        g = nx.read_graphml(path, force_multigraph=True)
    except (nx.NetworkXError, SyntaxError, ValueError) as err:
        msg = f"{path}: not a readable GraphML file: {err}"
        raise DataError(msg) from err
    names = list(g.nodes)
    pos = {name: i for i, name in enumerate(names)}
    try:
        lat = np.array([float(g.nodes[n]["y"]) for n in names])
        lon = np.array([float(g.nodes[n]["x"]) for n in names])
        node_id = np.array([int(n) for n in names], dtype=np.int64)
    except (KeyError, ValueError) as err:
        msg = f"{path.name}: every node needs a numeric id and 'x'/'y' coordinates ({err})"
        raise DataError(msg) from err
    u: list[int] = []
    v: list[int] = []
    cls: list[int] = []
    oneway: list[bool] = []
    ptr: list[int] = [0]
    length: list[float] = []
    speed: list[float] = []
    s_lat: list[float] = []
    s_lon: list[float] = []
    for k, (a, b, data) in enumerate(g.edges(data=True)):
        cname = osm_road_class(data.get("highway"))
        try:
            length.append(float(data["length"]))
        except (KeyError, ValueError) as err:
            msg = f"{path.name} edge {k} ({a} -> {b}), field 'length': {data.get('length')!r} is not a number"
            raise DataError(msg) from err
        u.append(pos[a])
        v.append(pos[b])
        cls.append(ROAD_CLASSES.index(cname))
        speed.append(parse_maxspeed_kph(data.get("maxspeed")) or DEFAULT_MAXSPEED_KPH[cname])
        oneway.append(str(data.get("oneway", "False")).strip() in {"True", "true", "1", "yes"})
        line = _linestring(data.get("geometry"))
        if len(line) > 1 and _closer_to_end(line, lat[pos[a]], lon[pos[a]]):
            line.reverse()  # the WKT's end points are the nodes themselves, so this orients it u -> v
        pts = line[1:-1]
        s_lat.extend(p[0] for p in pts)
        s_lon.extend(p[1] for p in pts)
        ptr.append(len(s_lat))
    return RawNetwork(
        source=path.stem,
        node_id=node_id,
        node_lat=lat,
        node_lon=lon,
        edge_u=np.array(u, dtype=np.int64),
        edge_v=np.array(v, dtype=np.int64),
        edge_length_m=np.array(length),
        edge_class=np.array(cls, dtype=np.uint8),
        edge_maxspeed_kph=np.array(speed),
        edge_oneway=np.array(oneway, dtype=bool),
        shape_ptr=np.array(ptr, dtype=np.int64),
        shape_lat=np.array(s_lat),
        shape_lon=np.array(s_lon),
    )


def _closer_to_end(pts: list[tuple[float, float]], lat: float, lon: float) -> bool:
    first, last = pts[0], pts[-1]
    return bool(haversine_m(lat, lon, last[0], last[1]) < haversine_m(lat, lon, first[0], first[1]))


def save_network(net: RoadNetwork, path: Path) -> None:
    """Write ``net`` as a compressed ``.npz`` (compact dtypes; about 5 MB for Greater London)."""
    meta = {"format": _FORMAT_VERSION, "name": net.name, "report": asdict(net.report)}
    arrays: dict[str, npt.NDArray[np.generic]] = {
        "meta": np.array(json.dumps(meta)),
        "node_id": net.node_id,
        "node_lat": net.node_lat,
        "node_lon": net.node_lon,
        "arc_tail": net.arc_tail.astype(np.int32),
        "arc_head": net.arc_head.astype(np.int32),
        "arc_length_m": net.arc_length_m.astype(np.float32),
        "arc_class": net.arc_class,
        "arc_maxspeed_kph": net.arc_maxspeed_kph.astype(np.float32),
        "shape_ptr": net.shape_ptr.astype(np.int32),
        "shape_lat": net.shape_lat,
        "shape_lon": net.shape_lon,
    }
    if net.cch_order is not None:
        arrays["cch_order"] = net.cch_order.astype(np.int32)
    with path.open("wb") as fh:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]


def load_network(path: Path) -> RoadNetwork:
    """Read a network written by :func:`save_network`.

    Raises
    ------
    DataError
        For a missing file, or one that is not a network Bluelight wrote (never numpy's advice to unpickle it).
    """
    if not path.is_file():
        msg = f"{path}: file not found"
        raise DataError(msg)
    if not zipfile.is_zipfile(path):
        msg = f"{path}: not a Bluelight network file (a .npz archive written by `save_network`)"
        raise DataError(msg)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != _FORMAT_VERSION:
                msg = f"{path}: network format {meta.get('format')} is not {_FORMAT_VERSION}; rebuild it"
                raise DataError(msg)
            return RoadNetwork(
                name=meta["name"],
                node_id=z["node_id"].astype(np.int64),
                node_lat=z["node_lat"],
                node_lon=z["node_lon"],
                arc_tail=z["arc_tail"].astype(np.int64),
                arc_head=z["arc_head"].astype(np.int64),
                arc_length_m=z["arc_length_m"].astype(np.float64),
                arc_class=z["arc_class"],
                arc_maxspeed_kph=z["arc_maxspeed_kph"].astype(np.float64),
                shape_ptr=z["shape_ptr"].astype(np.int64),
                shape_lat=z["shape_lat"],
                shape_lon=z["shape_lon"],
                report=BuildReport(**meta["report"]),
                cch_order=z["cch_order"].astype(np.int64) if "cch_order" in z else None,
            )
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile) as err:
        if isinstance(err, DataError):
            raise
        msg = f"{path}: not a Bluelight network file ({type(err).__name__}: {err})"
        raise DataError(msg) from err


def bundled_network_path() -> Path:
    """Where the Greater London network shipped with the package lives."""
    return bundled_path(_BUNDLED)


def load_london() -> RoadNetwork:
    """The bundled Greater London network (OS road centre-lines 2001, TfL speed limits 2011)."""
    return load_network(bundled_network_path())


def open_network(path: Path | None = None) -> RoadNetwork:
    """Any network by path; None gives the bundled London network.

    ``path`` is a ``.npz`` artefact, an OSMnx ``.graphml`` file, or a folder holding ``nodes.csv`` and
    ``edges.csv``.
    """
    if path is None:
        return load_london()
    if path.is_dir():
        return build_network(read_csv_network(path / "nodes.csv", path / "edges.csv"))
    if path.suffix == ".graphml":
        return build_network(read_graphml(path))
    if path.suffix == ".npz":
        return load_network(path)
    msg = (
        f"{path}: not a network (expected a .npz or .graphml file, or a folder with nodes.csv and edges.csv)"
    )
    raise DataError(msg)
