"""Routing benchmark on the bundled Greater London network: prints what it measures, against the targets.

    python bench/bench_routing.py [--incidents 200] [--vehicles 50] [--radius-km 4] [--seed 1]

1. load and preparation (network artefact, contraction hierarchy, every band of both network profiles) and
   resident memory afterwards;
2. many-to-one, N vehicles within R km of a random incident, for every profile and several departure times:
   median and p95 per query, on pre-snapped points and including the snapping of raw coordinates;
3. route geometry of one pair;
4. the same many-to-one queries answered by networkx, python-igraph, scipy's Dijkstra (with and without a
   1,200 s limit) and Bluelight, checked to agree to the millisecond, with each one's median and our speed-up.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from collections.abc import Callable
from datetime import datetime
from statistics import median
from typing import Any

import numpy as np

from core.io import load_london, open_engine
from core.routing.engine import NetworkRouter, RoutingEngine
from core.routing.network import Snapped
from results import write_result
from speed_probe import probe_s

DEPARTURES = {
    "Mon 03:00": datetime(2016, 1, 4, 3, 0),
    "Mon 08:30": datetime(2016, 1, 4, 8, 30),
    "Wed 13:00": datetime(2016, 1, 6, 13, 0),
    "Fri 17:30": datetime(2016, 1, 8, 17, 30),
    "Sat 14:00": datetime(2016, 1, 9, 14, 0),
}


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q))


def verdict(value: float, target: float) -> str:
    return "met" if value <= target else "MISSED"


def timed(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[float, Any]:
    """One call's wall time in milliseconds, and its result."""
    t = time.perf_counter_ns()
    out = fn(*args, **kwargs)
    return (time.perf_counter_ns() - t) / 1e6, out


