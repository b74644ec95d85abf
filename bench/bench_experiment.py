"""Experiment benchmark: every Category A call of a data set (``--all``), one process; prints calls per second and
where the time goes.

    python bench/bench_experiment.py --data DIR [--condition 12M-nC] [--engine blue-light] [--profile-calls 20000]

Targets (issue 16): every Category A call of the synthetic year (condition 12M-nC) in <= 120 s (>= 3,700 calls/s)
with peak memory <= 2.5 GB, on this 2-core machine. The breakdown profiles (cProfile) a fresh evaluator on the first
``--profile-calls`` calls of the condition, as cold as the timed run, after it; its shares are of that run.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import resource
import time
from pathlib import Path

from core.io import open_engine, read_dataset
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.calls import calls_fingerprint
from core.study.evaluation import CallEvaluator
from core.study.experiments import CONDITIONS, experiment_calls, run_experiment

PARTS: dict[str, tuple[tuple[str, str], ...]] = {
    "idle-interval routes (path + shape)": (("core/study/idle.py", "_routes_of"),),
    "idle-interval travel times (sweeps)": (("core/study/idle.py", "_durations"),),
    "idle positions along routes": (("core/routing/engine.py", "points_at"),),
    "idle query (hours, bounds, order)": (("core/study/idle.py", "at_many"),),
    "routing the call (historical + bidders)": (
        ("core/routing/engine.py", "one_to_one"),
        ("core/routing/engine.py", "many_to_one"),
        ("core/routing/engine.py", "many_to_one_each"),
    ),
    "snapping (bidders on the road)": (("core/routing/network.py", "on_road"),),
    "bids and allocation": (
        ("core/dispatch/bids.py", "compute_bids"),
        ("core/dispatch/mechanisms.py", "allocate"),
    ),
    "workload (jobs on shift)": (("core/study/evaluation.py", "jobs_done"),),
}
"""The breakdown's parts: the cumulative time of these functions. The idle query is ``IdleFleet.at_many`` less the
routes, times and positions it asks for; the bids are less their travel-time factor (the bidders' many-to-one query,
a part of routing the call), plus the study auctions' picks of a batch; bookkeeping is the rest of ``evaluate_many``."""


def _cumulative(stats: pstats.Stats, file: str, name: str, *, by: str | None = None) -> float:
    """The cumulative seconds of ``file``'s function ``name``; only of its calls from file ``by`` if given."""
    raw = stats.stats  # type: ignore[attr-defined]
    found = [v for (f, _, n), v in raw.items() if f.endswith(file) and n == name]
    if by is None:
        return sum(v[3] for v in found)
    return sum(c[3] for v in found for (cf, _, _), c in v[4].items() if cf.endswith(by))


def breakdown(ds: Dataset, engine: RoutingEngine, ids: list[str], profile: str) -> dict[str, float]:
    """Seconds per part (:data:`PARTS`) of evaluating ``ids`` with a fresh evaluator under cProfile, and the total."""
    evaluator = CallEvaluator(ds, engine, profile=profile)
    prof = cProfile.Profile()
    prof.runcall(evaluator.evaluate_many, ids)
    stats = pstats.Stats(prof)
    parts = {label: sum(_cumulative(stats, f, n) for f, n in fns) for label, fns in PARTS.items()}
    parts["idle query (hours, bounds, order)"] -= sum(parts[k] for k in list(PARTS)[:3])
    parts["bids and allocation"] -= _cumulative(stats, "core/dispatch/bids.py", "travel_time")
    parts["bids and allocation"] += _cumulative(
        stats, "core/dispatch/mechanisms.py", "lowest_bids", by="evaluation.py"
    )
    total = _cumulative(stats, "core/study/evaluation.py", "evaluate_many")
    parts["bookkeeping (the rest of evaluate_many)"] = total - sum(parts.values())
    parts["total"] = total
    return parts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--condition", default="12M-nC", choices=sorted(CONDITIONS))
    ap.add_argument("--engine", default="blue-light")
    ap.add_argument(
        "--profile-calls", type=int, default=20_000, help="calls profiled for the breakdown (0: none)"
    )
    args = ap.parse_args()
    t0 = time.perf_counter()
    ds = read_dataset(args.data)
    t1 = time.perf_counter()
    engine = open_engine()
    evaluator = CallEvaluator(ds, engine, profile=args.engine)
    t2 = time.perf_counter()
    result = run_experiment(evaluator, CONDITIONS[args.condition], sample=None, engine=args.engine)
    t3 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    n = len(result.calls)
    total = t3 - t0
    print(f"bench_experiment: {args.condition} --all on {ds.meta.label}, engine {args.engine}")
    print(f"  read + validate data     {t1 - t0:7.1f} s")
    print(f"  idle fleet + engine      {t2 - t1:7.1f} s")
    rate = n / (t3 - t2)
    print(
        f"  evaluate {n:,} calls  {t3 - t2:7.1f} s   {rate:,.0f} calls/s (target >= 3,700: "
        f"{'met' if rate >= 3700 else 'MISSED'})"
    )
    print(
        f"  total                    {total:7.1f} s   target <= 120 s: {'met' if total <= 120 else 'MISSED'}"
    )
    print(
        f"  peak memory              {peak:7.0f} MB   target <= 2,500 MB: {'met' if peak <= 2500 else 'MISSED'}"
    )
    print(f"  calls table fingerprint  {calls_fingerprint(result.calls)}")
    if args.profile_calls:
        ids = experiment_calls(ds, CONDITIONS[args.condition], sample=None, seed=0)[: args.profile_calls]
        parts = breakdown(ds, engine, ids, args.engine)
        print(
            f"\n  where the time goes (cProfile, a fresh evaluator, the first {len(ids):,} calls; profiling slows it):"
        )
        for label, seconds in parts.items():
            share = seconds / parts["total"] if parts["total"] else float("nan")
            print(
                f"    {label:44s} {seconds:7.2f} s {share:6.1%}   {seconds / len(ids) * 1e3:6.3f} ms a call"
            )
    print()
    print("  " + result.summary().replace("\n", "\n  "))


if __name__ == "__main__":
    main()
