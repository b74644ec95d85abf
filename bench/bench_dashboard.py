"""Dashboard benchmark in a real browser (headless Chromium): prints what it measured against the targets.

    python bench/bench_dashboard.py [--date DAY] [--loads 5] [--selections 40] [--play-s 20]

A full synthetic day of all London, evaluated by 2 real workers first (so every call's result is computed):

1. Interactive: from navigation start to the replay page showing the day (its calls loaded, progress complete,
   KPIs drawn), over fresh page loads (target <= 2 s).
2. Selecting a call: from the click on a call in the list to its review, both routes and its bid chart drawn,
   measured in the page with a MutationObserver (target p95 <= 150 ms).
3. Playing at 600x: the page's main-thread long tasks, frame rate, timer lag and clock rate over ``--play-s``
   seconds, and selections while it plays (responsive: p95 selection still <= 150 ms, no frame gap over 1 s).
"""

from __future__ import annotations

import argparse
import statistics
import time
from datetime import date, timedelta
from typing import Any

import numpy as np

from core.io import bundled_demo_path, bundled_demo_start, read_dataset
from dashboard import ids
from dashboard.app import create_app
from dashboard.headless import browser, serve_in_thread
from dashboard.settings import DashboardSettings
from results import write_result
from speed_probe import probe_s
from workers.embedded import private_redis, spawn_workers
from workers.queue import connect, wait

READY_JS = """
const p = document.getElementById(arguments[0]), c = document.getElementById(arguments[1]);
const k = document.querySelector('.kpi-table');
return (p && p.textContent.includes('✓') && c && c.textContent.includes(' calls') && k) ? performance.now() : null;
"""

SELECT_JS = """
const iid = arguments[0], done = arguments[arguments.length - 1];
const button = [...document.querySelectorAll('.call-item')].find(b => b.dataset.incident === iid);
if (!button) { done([-2, -2]); return; }
const ok = () => {
  const detail = document.getElementById('replay-detail'), title = document.querySelector('#replay-bid-chart .gtitle');
  return detail && detail.textContent.includes(iid) && title && title.textContent.includes(iid)
    && document.querySelector('path.route-winner');
};
if (!window.__blFetch) {  // time each callback's answer, to split the total into server and browser
  window.__blFetch = window.fetch; window.__blAnswers = [];
  window.fetch = (...a) => window.__blFetch(...a).then(r => { window.__blAnswers.push(performance.now()); return r; });
}
const t0 = performance.now();
window.__blAnswers.length = 0;
const obs = new MutationObserver(() => { if (ok()) { obs.disconnect();
  const answered = window.__blAnswers.length ? Math.max(...window.__blAnswers) - t0 : -1;
  done([performance.now() - t0, answered]); } });
obs.observe(document.body, {subtree: true, childList: true, characterData: true, attributes: true});
button.click();
setTimeout(() => { obs.disconnect(); done([-1, -1]); }, 10000);
"""

WATCH_JS = """
window.__bl = {long: [], frames: 0, maxGap: 0, lag: 0, last: performance.now()};
new PerformanceObserver(l => l.getEntries().forEach(e => window.__bl.long.push(e.duration)))
  .observe({type: 'longtask', buffered: false});
(function frame(t) { const w = window.__bl; w.frames++; w.maxGap = Math.max(w.maxGap, t - w.last); w.last = t;
  requestAnimationFrame(frame); })(performance.now());
let expected = performance.now() + 100;
setInterval(() => { const now = performance.now(); window.__bl.lag = Math.max(window.__bl.lag, now - expected);
  expected = now + 100; }, 100);
"""


def selectable(driver: Any) -> list[str]:
    """Calls in the list whose result has a winner (their review has two routes), read in one go."""
    return list(
        driver.execute_script(
            "return [...document.querySelectorAll('.call-item')].filter(b => b.textContent.includes('→'))"
            ".map(b => b.dataset.incident)"
        )
    )