def snap_and_query(
    engine: RoutingEngine, router: Any, lat: np.ndarray, lon: np.ndarray, when: datetime
) -> Any:
    """The auction's real hot path: raw coordinates (vehicles, then the incident) to travel times."""
    pts = engine.snap(lat, lon)
    return router.many_to_one(pts[:-1], pts[-1], depart=when)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--incidents", type=int, default=200)
    ap.add_argument("--vehicles", type=int, default=50)
    ap.add_argument("--radius-km", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--networkx-incidents", type=int, default=20, help="networkx is slow: fewer incidents")
    args = ap.parse_args()
    print(f"bench_routing: {os.cpu_count()} cores, seed {args.seed}")

    # 1. load and prepare
    t0 = time.perf_counter()
    net = load_london()
    t1 = time.perf_counter()
    engine = open_engine(net)
    t2 = time.perf_counter()
    routers = {name: engine.router(name) for name in ("blue-light", "civilian", "straight-line")}
    for r in routers.values():
        if isinstance(r, NetworkRouter):
            r.prepare()
    t3 = time.perf_counter()
    bands = {n: len(r._bands) for n, r in routers.items() if isinstance(r, NetworkRouter)}
    print("\n1. load and preparation")
    print(
        f"   network artefact load      {1e3 * (t1 - t0):8.0f} ms   ({net.n_nodes:,} nodes, {net.n_arcs:,} arcs)"
    )
    print(f"   contraction hierarchy      {1e3 * (t2 - t1):8.0f} ms   (from the shipped order)")
    print(f"   customise every band       {1e3 * (t3 - t2):8.0f} ms   ({bands})")
    total = t3 - t0
    print(f"   total                      {1e3 * total:8.0f} ms   target <= 3000 ms: {verdict(total, 3.0)}")
    rss = rss_mb()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"   resident memory now {rss:.0f} MB, peak {peak:.0f} MB   target <= 400 MB: {verdict(peak, 400)}")

    # the workload: incidents at random nodes, vehicles at random nodes within the radius
    rng = np.random.default_rng(args.seed)
    incidents = rng.choice(net.n_nodes, args.incidents, replace=False)
    groups = []
    for inc in incidents:
        near = net.nodes_within_m(net.node_lat[inc], net.node_lon[inc], args.radius_km * 1000)
        near = near[near != inc]
        groups.append(rng.choice(near, min(args.vehicles, len(near)), replace=False))

    def at(idx: np.ndarray) -> Snapped:
        idx = np.asarray(idx, dtype=np.int64)
        return Snapped(net.node_lat[idx], net.node_lon[idx], idx, np.zeros(len(idx)))

    # 2. many-to-one
    print(
        f"\n2. many-to-one: {args.vehicles} vehicles within {args.radius_km:g} km -> 1 incident, "
        f"{args.incidents} incidents (ms per query; target median <= 0.2, p95 <= 1)"
    )
    print(
        f"   {'profile':14s} {'departure':10s} {'median':>7s} {'p95':>7s} {'+snap med':>9s} {'+snap p95':>9s}"
    )
    worst_med, worst_p95 = 0.0, 0.0
    for name, router in routers.items():
        for label, when in DEPARTURES.items():
            router.many_to_one(at(groups[0]), at(incidents[:1]), depart=when)  # warm this thread's queries
            plain, snapping = [], []
            for inc, veh in zip(incidents, groups, strict=True):
                ms, _ = timed(router.many_to_one, at(veh), at([inc]), depart=when)
                plain.append(ms)
                lat = np.concatenate([net.node_lat[veh], net.node_lat[[inc]]])
                lon = np.concatenate([net.node_lon[veh], net.node_lon[[inc]]])
                ms, _ = timed(snap_and_query, engine, router, lat, lon, when)
                snapping.append(ms)
            med, p95 = median(plain), pct(plain, 95)
            worst_med, worst_p95 = max(worst_med, med), max(worst_p95, p95)
            print(
                f"   {name:14s} {label:10s} {med:7.3f} {p95:7.3f} {median(snapping):9.3f} {pct(snapping, 95):9.3f}"
            )
    print(
        f"   worst median {worst_med:.3f} ms: {verdict(worst_med, 0.2)}; worst p95 {worst_p95:.3f} ms: "
        f"{verdict(worst_p95, 1.0)}"
    )

    # 3. route geometry
    blue = routers["blue-light"]
    when = DEPARTURES["Mon 08:30"]
    route_ms, points = [], []
    for inc, veh in zip(incidents, groups, strict=True):
        ms, route = timed(blue.route, at(veh[:1]), at([inc]), depart=when)
        route_ms.append(ms)
        points.append(len(route.lat))
    med = median(route_ms)
    print(
        f"\n3. route geometry (blue-light, one pair, median {int(median(points))} polyline points): "
        f"median {med:.3f} ms, p95 {pct(route_ms, 95):.3f} ms   target <= 1 ms: {verdict(pct(route_ms, 95), 1.0)}"
    )

    # 4. the same queries with other libraries
    medians = compare(net, blue, incidents, groups, when, args.networkx_incidents)
    route_p95 = pct(route_ms, 95)
    n_queries = len(incidents) * len(DEPARTURES)
    write_result(
        "routing",
        f"The routing engine on the bundled London network ({args.vehicles} vehicles within {args.radius_km:g} km "
        f"of each of {args.incidents} incidents)",
        [
            {
                "what": "load + hierarchy + every band",
                "measured": total,
                "unit": "s",
                "target": "<= 3",
                "met": total <= 3.0,
                "n": 1,
            },
            {
                "what": "peak memory after loading",
                "measured": peak,
                "unit": "MB",
                "target": "<= 400",
                "met": peak <= 400,
                "n": 1,
            },
            {
                "what": "many-to-one, worst median (profile x departure)",
                "measured": worst_med,
                "unit": "ms",
                "target": "<= 0.2",
                "met": worst_med <= 0.2,
                "n": n_queries,
            },
            {
                "what": "many-to-one, worst p95",
                "measured": worst_p95,
                "unit": "ms",
                "target": "<= 1",
                "met": worst_p95 <= 1.0,
                "n": n_queries,
            },
            {
                "what": "route geometry of one pair, p95",
                "measured": route_p95,
                "unit": "ms",
                "target": "<= 1",
                "met": route_p95 <= 1.0,
                "n": len(incidents),
            },
            *[
                {"what": f"same queries: {name}, median", "measured": med, "unit": "ms", "n": n}
                for name, (med, n) in medians.items()
            ],
        ],
        probe_s=probe_s(engine),
    )


