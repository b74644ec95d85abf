"""Load with a real load tool: Locust (``bench/locustfile.py``) against the Procfile's web process and 2 workers.

    python bench/bench_load.py [--runs 10:10,100:5] [--users 10:12,100:60]

Each run is ``SPEED:MINUTES``: the demo week's second day from 08:00 played at SPEED times real time (10x London is
about 0.4 calls/s and 2 messages/s). A private redis-server, two ``bluelight worker`` processes and the Procfile's
``web:`` line (gunicorn) are started afresh for each run. Reported: p50/p95/p99 from the POST of a call to its
recommendation being readable, the failures, and the calls stored against those posted. Targets (issue 37): at
10x, p95 <= 1 s, no failure, nothing lost; at 100x, where it saturates. Writes ``bench/results/load.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

from rq import Worker

from results import write_result
from speed_probe import probe_s
from workers.embedded import free_port, private_redis, spawn_workers
from workers.queue import connect

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "bench-load-token"


def _web_line() -> str:
    for line in (ROOT / "Procfile").read_text().splitlines():
        if line.startswith("web:"):
            return line.removeprefix("web:").strip()
    raise SystemExit("Procfile: no web: line")


def one_run(speed: float, minutes: float, users: int) -> dict[str, Any]:
    """A fresh Redis, 2 workers and the web process; Locust for ``minutes``; its summary."""
    with private_redis() as url, spawn_workers(url, 2):
        conn, deadline = connect(url), time.monotonic() + 120
        while Worker.count(connection=conn) < 2:
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.2)
        port = free_port()
        env = {
            **os.environ,
            "PORT": str(port),
            "REDIS_URL": url,
            "BLUELIGHT_API_TOKEN": TOKEN,
            "BLUELIGHT_API_RATE_LIMIT": "100000/second",
        }
        web = subprocess.Popen(["bash", "-c", "exec " + _web_line()], env=env, cwd=ROOT)
        try:
            host = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 120
            while True:
                try:
                    urllib.request.urlopen(f"{host}/api/v1/openapi.json", timeout=2).read()
                    break
                except OSError:
                    assert time.monotonic() < deadline and web.poll() is None, (
                        "the web process did not answer"
                    )
                    time.sleep(0.5)
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(tmp) / "load.json"
                cmd = [
                    sys.executable,
                    "-m",
                    "locust",
                    "-f",
                    str(ROOT / "bench" / "locustfile.py"),
                    "--headless",
                    "-u",
                    str(users),
                    "-r",
                    str(users),
                    "-t",
                    f"{int(minutes * 60)}s",
                    "--host",
                    host,
                    "--only-summary",
                    "--stop-timeout",
                    "70",
                ]
                run_env = {**env, "BLUELIGHT_LOAD_SPEED": str(speed), "BLUELIGHT_LOAD_OUT": str(out)}
                subprocess.run(cmd, env=run_env, cwd=ROOT, check=False)
                summary: dict[str, Any] = json.loads(out.read_text())
        finally:
            web.terminate()
            web.wait(timeout=30)
    return {**summary, "users": users, "minutes": minutes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="10:10,100:5", help="SPEED:MINUTES, comma-separated")
    ap.add_argument("--users", default="10:12,100:60", help="SPEED:USERS (Locust users, each a connection)")
    args = ap.parse_args()
    users = {float(k): int(v) for k, v in (x.split(":") for x in args.users.split(","))}
    rows: list[dict[str, Any]] = []
    for spec in args.runs.split(","):
        speed, minutes = (float(x) for x in spec.split(":"))
        r = one_run(speed, minutes, users.get(speed, 20))
        lost = r["calls_posted"] - r["calls_stored"]
        print(
            f"x{speed:g} for {minutes:g} min, {r['users']} users: {r['calls_posted']:,} calls posted, "
            f"{r['calls_stored']:,} stored, {r['messages_offered']:,} messages, {r['failures']} failures of "
            f"{r['requests']:,} requests; recommendation p50 {r['p50_s']} s, p95 {r['p95_s']} s, p99 {r['p99_s']} s"
        )
        target = speed == 10
        rows += [
            {
                "what": f"x{speed:g}: POST to a readable recommendation, p95",
                "measured": r["p95_s"],
                "unit": "s",
                "n": r["recommendations"],
                **(
                    {"target": "<= 1 s", "met": r["p95_s"] is not None and r["p95_s"] <= 1.0}
                    if target
                    else {}
                ),
            },
            {"what": f"x{speed:g}: p50 / p99", "measured": f"{r['p50_s']} / {r['p99_s']}", "unit": "s"},
            {
                "what": f"x{speed:g}: failed requests",
                "measured": r["failures"],
                "unit": f"of {r['requests']:,}",
                **({"target": "0", "met": r["failures"] == 0} if target else {}),
            },
            {
                "what": f"x{speed:g}: calls lost (posted, not stored)",
                "measured": lost,
                "unit": f"of {r['calls_posted']:,}",
                **({"target": "0", "met": lost == 0} if target else {}),
            },
            {
                "what": f"x{speed:g}: messages sent in {minutes:g} min",
                "measured": r["messages_offered"],
                "unit": "messages",
            },
        ]
    write_result(
        "load",
        "Load (Locust): the demo week's feed at 10x and 100x London's rate, gunicorn and 2 workers",
        rows,
        probe_s=probe_s(),
        data="SYNTHETIC demo week, its second day from 08:00",
    )


if __name__ == "__main__":
    main()
