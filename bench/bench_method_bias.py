"""The method's own bias: the negative control over a day and the sensitivity sweep over a week (SYNTHETIC).

    python bench/bench_method_bias.py [--start 2016-01-04] [--seed 2016] [--skip-sweep]

Targets (issue 11), on this 2-core machine: the negative control for a day in <= 3 min with a bias CI narrower than
+-30 s; the sensitivity sweep over a week in <= 15 min.
"""

from __future__ import annotations

import argparse
import time
from datetime import date

from core.io import open_engine
from core.study.negative_control import run_negative_control
from core.study.sensitivity import run_sensitivity, settings


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--start", type=date.fromisoformat, default=date(2016, 1, 4))
    ap.add_argument("--seed", type=int, default=2016)
    ap.add_argument("--skip-sweep", action="store_true", help="only the negative control")
    args = ap.parse_args()
    engine = open_engine()

    t0 = time.perf_counter()
    control = run_negative_control(engine, start=args.start, days=1, seed=args.seed)
    took = time.perf_counter() - t0
    f = control.figures()
    low, high = f["method_bias_ci95_s"]
    half = (high - low) / 2
    print(f"bench_method_bias: negative control, {args.start} + 1 day, seed {args.seed} (SYNTHETIC)")
    print(f"  compared calls       {f['n_with_bidders']:,} of {f['calls']:,}")
    print(
        f"  method bias          {f['method_bias_s']:.1f} s, 95% CI {low:.1f} to {high:.1f} (+-{half:.1f} s): "
        f"target narrower than +-30 s: {'met' if half < 30 else 'MISSED'}"
    )
    print(f"  estimation bias      {f['estimation_bias_s']:.1f} s (oracle timing of the winner)")
    print(f"  time                 {took:.1f} s: target <= 180 s: {'met' if took <= 180 else 'MISSED'}")
    if args.skip_sweep:
        return
    sweep = settings()
    t0 = time.perf_counter()
    table = run_sensitivity(engine, start=args.start, days=7, seed=args.seed, sweep=sweep)
    took = time.perf_counter() - t0
    print(f"bench_method_bias: sensitivity, {len(sweep)} settings over {args.start} + 7 days")
    print(f"  time                 {took:.1f} s: target <= 900 s: {'met' if took <= 900 else 'MISSED'}")
    for row in table.to_dict(orient="records"):
        print(
            f"  {row['assumption']:24s} {row['value']:60s} gain {row['gain_s']:6.1f} s "
            f"({row['gain_ci95_low_s']:.1f} to {row['gain_ci95_high_s']:.1f})"
        )


if __name__ == "__main__":
    main()
