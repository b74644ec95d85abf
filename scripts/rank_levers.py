"""Issue 35's last two ranking levers, tried on REAL DATA (LFB 2009): an inner-London speed factor, a turn penalty.

``bluelight rank-check`` asks, of each dwelling fire whose first two pumps came from different stations, whether the
engine times the first-arriving pump's station as the faster. Here each pair's two routes (the fitted
``blue-light`` profile's own) are decomposed into what a lever would price:

- the route's travel seconds inside Inner London (the ONS statistical definition: Camden, City and Hackney,
  Hammersmith and Fulham, Haringey, Islington, Kensington and Chelsea, Lambeth, Lewisham, Newham, Southwark, Tower
  Hamlets, Wandsworth, Westminster; each arc by its head node's CCG);
- the route's turns: nodes where its heading changes by more than 45 degrees (a turn across or into a side road,
  which a junction delay charges no more than going straight on).

A lever re-prices the same routes (first order: a route that the lever would change is not re-routed): a factor
``a`` on inner-London seconds gives ``T + (a - 1) * inner_s``, a penalty ``p`` gives ``T + p * turns``. Each
lever's value is chosen on four date blocks of fires (by ranking accuracy, over a grid) and scored on the fifth,
for each of the five; the held-out accuracy is set against the engine's, with McNemar's exact test on the pairs
that changed. The grid's in-sample best is printed too, as an optimistic bound.

Run: ``python scripts/rank_levers.py [--out docs/method/rank_levers.json]`` (a few seconds).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.clock import hours_of_week
from core.io import open_engine
from core.io.geography import load_geography
from core.io.lfb import bundled_lfb_paths, read_lfb_records
from core.routing.engine import NetworkRouter, RoutingEngine
from core.routing.journeys import date_block_folds

INNER = (
    "Camden",
    "City and Hackney",
    "Hammersmith and Fulham",
    "Haringey",
    "Islington",
    "Kensington and Chelsea",
    "Lambeth",
    "Lewisham",
    "Newham",
    "Southwark",
    "Tower Hamlets",
    "Wandsworth",
    "Westminster",
)
TURN_DEGREES = 45.0
FACTORS = np.round(np.arange(0.70, 1.301, 0.025), 3)
PENALTIES = np.array([0.0, 1, 2, 3, 5, 7.5, 10, 15, 20, 30])
FOLDS = 5


def _routes(engine: RoutingEngine, profile: str) -> dict[str, Any]:
    """Every pair's two routes, timed and decomposed (module docstring)."""
    records = read_lfb_records(*bundled_lfb_paths())
    f = records.fires
    both = f["second_pump_station"].notna() & (f["second_pump_station"] != f["first_pump_station"])
    f = f[both.to_numpy()].reset_index(drop=True)
    net = engine.net
    index = {n: k for k, n in enumerate(records.stations["name"])}
    stations = net.on_road(records.stations["lat"].to_numpy(float), records.stations["lon"].to_numpy(float))
    fires = engine.snap(f["lat"].to_numpy(float), f["lon"].to_numpy(float))
    hours = hours_of_week(f["call_time"])
    router = engine.router(profile)
    assert isinstance(router, NetworkRouter)
    geo = load_geography()
    inner_ccg = np.isin(np.array(geo.ccg_names), INNER)
    node_ccg = geo.ccg_index(net.node_lat, net.node_lon)
    node_inner = np.where(node_ccg >= 0, inner_ccg[np.maximum(node_ccg, 0)], False)
    xy = net.project_m(net.node_lat, net.node_lon)
    x, y = xy[:, 0], xy[:, 1]
    times = {hour: router.profile.arc_travel_time_s(net, int(hour)) for hour in np.unique(hours)}

    out = {k: np.full((len(f), 2), np.nan) for k in ("time_s", "inner_s", "turns")}
    for i in range(len(f)):
        arc_s = times[int(hours[i])]
        for side, column in enumerate(("first_pump_station", "second_pump_station")):
            try:
                arcs = router.path_arcs(
                    stations[[index[f[column].iloc[i]]]], fires[[i]], depart=int(hours[i])
                )
            except Exception:
                continue
            heading = np.degrees(
                np.arctan2(
                    y[net.arc_head[arcs]] - y[net.arc_tail[arcs]],
                    x[net.arc_head[arcs]] - x[net.arc_tail[arcs]],
                )
            )
            change = np.abs((np.diff(heading) + 180.0) % 360.0 - 180.0)
            out["time_s"][i, side] = arc_s[arcs].sum()
            out["inner_s"][i, side] = arc_s[arcs][node_inner[net.arc_head[arcs]]].sum()
            out["turns"][i, side] = float((change > TURN_DEGREES).sum())
    observed = (f["second_attendance_s"] - f["attendance_s"]).to_numpy(float)
    keep = np.isfinite(out["time_s"]).all(axis=1)
    return {
        **{k: v[keep] for k, v in out.items()},
        "observed_gap_s": observed[keep],
        "fold": date_block_folds(f["call_time"], FOLDS)[keep],
        "n_dropped": int((~keep).sum()),
    }


