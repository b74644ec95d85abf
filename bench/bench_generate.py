"""Synthetic-year benchmark: generate a whole year in one process, write it, read and validate it back, and
print the time of each step, calls per second, peak memory and the calibration report, with the machine's speed
probe beside them; also written to ``bench/results/generate.json`` for the docs' performance page.

    python bench/bench_generate.py [--year 2016] [--days N] [--seed 2016] [--out DIR] [--profile-days 3]

Targets: a full year in <= 10 minutes on this 2-core machine (simulation, one process; issue 34), and <= 150 s with
peak memory <= 2.5 GB (issue 36). The breakdown profiles (cProfile) ``--profile-days`` days from 7 March generated
again after the timed run, and says where their time goes; profiling slows them, so its shares, not its seconds,
are the figure.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import resource
import tempfile
import time
from datetime import date
from pathlib import Path

from core.io import open_engine
from core.io.dataset import read_dataset, write_dataset
from core.records.calibration import calibration_report
from core.routing.engine import RoutingEngine
from core.simulation.synth import generate_dataset
from results import write_result
from speed_probe import probe_s

OWN_PYTHON = "the simulation's own Python (events, stack, dispatch)"
"""The profile's part that routing, snapping and distances made free would leave: what bounds the year's time."""


def _tottime(stats: pstats.Stats, match: str) -> float:
    """Own seconds of every function whose name contains ``match`` (the routing engine's compiled queries)."""
    raw = stats.stats  # type: ignore[attr-defined]
    return sum(v[2] for (_, _, n), v in raw.items() if match in n)


def _cumulative(stats: pstats.Stats, file: str, name: str) -> float:
    raw = stats.stats  # type: ignore[attr-defined]
    return sum(v[3] for (f, _, n), v in raw.items() if f.endswith(file) and n == name)


def breakdown(engine: RoutingEngine, days: int) -> dict[str, float]:
    """Seconds per part of generating ``days`` days under cProfile (parts do not overlap; the last is the rest)."""
    prof = cProfile.Profile()
    prof.runcall(generate_dataset, engine, start=date(2016, 3, 7), days=days, seed=2016)
    stats = pstats.Stats(prof)
    total = _cumulative(stats, "core/simulation/synth/generate.py", "generate_dataset")
    simulation = _cumulative(stats, "core/simulation/events.py", "run")
    parts = {
        "routing queries (the compiled CCH engine)": _tottime(stats, "CCHManyToOne")
        + _tottime(stats, "CCHOneToMany"),
        "snapping positions to the road": _cumulative(stats, "core/routing/network.py", "_nearest_each"),
        "straight-line distances (haversine)": _cumulative(stats, "core/coords.py", "haversine_m"),
    }
    parts[OWN_PYTHON] = simulation - sum(parts.values())
    parts["calls, fleet and record tables (before and after)"] = total - simulation
    parts["total"] = total
    return parts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--year", type=int, default=2016)
    ap.add_argument("--days", type=int, default=None, help="fewer days than the whole year (a quick run)")
    ap.add_argument("--seed", type=int, default=2016)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--profile-days", type=int, default=3, help="days profiled for the breakdown (0: none)")
    args = ap.parse_args()
    start = date(args.year, 1, 1)
    days = args.days or (date(args.year + 1, 1, 1) - start).days
    out = args.out or Path(tempfile.mkdtemp(prefix="bluelight-year-"))

    t0 = time.perf_counter()
    engine = open_engine()
    t1 = time.perf_counter()
    ds = generate_dataset(engine, start=start, days=days, seed=args.seed)
    t2 = time.perf_counter()
    write_dataset(ds, out)
    t3 = time.perf_counter()
    back = read_dataset(out)
    t4 = time.perf_counter()
    n = len(ds.incidents)
    print(f"bench_generate: {days} days from {start}, seed {args.seed}, written to {out}")
    print(f"  engine load            {t1 - t0:8.1f} s")
    full_year = days >= 365
    verdict = ("met" if t2 - t1 <= 150 else "MISSED") if full_year else "not judged (not a whole year)"
    print(
        f"  generate (simulate)    {t2 - t1:8.1f} s   {n:,} incidents, {len(ds.responses):,} responses, "
        f"{n / (t2 - t1):,.0f} incidents/s   target (full year) <= 150 s: {verdict}"
    )
    print(f"  write Parquet          {t3 - t2:8.1f} s")
    print(f"  read + validate        {t4 - t3:8.1f} s   ({len(back.incidents):,} incidents back, 0 problems)")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"  peak memory            {peak:8.0f} MB")
    probe = probe_s()
    print(f"  speed probe            {probe:8.2f} s   (bench/speed_probe.py; lower is faster)")
    parts = breakdown(engine, args.profile_days) if args.profile_days else {}
    if parts:
        print(
            f"\n  where the time goes (cProfile, {args.profile_days} days from 2016-03-07; profiling slows it):"
        )
        for label, seconds in parts.items():
            print(f"    {label:54s} {seconds:7.2f} s {seconds / parts['total']:6.1%}")
        own = parts[OWN_PYTHON] / parts["total"] * (t2 - t1)
        against = (
            f" ({'within' if own <= 150 else 'more than'} the year's 150 s by itself)" if full_year else ""
        )
        print(
            f"  the simulation's own Python alone, at that share of this run's {t2 - t1:.0f} s: {own:.0f} s{against}"
        )
    write_result(
        "generate",
        "The synthetic world: generating a span in one process (simulation included)",
        [
            {
                "what": f"generate {days} days (seed {args.seed})",
                "measured": t2 - t1,
                "unit": "s",
                "items": n,
                "target": "<= 150 s (the year; issue 36)" if full_year else None,
                "met": t2 - t1 <= 150 if full_year else None,
                "n": 1,
            },
            {
                "what": "peak memory",
                "measured": peak,
                "unit": "MB",
                "target": "<= 2,500 MB",
                "met": peak <= 2500,
                "n": 1,
            },
            *(
                {
                    "what": f"profile: {label}",
                    "measured": seconds / parts["total"] * 100,
                    "unit": "% of the time",
                }
                for label, seconds in parts.items()
                if label != "total"
            ),
        ],
        probe_s=probe,
        data=f"SYNTHETIC, {days} days from {start}, seed {args.seed}",
    )
    print()
    for row in calibration_report(back):
        print(f"  {row.figure:34s} {row.text(row.value):>10s} {row.text(row.published):>10s}  {row.source}")


if __name__ == "__main__":
    main()
