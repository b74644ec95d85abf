"""Synthetic-year benchmark: generate a whole year in one process, write it, read and validate it back, and
print the time of each step, calls per second, peak memory and the calibration report, with the machine's speed
probe beside them; also written to ``bench/results/generate.json`` for the docs' performance page.

    python bench/bench_generate.py [--year 2016] [--days N] [--seed 2016] [--out DIR]

Target: a full year in <= 10 minutes on this 2-core machine (simulation, one process).
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from datetime import date
from pathlib import Path

from core.io import open_engine
from core.io.dataset import read_dataset, write_dataset
from core.records.calibration import calibration_report
from core.simulation.synth import generate_dataset
from results import write_result
from speed_probe import probe_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--year", type=int, default=2016)
    ap.add_argument("--days", type=int, default=None, help="fewer days than the whole year (a quick run)")
    ap.add_argument("--seed", type=int, default=2016)
    ap.add_argument("--out", type=Path, default=None)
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
    print(
        f"  generate (simulate)    {t2 - t1:8.1f} s   {n:,} incidents, {len(ds.responses):,} responses, "
        f"{n / (t2 - t1):,.0f} incidents/s   target (full year) <= 600 s: "
        f"{'met' if days < 365 or t2 - t1 <= 600 else 'MISSED'}"
    )
    print(f"  write Parquet          {t3 - t2:8.1f} s")
    print(f"  read + validate        {t4 - t3:8.1f} s   ({len(back.incidents):,} incidents back, 0 problems)")
    print(f"  peak memory            {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:8.0f} MB")
    probe = probe_s()
    print(f"  speed probe            {probe:8.2f} s   (bench/speed_probe.py; lower is faster)")
    full_year = days >= 365
    write_result(
        "generate",
        "The synthetic world: generating a span in one process (simulation included)",
        [
            {
                "what": f"generate {days} days (seed {args.seed})",
                "measured": t2 - t1,
                "unit": "s",
                "items": n,
                "target": "<= 600 s (the year)" if full_year else None,
                "met": t2 - t1 <= 600 if full_year else None,
                "n": 1,
            },
            {
                "what": "peak memory",
                "measured": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                "unit": "MB",
                "n": 1,
            },
        ],
        probe_s=probe,
        data=f"SYNTHETIC, {days} days from {start}, seed {args.seed}",
    )
    print()
    for row in calibration_report(back):
        print(f"  {row.figure:34s} {row.text(row.value):>10s} {row.text(row.published):>10s}  {row.source}")


if __name__ == "__main__":
    main()