def _nx_many(g, nx, inc, veh):  # type: ignore[no-untyped-def]
    dist = nx.single_source_dijkstra_path_length(g, int(inc))
    return np.array([dist.get(int(v), np.inf) for v in veh])


def compare(
    net, router: NetworkRouter, incidents, groups, when, nx_count: int
) -> dict[str, tuple[float, int]]:  # type: ignore[no-untyped-def]
    import igraph as ig
    import networkx as nx
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import dijkstra

    w = router.arc_weights_ms(when)
    wf = w.astype(float)
    rev_csr = csr_array((wf, (net.arc_head, net.arc_tail)), shape=(net.n_nodes,) * 2)
    g_ig = ig.Graph(
        n=net.n_nodes, edges=np.column_stack([net.arc_head, net.arc_tail]).tolist(), directed=True
    )
    g_ig.es["w"] = wf.tolist()
    g_nx = nx.DiGraph()
    g_nx.add_weighted_edges_from(zip(net.arc_head.tolist(), net.arc_tail.tolist(), wf.tolist(), strict=True))

    def ours(inc, veh):  # type: ignore[no-untyped-def]
        src = Snapped(net.node_lat[veh], net.node_lon[veh], veh, np.zeros(len(veh)))
        tgt = Snapped(net.node_lat[[inc]], net.node_lon[[inc]], np.array([inc]), np.zeros(1))
        return np.rint(router.many_to_one(src, tgt, depart=when) * 1000)

    engines = {
        "networkx single_source_dijkstra": lambda inc, veh: _nx_many(g_nx, nx, inc, veh),
        "python-igraph distances": lambda inc, veh: np.array(
            g_ig.distances(int(inc), veh.tolist(), weights="w")[0]
        ),
        "scipy csgraph.dijkstra": lambda inc, veh: dijkstra(rev_csr, indices=int(inc))[veh],
        "scipy csgraph.dijkstra limit=1200 s": lambda inc, veh: dijkstra(
            rev_csr, indices=int(inc), limit=1.2e6
        )[veh],
        "bluelight (CCH many-to-one)": ours,
    }
    print("\n4. the same blue-light many-to-one queries (Mon 08:30), answers compared to the millisecond")
    medians: dict[str, float] = {}
    for name, fn in engines.items():
        n = nx_count if name.startswith("networkx") else len(incidents)
        times, mismatches = [], 0
        for inc, veh in list(zip(incidents, groups, strict=True))[:n]:
            ms, got = timed(fn, inc, veh)
            times.append(ms)
            want = ours(inc, veh)
            got = np.asarray(got, dtype=float)
            limited = name.endswith("1200 s")
            check = ~np.isinf(got) if limited else np.ones(len(got), bool)
            mismatches += int((np.abs(got[check] - want[check]) > 1).sum())
            if limited:
                mismatches += int((~check & (want <= 1.2e6)).sum())
        medians[name] = median(times)
        print(f"   {name:38s} median {medians[name]:9.3f} ms over {n:3d} queries, disagreements {mismatches}")
    ours_med = medians["bluelight (CCH many-to-one)"]
    for name, med in medians.items():
        if not name.startswith("bluelight"):
            print(f"   speed-up over {name:38s} x{med / ours_med:,.0f}")
    return {
        name: (med, len(incidents) if not name.startswith("networkx") else nx_count)
        for name, med in medians.items()
    }


if __name__ == "__main__":
    main()
