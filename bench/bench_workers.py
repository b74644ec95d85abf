"""Workers benchmark: real rq workers on a private redis-server; prints what it measured against the targets.

    python bench/bench_workers.py [--data DIR] [--year-data DIR] [--date DAY]

1. A whole day of calls (the demo day's full volume) through 2 warm workers (started, data loaded, the day's
   routes not yet made): submission to last result, in the default chunks (target <= 1 s, issue 16) and with one
   job per call (target <= 20 s).
2. The per-job overhead of RQ + Redis: the same chunks through 1 worker vs the job function called directly.
3. With ``--year-data``: every Category A call of the year through 1 and then 2 workers: calls/s, the speed-up
   (target >= 1.8x) and the total with 2 workers (target <= 300 s, including the workers' start-up).
"""

from __future__ import annotations

import argparse
import time
from datetime import date, timedelta
from pathlib import Path

from core.clock import LONDON_TZ
from core.io import bundled_demo_start, read_dataset
from core.io.dataset import bundled_demo_path
from core.records.categories import CATEGORY_A
from results import write_result
from speed_probe import probe_s
from workers import jobs
from workers.embedded import private_redis, spawn_workers
from workers.queue import chunk_size_for, connect, submit_calls, wait
from workers.results import read_progress


def run_through(
    url: str, fingerprint: str, ids: list[str], chunk: int, label: str, timeout_s: float = 1800
) -> float:
    conn = connect(url)
    conn.flushdb()
    t0 = time.perf_counter()
    run = submit_calls(conn, dataset=fingerprint, incident_ids=ids, label=label, chunk_size=chunk)
    assert wait(conn, run.run_id, timeout_s=timeout_s, poll_s=0.05), read_progress(conn, run.run_id)
    return time.perf_counter() - t0


def warm_up(url: str, fingerprint: str, ids: list[str]) -> None:
    run_through(url, fingerprint, ids[:20], 10, "warm-up")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=bundled_demo_path())
    ap.add_argument("--year-data", type=Path, default=None)
    ap.add_argument(
        "--date", type=date.fromisoformat, default=bundled_demo_start() + timedelta(days=1)
    )  # the bundled demo week's second day (the demo week is chosen by a rule, its dates may change)
    args = ap.parse_args()
    ds = read_dataset(args.data)
    fingerprint = ds.fingerprint()
    local = ds.incidents["call_time"].dt.tz_convert(LONDON_TZ).dt.date
    day = ds.incidents.loc[local == args.date, "incident_id"].tolist()
    print(f"bench_workers: {ds.meta.label}; {args.date}: {len(day):,} calls")
    with private_redis() as url:
        with spawn_workers(url, 2, data_dir=args.data):
            warm_up(url, fingerprint, day)
            chunk = chunk_size_for(len(day))  # the product's default for a run of this size
            chunked = run_through(url, fingerprint, day, chunk, "day-chunks")
            single = run_through(url, fingerprint, day, 1, "day-single")
        print(
            f"1. whole day through 2 warm workers: chunks of {chunk} {chunked:.2f} s (target <= 1 s: "
            f"{'met' if chunked <= 1 else 'MISSED'}), one job per call {single:.1f} s (target <= 20 s: "
            f"{'met' if single <= 20 else 'MISSED'})"
        )
        sample = day[:1000]
        jobs.serve(args.data)
        for k in range(0, len(sample), 50):  # warm this process's caches on exactly these calls
            jobs.evaluate_calls("warm", fingerprint, sample[k : k + 50])
        t0 = time.perf_counter()
        for k in range(0, len(sample), 50):
            jobs.evaluate_calls("direct", fingerprint, sample[k : k + 50])
        direct = time.perf_counter() - t0
        with spawn_workers(url, 1, data_dir=args.data):
            run_through(url, fingerprint, sample, 50, "warm")  # the worker warms on the same calls
            via_rq = run_through(url, fingerprint, sample, 50, "overhead")
        n_jobs = len(sample) // 50
        print(
            f"2. {len(sample)} calls in {n_jobs} jobs, both warm: direct {direct:.2f} s, through RQ + Redis "
            f"{via_rq:.2f} s: overhead {(via_rq - direct) / n_jobs * 1000:.1f} ms per job "
            f"(submission, queueing, polling every 50 ms included)"
        )
    write_result(
        "workers",
        f"{ds.meta.label}, {args.date}: {len(day):,} calls through real rq workers on a private redis-server",
        [
            {
                "what": f"a whole day through 2 warm workers, chunks of {chunk}",
                "measured": chunked,
                "unit": "s",
                "target": "<= 1",
                "met": chunked <= 1,
                "n": 1,
            },
            {
                "what": "the same, one job per call",
                "measured": single,
                "unit": "s",
                "target": "<= 20",
                "met": single <= 20,
                "n": 1,
            },
            {
                "what": "RQ + Redis overhead per job",
                "measured": (via_rq - direct) / n_jobs * 1000,
                "unit": "ms",
                "n": n_jobs,
            },
        ],
        data=ds.meta.label,
        probe_s=probe_s(),
    )
    if args.year_data is None:
        return
    year = read_dataset(args.year_data)
    year_fp = year.fingerprint()
    cat_a = year.incidents.loc[
        year.incidents["category"].isin([c.value for c in CATEGORY_A]), "incident_id"
    ].tolist()
    rates = {}
    with private_redis() as url:
        for n in (1, 2):
            t0 = time.perf_counter()
            with spawn_workers(url, n, data_dir=args.year_data):
                elapsed = run_through(url, year_fp, cat_a, 500, f"year-{n}")
            total = time.perf_counter() - t0
            rates[n] = len(cat_a) / elapsed
            print(
                f"3. {len(cat_a):,} Category A calls through {n} worker(s): {elapsed:.0f} s after submission "
                f"({rates[n]:,.0f} calls/s), {total:.0f} s with start-up"
            )
        print(
            f"   speed-up 1 -> 2 workers: x{rates[2] / rates[1]:.2f}   target >= 1.8: "
            f"{'met' if rates[2] / rates[1] >= 1.8 else 'MISSED'}; total with 2 workers target <= 300 s: "
            f"{'met' if total <= 300 else 'MISSED'}"
        )


if __name__ == "__main__":
    main()
