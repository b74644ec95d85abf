"""Rebuild the bundled geography: ``core/data/london_ccgs_2016.npz`` (CCG raster) and ``.geojson`` (outlines).

    pip install shapely && python scripts/build_geography.py [--source ../shared/data/boundaries]

Source: London Datastore Statistical GIS Boundary Files (33 boroughs, OGL v2, contains OS data). City of London and
Hackney are dissolved into one CCG. Outlines are simplified to 10 m for the map; the raster is 50 m on the British
National Grid, extended by the boundary tolerance with the nearest CCG (scipy's distance transform).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
import shapely
from scipy.ndimage import distance_transform_edt
from shapely.geometry import mapping, shape
from shapely.ops import unary_union

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.coords import to_bng, to_wgs84  # noqa: E402
from core.records.geography import BOUNDARY_TOLERANCE_M, CCG_SECTOR  # noqa: E402

CELL_M = 50.0
MERGED = {"City of London": "City and Hackney", "Hackney": "City and Hackney"}


def slug(name: str) -> str:
    """CCG code of a name: ``"City and Hackney"`` -> ``"city-and-hackney"``."""
    return re.sub(r"[^a-z]+", "-", name.lower()).strip("-")


def main() -> None:
    """Dissolve, rasterise, simplify and write."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "data" / "boundaries")
    ap.add_argument("--out", type=Path, default=ROOT / "core" / "data")
    args = ap.parse_args()
    doc = json.loads((args.source / "london_boroughs_33.geojson").read_text())
    parts: dict[str, list] = {}
    for feat in doc["features"]:
        name = MERGED.get(feat["properties"]["NAME"], feat["properties"]["NAME"])
        geom = shapely.transform(
            shape(feat["geometry"]), lambda xy: np.column_stack(to_bng(xy[:, 1], xy[:, 0]))
        )
        parts.setdefault(name, []).append(geom)
    names = sorted(parts)
    codes = [slug(n) for n in names]
    assert sorted(codes) == sorted(CCG_SECTOR), set(codes) ^ set(CCG_SECTOR)
    polys = [unary_union(parts[n]).buffer(0) for n in names]

    minx, miny, maxx, maxy = unary_union(polys).bounds
    pad = BOUNDARY_TOLERANCE_M + CELL_M
    x0, y0 = np.floor((minx - pad) / CELL_M) * CELL_M, np.floor((miny - pad) / CELL_M) * CELL_M
    cols, rows = int(np.ceil((maxx + pad - x0) / CELL_M)), int(np.ceil((maxy + pad - y0) / CELL_M))
    cx, cy = np.meshgrid(x0 + (np.arange(cols) + 0.5) * CELL_M, y0 + (np.arange(rows) + 0.5) * CELL_M)
    raster = np.full((rows, cols), -1, dtype=np.int8)
    for i, poly in enumerate(polys):
        shapely.prepare(poly)
        raster[shapely.contains_xy(poly, cx, cy)] = i
    dist, (ri, ci) = distance_transform_edt(raster < 0, return_indices=True)
    near = (raster < 0) & (dist * CELL_M <= BOUNDARY_TOLERANCE_M)
    raster[near] = raster[ri[near], ci[near]]
    np.savez_compressed(
        args.out / "london_ccgs_2016.npz",
        raster=raster,
        origin_m=np.array([x0, y0]),
        cell_m=np.array(CELL_M),
        codes=np.array(codes),
        names=np.array(names),
    )
    features = []
    for code, name, poly in zip(codes, names, polys, strict=True):
        simple = poly.simplify(10.0)
        wgs = shapely.transform(simple, lambda xy: np.column_stack(to_wgs84(xy[:, 0], xy[:, 1])[::-1]))
        wgs = shapely.set_precision(wgs, 1e-5)
        features.append(
            {
                "type": "Feature",
                "properties": {"ccg": code, "name": name, "sector": CCG_SECTOR[code]},
                "geometry": mapping(wgs),
            }
        )
    out = {
        "type": "FeatureCollection",
        "name": "London CCGs 2016 (OGL v2, contains OS data)",
        "features": features,
    }
    (args.out / "london_ccgs_2016.geojson").write_text(json.dumps(out, separators=(",", ":")))
    inside = (raster >= 0).sum()
    print(
        f"{len(codes)} CCGs; raster {rows} x {cols} cells of {CELL_M:g} m, {inside * CELL_M**2 / 1e6:,.0f} km2 labelled"
    )


if __name__ == "__main__":
    main()
