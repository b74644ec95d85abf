"""CLI start-up benchmark: how long ``bluelight --help`` takes, a fresh interpreter each time (target < 0.5 s).

    python bench/bench_cli.py [--runs 10]

Prints each run and the median, and writes ``bench/results/cli.json`` for the docs' performance page.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time

from results import write_result

TARGET_S = 0.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=10)
    args = parser.parse_args()
    exe = shutil.which("bluelight") or ""
    command = [exe, "--help"] if exe else [sys.executable, "-m", "bluelight", "--help"]
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    median = statistics.median(times)
    print("bluelight --help:", ", ".join(f"{t:.3f}" for t in times), "s")
    print(f"median {median:.3f} s (target < {TARGET_S} s): {'met' if median < TARGET_S else 'MISSED'}")
    write_result(
        "cli",
        "bluelight --help, a fresh interpreter each run",
        [
            {
                "what": "bluelight --help (median)",
                "measured": median,
                "unit": "s",
                "target": f"< {TARGET_S}",
                "met": median < TARGET_S,
                "n": args.runs,
            }
        ],
    )


if __name__ == "__main__":
    main()
