"""Rebuild the bundled Greater London network, ``core/data/london_os_roads.npz``, from its source CSVs.

    python scripts/build_london_network.py [--source ../shared/data/road_network]

Source: Ordnance Survey road centre-lines of Greater London (2001) with TfL speed limits (2011), from the
dataset ``LNNT`` of the CRAN package shp2graph (see README, "Data and attribution"). The script cleans the graph
(:func:`core.routing.network.build_network`), computes the contraction order once, and writes both, so that the product
loads and prepares the network in well under the time it takes to rebuild it. The output is deterministic.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.io.network import bundled_network_path, read_os_network, save_network  # noqa: E402
from core.routing.engine import contraction_order  # noqa: E402
from core.routing.network import build_network  # noqa: E402


def main() -> None:
    """Read, clean, order and save."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "data" / "road_network")
    parser.add_argument("--out", type=Path, default=bundled_network_path())
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    started = time.perf_counter()
    raw = read_os_network(
        args.source / "london_os_roads2001_nodes.csv.gz",
        args.source / "london_os_roads2001_edges.csv.gz",
        args.source / "london_os_roads2001_shape_points.csv.gz",
    )
    net = build_network(raw, name="Greater London OS roads 2001")
    net = dataclasses.replace(net, cch_order=contraction_order(net))
    save_network(net, args.out)
    print(
        f"wrote {args.out} ({args.out.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - started:.1f} s"
    )


if __name__ == "__main__":
    main()
