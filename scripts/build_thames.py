"""Rebuild the Thames of the offline basemap: ``core/data/london_thames.geojson``.

    pip install -e '.[build]' && python scripts/build_thames.py [--source ../shared/data/boundaries]

No river geometry is bundled, but London's borough boundaries (London Datastore Statistical GIS Boundary Files,
OGL v2, contains OS data) leave the tidal Thames out: the boroughs' union has the river as a long inlet from its
eastern edge. Closing the union (a buffer out and back in by :data:`CLOSE_M`) fills the inlet; the largest piece of
the difference is the river, from Teddington to the eastern boundary. Upstream of Teddington the river lies inside
Richmond and Kingston and is not drawn. Simplified to 15 m, like the roads.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import mapping, shape
from shapely.ops import unary_union

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.coords import to_bng, to_wgs84  # noqa: E402

CLOSE_M = 600.0
"""Half the widest gap closed: the river is 200-1,300 m between the boroughs' edges."""


def main() -> None:
    """Close the boroughs' union, keep the largest gap, simplify and write."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "data" / "boundaries")
    ap.add_argument("--out", type=Path, default=ROOT / "core" / "data" / "london_thames.geojson")
    args = ap.parse_args()
    doc = json.loads((args.source / "london_boroughs_33.geojson").read_text())
    boroughs = [
        shapely.transform(shape(f["geometry"]), lambda xy: np.column_stack(to_bng(xy[:, 1], xy[:, 0])))
        for f in doc["features"]
    ]
    london = unary_union(boroughs).buffer(0)
    gaps = london.buffer(CLOSE_M).buffer(-CLOSE_M).difference(london)
    river = max(getattr(gaps, "geoms", [gaps]), key=lambda g: g.area).simplify(15.0)
    wgs = shapely.set_precision(
        shapely.transform(river, lambda xy: np.column_stack(to_wgs84(xy[:, 0], xy[:, 1])[::-1])), 1e-5
    )
    out = {
        "type": "FeatureCollection",
        "name": "The tidal Thames, the gap between London's borough boundaries (OGL v2, contains OS data)",
        "features": [{"type": "Feature", "properties": {"name": "River Thames"}, "geometry": mapping(wgs)}],
    }
    args.out.write_text(json.dumps(out, separators=(",", ":")))
    lon0, _, lon1, _ = wgs.bounds
    print(
        f"River Thames: {river.area / 1e6:.1f} km2, lon {lon0:.3f} to {lon1:.3f}; {args.out.stat().st_size:,} bytes"
    )


if __name__ == "__main__":
    main()