def select_times(driver: Any, n: int, poll_s: float) -> tuple[list[float], list[float]]:
    """Click ``n`` different calls (advancing the day between batches): ms to each review, ms to the answer."""
    from selenium.webdriver.common.by import By

    out: list[float] = []
    answered: list[float] = []
    seen: set[str] = set()
    while len(out) < n:
        for iid in [i for i in selectable(driver) if i not in seen]:
            ms, answer_ms = driver.execute_async_script(SELECT_JS, iid)
            if ms >= 0:
                out.append(ms)
                answered.append(answer_ms)
                seen.add(iid)
            if len(out) >= n:
                break
        for _ in range(15):  # the next calls of the day
            driver.find_element(By.ID, ids.STEP).click()
        time.sleep(2.5 * poll_s)
    return out, answered


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--date", type=date.fromisoformat, default=bundled_demo_start() + timedelta(days=1)
    )  # the bundled demo week's second day (the demo week is chosen by a rule, its dates may change)
    ap.add_argument("--loads", type=int, default=5)
    ap.add_argument("--selections", type=int, default=40)
    ap.add_argument("--play-s", type=float, default=20.0)
    args = ap.parse_args()
    from selenium.webdriver.common.by import By

    ds = read_dataset(bundled_demo_path())
    settings = DashboardSettings(tile_url=None)
    poll_s = settings.poll_ms / 1000
    with private_redis() as url, spawn_workers(url, 2):
        conn = connect(url)
        app = create_app(settings, conn=conn, redis_url=url, ds=ds)
        services = app.server.extensions["bluelight"]
        started = time.perf_counter()
        run, _study, calls = services.submit_day(args.date, None, None)
        assert wait(conn, run.run_id, timeout_s=600, poll_s=0.1)
        print(
            f"bench_dashboard: {ds.meta.label}; {args.date}: {len(calls):,} calls, all London; evaluated with "
            f"details by 2 workers in {time.perf_counter() - started:.1f} s (incl. worker start-up)"
        )
        with serve_in_thread(app) as base, browser() as driver:
            page = f"{base}/?date={args.date}"
            driver.get(page)  # warm the server (first import of the idle fleet's routes)
            while driver.execute_script(READY_JS, ids.PROGRESS_TEXT, ids.CLOCK_TEXT) is None:
                time.sleep(0.05)
            loads = []
            for _ in range(args.loads):
                driver.get("about:blank")
                driver.get(page)
                while (ms := driver.execute_script(READY_JS, ids.PROGRESS_TEXT, ids.CLOCK_TEXT)) is None:
                    time.sleep(0.01)
                loads.append(ms / 1000)
            print(
                f"1. interactive after navigation: median {statistics.median(loads):.2f} s, worst {max(loads):.2f} s "
                f"over {len(loads)} loads (target <= 2 s): {'PASS' if max(loads) <= 2 else 'FAIL'}"
            )

            for _ in range(40):
                driver.find_element(By.ID, ids.STEP).click()
            time.sleep(2.5 * poll_s)
            times, answers = select_times(driver, args.selections, poll_s)
            paused = np.array(times)
            p95 = float(np.percentile(paused, 95))
            print(
                f"2. select a call -> routes and bids: median {np.median(paused):.0f} ms, p95 {p95:.0f} ms, "
                f"max {paused.max():.0f} ms over {len(paused)} calls (target p95 <= 150 ms): "
                f"{'PASS' if p95 <= 150 else 'FAIL'}; the server's answers arrived after a median "
                f"{np.median(answers):.0f} ms, the rest is drawing"
            )

            driver.execute_script(WATCH_JS)
            text0 = driver.find_element(By.ID, ids.CLOCK_TEXT).text
            driver.find_element(By.ID, ids.PLAY).click()  # 600x is the default speed
            t0 = time.perf_counter()
            playing: list[float] = []
            while time.perf_counter() - t0 < args.play_s:
                iids = selectable(driver)
                if iids:
                    ms, _ = driver.execute_async_script(SELECT_JS, iids[0])
                    if ms >= 0:
                        playing.append(ms)
                time.sleep(0.5)
            wall = time.perf_counter() - t0
            driver.find_element(By.ID, ids.PLAY).click()
            stats = driver.execute_script("return window.__bl")
            text1 = driver.find_element(By.ID, ids.CLOCK_TEXT).text
            h0, h1 = (_seconds(t.split(" ")[0]) for t in (text0, text1))
            rate = (h1 - h0) / wall
            play = np.array(playing) if playing else np.array([float("nan")])
            longest = max(stats["long"], default=0.0)
            ok = stats["maxGap"] < 1000 and float(np.nanpercentile(play, 95)) <= 150
            print(
                f"3. playing at 600x for {wall:.0f} s: clock advanced {rate:.0f} sim-s per s "
                f"({text0} -> {text1}); {stats['frames'] / wall:.0f} frames/s, longest frame gap "
                f"{stats['maxGap']:.0f} ms, timer lag max "
                f"{stats['lag']:.0f} ms, {len(stats['long'])} long tasks (longest {longest:.0f} ms); selections "
                f"while playing: median {np.nanmedian(play):.0f} ms, p95 {np.nanpercentile(play, 95):.0f} ms over "
                f"{len(playing)}: {'PASS' if ok else 'FAIL'}"
            )
    play_p95 = float(np.nanpercentile(play, 95))
    write_result(
        "dashboard",
        f"The replay page in headless Chromium: {ds.meta.label}, {args.date}, {len(calls):,} calls, all London",
        [
            {
                "what": "interactive after navigation, worst",
                "measured": max(loads),
                "unit": "s",
                "target": "<= 2",
                "met": max(loads) <= 2,
                "n": len(loads),
            },
            {
                "what": "select a call -> routes and bids, p95",
                "measured": p95,
                "unit": "ms",
                "target": "<= 150",
                "met": p95 <= 150,
                "n": len(paused),
            },
            {
                "what": "selecting while playing at 600x, p95",
                "measured": play_p95,
                "unit": "ms",
                "target": "<= 150",
                "met": play_p95 <= 150,
                "n": len(playing),
            },
            {
                "what": "playing at 600x: longest frame gap",
                "measured": float(stats["maxGap"]),
                "unit": "ms",
                "n": 1,
            },
        ],
        data=ds.meta.label,
        probe_s=probe_s(),
    )


def _seconds(hms: str) -> int:
    h, m, s = (int(x) for x in hms.split(":"))
    return 3600 * h + 60 * m + s


if __name__ == "__main__":
    main()
