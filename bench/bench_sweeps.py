"""Sweeps benchmark: ``closed-loop-compare --seeds 4`` in one process, through 1 and through 2 real workers.

    python bench/bench_sweeps.py [--seeds 4] [--cases week] [--configs closest,ssi]

Each run through workers starts its own workers on a private redis-server, so the time includes their start-up
(loading the bundled data and network), as a user's first sweep does. Targets (issue 36): 2 workers at least
1.8x faster than 1, with results identical to the in-process sweep but for the seconds each simulation took.
Also measured: the peak memory of a worker that ran sweep items (from /proc: VmHWM), so that a user can size the
workers of a machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from core.closed_loop.comparison import comparison_items
from core.io import open_engine
from core.simulation.sweep import Result, in_process
from results import write_result
from speed_probe import probe_s
from workers.embedded import private_redis, spawn_workers
from workers.queue import connect
from workers.sweeps import through_workers


def timeless(results: list[Result]) -> list[Result]:
    return [
        {**r, "configs": [{k: v for k, v in c.items() if k != "simulate_s"} for c in r["configs"]]}
        for r in results
    ]


def _peak_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def through(n: int, items: list[dict]) -> tuple[float, list[Result], float]:
    """Seconds from starting ``n`` workers to the last result, the results, and the workers' largest peak (MB)."""
    with private_redis() as url:
        conn = connect(url)
        t0 = time.perf_counter()
        with spawn_workers(url, n) as procs:
            results = through_workers(conn)("closed-loop", items)
            seconds = time.perf_counter() - t0
            peak = max(_peak_mb(p.pid) for p in procs)
    return seconds, results, peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--cases", default="week")
    ap.add_argument("--configs", default="closest,ssi")
    args = ap.parse_args()
    probe = probe_s()
    items = comparison_items(args.cases.split(","), args.configs.split(","), args.seeds)
    print(
        f"bench_sweeps (SYNTHETIC days): {len(items)} items ({args.cases} × {args.seeds} seeds, {args.configs})"
    )
    t0 = time.perf_counter()
    here = in_process(open_engine())("closed-loop", items)
    local_s = time.perf_counter() - t0
    print(f"in one process: {local_s:.1f} s (the engine's loading included)")
    one_s, one, peak1 = through(1, items)
    print(f"through 1 worker: {one_s:.1f} s, start-up included; worker peak {peak1:.0f} MB")
    two_s, two, peak2 = through(2, items)
    print(f"through 2 workers: {two_s:.1f} s, start-up included; worker peak {peak2:.0f} MB")
    same = timeless(one) == timeless(here) == timeless(two)
    speedup = one_s / two_s
    print(f"speed-up 2 vs 1 workers: {speedup:.2f}x (target >= 1.8x); identical results: {same}")
    print(f"speed probe: {probe:.2f} s")
    write_result(
        "sweeps",
        "Sweeps through the workers (closed-loop-compare)",
        [
            {"what": "in one process", "measured": round(local_s, 1), "unit": "s", "n": len(items)},
            {"what": "through 1 worker, start-up included", "measured": round(one_s, 1), "unit": "s"},
            {"what": "through 2 workers, start-up included", "measured": round(two_s, 1), "unit": "s"},
            {
                "what": "speed-up of 2 workers over 1",
                "measured": round(speedup, 2),
                "unit": "x",
                "target": ">= 1.8",
                "met": speedup >= 1.8,
            },
            {"what": "results identical to the in-process sweep", "measured": same, "unit": "", "met": same},
            {"what": "a worker's peak memory while running items", "measured": round(peak2), "unit": "MB"},
        ],
        probe_s=probe,
        data=f"SYNTHETIC: {args.cases} × seeds 1-{args.seeds}, configurations {args.configs}",
    )


if __name__ == "__main__":
    main()