def _right(r: dict[str, Any], lever: str, value: float) -> np.ndarray:
    """Whether each pair is ranked right (the first-arriving pump's station faster) with the lever at ``value``."""
    t = r["time_s"] + ((value - 1.0) * r["inner_s"] if lever == "inner_factor" else value * r["turns"])
    return np.asarray(t[:, 1] - t[:, 0] > 0)


def _lever(r: dict[str, Any], lever: str, grid: np.ndarray) -> dict[str, Any]:
    base = _right(r, lever, 1.0 if lever == "inner_factor" else 0.0)
    held = np.zeros(len(base), dtype=bool)
    chosen = []
    for k in range(FOLDS):
        train, test = r["fold"] != k, r["fold"] == k
        best = max(grid, key=lambda v: float(_right(r, lever, float(v))[train].mean()))
        chosen.append(float(best))
        held[test] = _right(r, lever, float(best))[test]
    fixed, broken = int((held & ~base).sum()), int((~held & base).sum())
    in_sample = {f"{v:g}": float(_right(r, lever, float(v)).mean()) for v in grid}
    best_in = max(in_sample, key=lambda v: in_sample[v])
    return {
        "chosen_per_fold": chosen,
        "held_out_accuracy": float(held.mean()),
        "pairs_fixed": fixed,
        "pairs_broken": broken,
        "mcnemar_p": float(binomtest(fixed, fixed + broken).pvalue) if fixed + broken else 1.0,
        "in_sample_best": {"value": float(best_in), "accuracy": in_sample[best_in]},
        "in_sample": in_sample,
    }


def main() -> None:
    """Route, decompose, try both levers; print the JSON (and write it with ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="blue-light")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    engine = open_engine()
    r = _routes(engine, args.profile)
    base = _right(r, "turns", 0.0)
    inner_share = float(r["inner_s"].sum() / r["time_s"].sum())
    both_inner = (r["inner_s"] / r["time_s"]).round(2)
    mixed = float((np.abs(both_inner[:, 0] - both_inner[:, 1]) > 0.25).mean())
    result = {
        "data": "REAL DATA: LFB dwelling fires of 2009, first two pumps from different stations",
        "profile": args.profile,
        "pairs": len(base),
        "pairs_dropped_no_route": r["n_dropped"],
        "engine_accuracy": float(base.mean()),
        "inner_london_share_of_route_time": inner_share,
        "pairs_whose_routes_differ_in_inner_share_by_over_25_points": mixed,
        "mean_turns_per_route": float(r["turns"].mean()),
        "inner_factor": _lever(r, "inner_factor", FACTORS),
        "turn_penalty_s": _lever(r, "turns", PENALTIES),
    }
    text = json.dumps(result, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
