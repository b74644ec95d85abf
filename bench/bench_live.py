"""Live-mode benchmark: a recorded day fed into the API at 10x, through 2 real workers; prints what it measured.

    python bench/bench_live.py [--data DIR] [--date DAY] [--from 8] [--hours 1] [--speed 10] [--browser]

A private redis-server, 2 ``bluelight worker`` processes and ``bluelight serve`` (the real web process, Flask's
threaded server) are started; ``bluelight.feed.play`` then sends the day's calls and vehicle statuses at ``speed``
times real time and polls each call until its recommendation is readable. Target: p95 <= 1 s from POST to a
readable recommendation at 10x London's load (issue 15). The message rate and the calls' rate are printed, since
"load" is both. With ``--browser`` a headless Chromium keeps ``/live`` open meanwhile and records when each call
shows its recommendation there (target: p95 <= 1.5 s after the POST). Writes ``bench/results/live.json``.
"""

from __future__ import annotations

import argparse
import time
from contextlib import ExitStack
from datetime import date, timedelta
from pathlib import Path

import numpy as np
from rq import Worker
from selenium.webdriver.support.ui import WebDriverWait

from bluelight.feed import play, timeline
from core.io import bundled_demo_start, read_dataset
from core.io.dataset import bundled_demo_path
from dashboard import ids
from dashboard.headless import LIVE_SEEN_JS, LIVE_WATCH_JS, browser
from results import write_result
from speed_probe import probe_s
from workers.embedded import free_port, private_redis, spawn_workers, web_process
from workers.queue import connect

TOKEN = "bench-live-token"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=bundled_demo_path())
    ap.add_argument(
        "--date", type=date.fromisoformat, default=bundled_demo_start() + timedelta(days=1)
    )  # the bundled demo week's second day (the demo week is chosen by a rule, its dates may change)
    ap.add_argument("--from", dest="start_hour", type=float, default=8.0)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--speed", type=float, default=10.0)
    ap.add_argument("--browser", action="store_true", help="also time the live page in headless Chromium")
    args = ap.parse_args()
    ds = read_dataset(args.data)
    messages = timeline(ds, args.date, start_hour=args.start_hour, hours=args.hours)
    calls = sum(m.incident_id is not None for m in messages)
    span = (messages[-1].time - messages[0].time).total_seconds()
    print(
        f"bench_live: {ds.meta.label}; {args.date} from {args.start_hour:g} h for {args.hours:g} h: {calls:,} calls, "
        f"{len(messages) - calls:,} statuses, at x{args.speed:g}: {calls / span * args.speed:.2f} calls/s, "
        f"{len(messages) / span * args.speed:.2f} messages/s offered"
    )
    with private_redis() as url, spawn_workers(url, 2, data_dir=args.data):
        conn, deadline = connect(url), time.monotonic() + 120
        while Worker.count(connection=conn) < 2:
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.2)
        port = free_port()
        env = {"BLUELIGHT_API_TOKEN": TOKEN, "BLUELIGHT_API_RATE_LIMIT": "1000/second"}
        with ExitStack() as stack:
            stack.enter_context(web_process(url, port, data_dir=args.data, env=env))
            page = None
            if args.browser:
                page = stack.enter_context(browser())
                page.get(f"http://127.0.0.1:{port}/live")
                WebDriverWait(page, 120).until(
                    lambda d: "received" in d.find_element("id", ids.LIVE_COUNTS).text
                )
                page.execute_script(LIVE_WATCH_JS)
            report = play(messages, url=f"http://127.0.0.1:{port}", token=TOKEN, speed=args.speed)
            seen: dict[str, float] = {}
            deadline = time.monotonic() + 10  # the page's last poll may still be on its way
            while page is not None and time.monotonic() < deadline and not set(report.posted_at) <= set(seen):
                seen = page.execute_script(LIVE_SEEN_JS)
                time.sleep(0.1)
    p = report.percentiles()
    print(
        f"sent {report.sent:,} messages in {report.wall_s:.1f} s ({report.sent / report.wall_s:.2f}/s); "
        f"worst lag behind schedule {report.lag_s * 1000:.0f} ms; refused {len(report.refused)}; "
        f"unanswered {len(report.unanswered)}; retries {report.retries}"
    )
    print(f"{'POST -> readable recommendation':34s} n = {len(report.latency_s):,}")
    for k, v in p.items():
        print(f"  {k:5s} {v * 1000:8.0f} ms")
    p95 = p.get("p95", float("inf"))
    verdict = "met" if p95 <= 1.0 and args.speed >= 10 else "MISSED"
    print(f"target p95 <= 1000 ms at x10: {verdict} ({p95 * 1000:.0f} ms)")
    rows = [
        {
            "what": f"POST to a readable recommendation at x{args.speed:g}, p95",
            "measured": p95 * 1000,
            "unit": "ms",
            "target": "<= 1000 (at x10)",
            "met": verdict == "met",
            "n": len(report.latency_s),
        }
    ]
    if args.browser:
        shown = np.array([seen[i] / 1000 - t for i, t in report.posted_at.items() if i in seen])
        missing = len(report.posted_at) - len(shown)
        print(f"{'POST -> shown on /live (Chromium)':34s} n = {len(shown):,}, never shown {missing}")
        for name, q in (("p50", 50), ("p95", 95), ("p99", 99), ("max", 100)):
            print(f"  {name:5s} {np.percentile(shown, q) * 1000:8.0f} ms")
        page95 = float(np.percentile(shown, 95)) if len(shown) else float("inf")
        verdict = "met" if page95 <= 1.5 and not missing else "MISSED"
        print(f"target p95 <= 1500 ms on the page: {verdict} ({page95 * 1000:.0f} ms)")
        rows.append(
            {
                "what": "POST to shown on /live in Chromium, p95",
                "measured": page95 * 1000,
                "unit": "ms",
                "target": "<= 1500",
                "met": verdict == "met",
                "n": len(shown),
            }
        )
    write_result(
        "live",
        f"{ds.meta.label}, {args.date} from {args.start_hour:g} h for {args.hours:g} h fed into the live API at "
        f"x{args.speed:g} through 2 real workers",
        rows,
        probe_s=probe_s(),
        data=ds.meta.label,
    )


if __name__ == "__main__":
    main()
