"""One real browser: headless Chromium opens the replay page, starts a day and a closed-loop world, selects a call,
sees both routes, the bid chart and what the closed loop sent, and saves a screenshot
(``$BLUELIGHT_ARTIFACTS/replay.png``, else pytest's temporary folder).

CI installs Chromium and sets ``BLUELIGHT_REQUIRE_BROWSER=1``, so there this test cannot be skipped.
"""

from __future__ import annotations

import json
import os
import time
import urllib.request
import uuid
from pathlib import Path
from typing import Any

import pytest
from dash import Dash

from core.records.incidents import Dataset
from dashboard import ids
from dashboard.headless import (
    LIVE_SEEN_JS,
    LIVE_WATCH_JS,
    browser,
    chromium_paths,
    serve_in_thread,
    set_viewport,
)
from tests.conftest import demo_day
from tests.dashboard.conftest import SETTINGS

pytestmark = pytest.mark.slow  # real processes (run with BLUELIGHT_SLOW=1, as CI does)

if chromium_paths() is None and not os.environ.get("BLUELIGHT_REQUIRE_BROWSER"):
    pytest.skip("Chromium and chromedriver are not installed", allow_module_level=True)


def test_replay_a_day_and_review_a_call(app: Dash, workers: None, tmp_path: Path) -> None:
    from selenium.common.exceptions import StaleElementReferenceException
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    with serve_in_thread(app) as url, browser() as driver:
        wait = WebDriverWait(driver, 300)
        driver.get(url + "/")
        day = wait.until(ec.element_to_be_clickable((By.ID, ids.DATE)))
        day.click()
        day.send_keys(f"{demo_day(1):%-d %b %Y}", Keys.ENTER, Keys.ESCAPE)  # the demo week's Tuesday
        driver.find_element(By.ID, ids.WORLD).click()  # and the closed-loop world, simulated meanwhile
        nearest = "label.dash-dropdown-option:has(input[value='closest'])"
        wait.until(ec.element_to_be_clickable((By.CSS_SELECTOR, nearest))).click()
        wait.until(ec.text_to_be_present_in_element((By.ID, ids.PROGRESS_TEXT), "✓"))  # the day is evaluated

        # a call with a historical vehicle and a winner (both routes drawn), read in one script: the list is
        # redrawn by every poll, so elements found one by one can go stale between two reads
        find_call = (
            "return [...document.querySelectorAll('.call-item')].map(b => [b.dataset.incident, b.innerText])"
            ".find(([, t]) => t.includes('→') && !t.includes('none sent'))?.[0] ?? null;"
        )
        driver.find_element(By.ID, ids.PLAY).click()
        wait.until(lambda d: d.execute_script(find_call))  # calls arrive as the clock runs
        driver.find_element(By.ID, ids.PLAY).click()  # pause: the list stops changing after the next poll
        wait.until(ec.text_to_be_present_in_element((By.ID, ids.PLAY), "Play"))  # and the clock has stopped
        time.sleep(3 * SETTINGS.poll_ms / 1000)
        incident = wait.until(lambda d: d.execute_script(find_call))
        # found and clicked in one script: results still arriving redraw the list between two WebDriver calls
        click_call = (
            f"const b = document.querySelector(\".call-item[data-incident='{incident}']\");"
            " if (!b) return false; b.scrollIntoView({block: 'center'}); b.click(); return true;"
        )
        WebDriverWait(driver, 60, ignored_exceptions=[StaleElementReferenceException]).until(
            lambda d: d.execute_script(click_call)
        )
        wait.until(ec.text_to_be_present_in_element((By.ID, ids.DETAIL), incident))
        wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "path.route-historical"))
        wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "path.route-winner"))
        wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, f"#{ids.BID_CHART} .bars path"))
        assert incident in driver.find_element(By.ID, ids.BID_CHART).text  # the chart's title names the call
        assert "Historical (sent)" in driver.find_element(By.ID, ids.DETAIL).text
        wait.until(ec.text_to_be_present_in_element((By.ID, ids.WORLD_TEXT), "draws the closed-loop world"))
        wait.until(ec.text_to_be_present_in_element((By.ID, ids.DETAIL), "Closed loop (closest, SYNTHETIC)"))
        assert "SYNTHETIC DATA" in driver.find_element(By.TAG_NAME, "header").text
        kpis = driver.find_element(By.ID, ids.KPIS).text  # the day so far, and the whole day with its CI
        assert "So far (to" in kpis and "The whole day" in kpis and "(95% CI" in kpis
        folder = Path(os.environ.get("BLUELIGHT_ARTIFACTS") or tmp_path)
        folder.mkdir(parents=True, exist_ok=True)
        shot = folder / "replay.png"
        assert driver.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
        # a call clicked on the map (a single point, not a cluster, not under another marker) is selected too
        # more calls of the day on the map: "Next call" clicked 150 times, 20 ms apart (clicks the page may merge)
        before = driver.find_element(By.ID, ids.CLOCK_TEXT).text
        driver.execute_async_script(STEPS_JS, ids.STEP, 150)
        # the stack: the clock says how many calls wait for a vehicle, as the record has it at that second
        clock = wait.until(settled(ids.CLOCK_TEXT))
        print(f"150 steps: {before} -> {clock}")
        assert clock_counts(clock)[0] > clock_counts(before)[0], (before, clock)
        waiting = clock_counts(clock)[1]
        assert waiting == expected_waiting(app, clock.split()[0])
        assert driver.find_elements(By.CSS_SELECTOR, f"#{ids.STACK_CHART} .scatterlayer path")
        for _ in range(2):
            driver.find_element(By.CSS_SELECTOR, ".leaflet-control-zoom-out").click()
        time.sleep(1)
        single = (
            "return [...document.querySelectorAll('path.call.ready')].find(p => { const r = p.getBoundingClientRect();"
            " return r.width > 0 && document.elementFromPoint(r.x + r.width / 2, r.y + r.height / 2) === p; });"
        )

        def click_a_single_call(d: Any) -> bool:
            """Find and click one; the layer may be redrawn in between (the steps' updates still arriving)."""
            point = d.execute_script(single)
            if point is None:
                return False
            ActionChains(d).move_to_element(point).click().perform()
            return True

        WebDriverWait(driver, 30, ignored_exceptions=[StaleElementReferenceException]).until(
            click_a_single_call, "no single call on the map"
        )
        wait.until(lambda d: incident not in d.find_element(By.ID, ids.DETAIL).text)
        severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not severe, severe


STEPS_JS = """
const [id, n, done] = arguments, button = document.getElementById(id);
let k = 0;
const next = () => { if (k++ === n) { done(); return; } button.click(); setTimeout(next, 20); };
next();
"""


def settled(element_id: str) -> Any:
    """A wait condition: the element's text once it reads the same twice, half a second apart (the last
    clicks' updates in)."""
    seen: list[str] = []

    def check(driver: Any) -> str | None:
        text: str = driver.find_element("id", element_id).text
        same, seen[:] = seen == [text], [text]
        time.sleep(0.5)
        return text if same else None

    return check


def clock_counts(clock: str) -> tuple[int, int]:
    """The clock line's "N calls" and "W waiting" ("HH:MM:SS · N calls · W waiting")."""
    _, calls, waiting = clock.split("·")
    return int(calls.split()[0].replace(",", "")), int(waiting.split()[0].replace(",", ""))


def expected_waiting(app: Dash, local_clock: str) -> int:
    """Calls of the demo week's Tuesday answered by London time ``local_clock`` that the record had not yet sent a
    vehicle."""
    import pandas as pd

    from core.records.incidents import first_sent

    ds = app.server.extensions["bluelight"].ds
    now = pd.Timestamp(f"{demo_day(1)} {local_clock}", tz="Europe/London")
    calls = ds.calls_on(demo_day(1))
    sent = calls["incident_id"].map(first_sent(ds.responses).set_index("incident_id")["dispatch_time"])
    return int(((calls["call_time"] <= now) & (sent > now)).sum())


CLOCK_JS = """
const NO = window.dash_clientside.no_update;
const call = (fn, triggers, ...args) => {
  window.dash_clientside.callback_context = {triggered: triggers.map(([id, value]) => ({prop_id: id, value}))};
  const out = window.dash_clientside.bluelight[fn](...args);
  return Array.isArray(out) ? out.map(x => x === NO ? "no update" : x) : (out === NO ? "no update" : out);
};
const run = {day: "2016-01-05", start: 1000, end: 90000};
const day = {t: [1100, 1200, 1300]};
const [fresh] = call("clock", [["replay-run.data", run]], 0, 0, 0, 3, run, null, null, day);
const [playing] = call("clock", [["replay-play.n_clicks", 1]], 0, 1, 0, 3, run, null, fresh, day);
return {
  pausedWithATick: call("clock", [["replay-tick.n_intervals", 9], ["replay-play.n_clicks", 2]],
                        9, 2, 0, 3, run, null, playing, day),
  tickWhilePaused: call("clock", [["replay-tick.n_intervals", 9]], 9, 0, 0, 3, run, null, fresh, day),
  twoStepsAtOnce: call("clock", [["replay-step.n_clicks", 2]], 0, 0, 2, 3, run, null, fresh, day),
  pastTheEnd: call("clock", [["replay-step.n_clicks", 9]], 0, 0, 9, 3, run, null, fresh, day),
  jumped: call("clock", [["replay-jump.value", 50000]], 0, 0, 0, 3, run, 50000, fresh, day),
  followed: call("clock", [["replay-jump.value", 960]], 0, 0, 0, 3, run, 960, fresh, day),
  timeline: call("timeline", [["replay-run.data", run]], run),
  shared: call("shareView", [["replay-selected.data", "I1"]], "2016-04-05", "sector:NE", "I1"),
  clickedDuringARedraw: call("selectCall", [['{"index":"A1","type":"replay-call-item"}.n_clicks', null],
                                            ['{"index":"B2","type":"replay-call-item"}.n_clicks', 1]], null),
};
"""


def test_the_replay_clock_loses_no_click_that_the_browser_merges_with_others() -> None:
    """A busy browser calls a callback once for several changes: a pause clicked on a tick is still a pause
    (seen in CI: the clock played on to the day's end), two steps are two, and a list click during a redraw
    selects its call. The timeline moves the clock, and following it does not. The page's own script, run in
    Chromium."""
    script = (Path(__file__).parents[2] / "assets" / "bluelight.js").read_text()
    with browser() as driver:
        driver.get("data:text/html,<html></html>")
        driver.execute_script("window.dash_clientside = {no_update: {}}; " + script)
        got = driver.execute_script(CLOCK_JS)
    paused, label = got["pausedWithATick"]
    assert paused["playing"] is False and label == "▶ Play"
    assert got["tickWhilePaused"] == ["no update", "no update"]
    assert got["twoStepsAtOnce"][0]["t"] == 1200  # the second call of the day, not the first
    assert got["pastTheEnd"][0]["t"] == 1300  # the last call: a step past it stays there
    assert got["clickedDuringARedraw"] == "B2"
    assert got["jumped"][0]["t"] == 50000  # the timeline dragged: the clock goes there
    assert got["followed"] == ["no update", "no update"]  # the timeline following the clock moves nothing
    start, end, marks = got["timeline"]
    assert (start, end) == (1000, 90000) and list(marks)[:2] == ["1000", str(1000 + 6 * 3600)]
    assert got["shared"] == "?date=2016-04-05&area=sector%3ANE&call=I1"  # the view, as a URL to share


def test_the_live_page_shows_each_call_with_its_recommendation(
    app: Dash, workers: None, demo: Dataset, served: list[int], tmp_path: Path
) -> None:
    """Calls posted to the API appear on /live with their recommendation; the latency is printed (the target lives
    in ``bench/bench_live.py --browser``)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    token = SETTINGS.api_token
    red = demo.incidents[demo.incidents["category"] == "red1"].iloc[served[:6]]
    with serve_in_thread(app) as url, browser() as driver:
        set_viewport(driver, 1280, 720)  # the supervisor's screen, as the screenshot shows it
        driver.get(url + "/live")
        WebDriverWait(driver, 120).until(ec.presence_of_element_located((By.ID, ids.LIVE_COUNTS)))
        WebDriverWait(driver, 60).until(lambda d: "received" in d.find_element(By.ID, ids.LIVE_COUNTS).text)
        driver.execute_script(LIVE_WATCH_JS)
        posted: dict[str, float] = {}
        for row in red.itertuples(index=False):
            iid = f"B{uuid.uuid4().hex[:10]}"
            body = {
                "incident_id": iid,
                "call_time": row.call_time.isoformat(),
                "lat": float(row.lat),
                "lon": float(row.lon),
                "category": "red1",
            }
            request = urllib.request.Request(
                url + "/api/v1/calls",
                data=json.dumps(body).encode(),
                method="POST",
                headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"},
            )
            posted[iid] = time.time() * 1000
            assert urllib.request.urlopen(request, timeout=10).status == 202
            time.sleep(0.5)

        def all_shown(d: Any) -> dict[str, float] | bool:
            shown: dict[str, float] = d.execute_script(LIVE_SEEN_JS)
            return shown if set(posted) <= set(shown) else False

        seen = WebDriverWait(driver, 60).until(all_shown)
        # the supervisor's strip: every posted red1 call waits, its clock counting up in the browser
        strip = driver.find_element(By.ID, ids.LIVE_SUPERVISOR)
        WebDriverWait(driver, 30).until(lambda d: all(i in strip.text for i in posted))
        WebDriverWait(driver, 30).until(
            lambda d: d.find_elements(By.CSS_SELECTOR, "path.call.waiting")
        )  # mapped
        clock = f"#{ids.LIVE_SUPERVISOR} .waiting-call .age-clock"
        before = driver.find_element(By.CSS_SELECTOR, clock).get_attribute("data-shown")
        WebDriverWait(driver, 10).until(
            lambda d: d.find_element(By.CSS_SELECTOR, clock).get_attribute("data-shown") != before
        )
        allocated, vehicle = next(iter(posted)), str(demo.vehicles["vehicle_id"].iloc[0])
        status = {"time": red.iloc[0].call_time.isoformat(), "status": "dispatched", "incident_id": allocated}
        request = urllib.request.Request(
            url + f"/api/v1/vehicles/{vehicle}/status",
            data=json.dumps(status).encode(),
            method="POST",
            headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"},
        )
        assert urllib.request.urlopen(request, timeout=10).status == 202
        WebDriverWait(driver, 30).until(  # the CAD sent a vehicle: the call no longer waits
            lambda d: allocated not in d.find_element(By.ID, ids.LIVE_SUPERVISOR).text
        )
        latency = sorted(seen[i] - posted[i] for i in posted)
        print(
            f"live page: call shown with its recommendation {latency[0]:.0f}-{latency[-1]:.0f} ms after its POST"
        )
        first = driver.find_element(By.CSS_SELECTOR, "#live-list button[data-incident]")
        assert first.get_attribute("data-incident") == list(posted)[-1], "newest first"
        assert "cat-a" in first.get_attribute("class")
        first.click()
        WebDriverWait(driver, 30).until(
            ec.text_to_be_present_in_element((By.ID, ids.LIVE_DETAIL), "Recommended")
        )
        WebDriverWait(driver, 30).until(lambda d: d.find_elements(By.CSS_SELECTOR, "path.route-winner"))
        time.sleep(1)  # the map's zoom animation ends before the screenshot
        shot = Path(os.environ.get("BLUELIGHT_ARTIFACTS") or tmp_path) / "live.png"
        shot.parent.mkdir(parents=True, exist_ok=True)
        assert driver.save_screenshot(str(shot)) and shot.stat().st_size > 10_000


def test_a_trainer_signs_in_and_sees_the_class_page(redis_url: str, demo: Dataset) -> None:
    """Off loopback (sign-in on): the browser is sent to the form, signs in, and the app runs on its session."""
    import dataclasses

    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    from dashboard.app import create_app
    from workers import users
    from workers.queue import connect

    conn = connect(redis_url)
    name, password = f"trainer-{uuid.uuid4().hex[:6]}", "a long enough password"
    users.create(conn, name, "trainer", password)
    signed = create_app(dataclasses.replace(SETTINGS, login=True), conn=conn, redis_url=redis_url, ds=demo)
    try:
        with serve_in_thread(signed) as url, browser() as driver:
            wait = WebDriverWait(driver, 60)
            driver.get(url + "/trainer")
            wait.until(ec.presence_of_element_located((By.ID, "password")))
            assert "/login?next=%2Ftrainer" in driver.current_url
            driver.find_element(By.ID, "name").send_keys(name)
            driver.find_element(By.ID, "password").send_keys(password)
            driver.find_element(By.CSS_SELECTOR, "button[type=submit]").click()
            wait.until(
                ec.element_to_be_clickable((By.ID, ids.TRAINER_NEW))
            ).click()  # Dash runs on the session
            wait.until(ec.text_to_be_present_in_element((By.ID, ids.TRAINER_MESSAGE), "created"))
            assert f"{name} (trainer)" in driver.find_element(By.TAG_NAME, "header").text
            driver.find_element(By.LINK_TEXT, "Sign out").click()
            wait.until(ec.presence_of_element_located((By.ID, "password")))
    finally:
        users.remove(conn, name)


def test_an_area_from_the_url_is_outlined_and_the_url_follows_the_choice(app: Dash, tmp_path: Path) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    with serve_in_thread(app) as url, browser() as driver:
        wait = WebDriverWait(driver, 60)
        driver.get(f"{url}/?date={demo_day(1)}&area=haringey")
        wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "path.area-outline"))  # outlined, and zoomed to
        area = wait.until(ec.element_to_be_clickable((By.ID, ids.CCG)))
        assert "Haringey CCG" in area.text
        area.click()
        sector = "label.dash-dropdown-option:has(input[value='sector:NE'])"
        option = wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, sector)))
        driver.execute_script("arguments[0].scrollIntoView({block: 'center'}); arguments[0].click();", option)
        wait.until(lambda d: "area=sector%3ANE" in d.current_url and f"date={demo_day(1)}" in d.current_url)
        wait.until(lambda d: len(d.find_elements(By.CSS_SELECTOR, "path.area-outline")) > 1)
        shot = Path(os.environ.get("BLUELIGHT_ARTIFACTS") or tmp_path) / "replay-area.png"
        shot.parent.mkdir(parents=True, exist_ok=True)
        assert driver.save_screenshot(str(shot))


def test_two_trainees_of_a_class_get_the_same_calls_and_the_trainer_debriefs_them(
    app: Dash, workers: None, tmp_path: Path
) -> None:
    """The trainer sets a class; two trainees (two tabs: a session lives in its tab) answer its first call; the
    trainer's debrief shows both. Screenshots of a question and of the debrief are kept."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    from dashboard.callbacks.trainer import new_class_code
    from tests.dashboard.conftest import serving

    artifacts = Path(os.environ.get("BLUELIGHT_ARTIFACTS") or tmp_path)
    artifacts.mkdir(parents=True, exist_ok=True)
    with serving(app):
        code, _ = new_class_code(1, str(demo_day(3)), "", ["red1", "red2"], 2, 99)
    with serve_in_thread(app) as url, browser() as driver:
        set_viewport(driver, 1280, 720)
        wait = WebDriverWait(driver, 120)
        prompts = {}
        for k, name in enumerate(("Ann", "Ben")):
            if k:
                driver.switch_to.new_window("tab")
                set_viewport(driver, 1280, 720)
            driver.get(url + "/training")
            wait.until(ec.element_to_be_clickable((By.ID, ids.TRAIN_CLASS))).send_keys(code, Keys.TAB)
            driver.find_element(By.ID, ids.TRAIN_NAME).send_keys(name, Keys.TAB)
            driver.find_element(By.ID, ids.TRAIN_START).click()
            wait.until(ec.text_to_be_present_in_element((By.ID, ids.TRAIN_PROMPT), "Call 1 of 2"))
            prompts[name] = driver.find_element(By.ID, ids.TRAIN_PROMPT).text.splitlines()[0]
            if k:
                driver.save_screenshot(str(artifacts / "training-question.png"))
            wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, f"#{ids.TRAIN_CHOICE} input"))
            driver.find_elements(By.CSS_SELECTOR, f"#{ids.TRAIN_CHOICE} input")[k].click()
            driver.find_element(By.ID, ids.TRAIN_DISPATCH).click()
            wait.until(ec.text_to_be_present_in_element((By.ID, ids.TRAIN_REVEAL), "Auction"))
            wait.until(ec.text_to_be_present_in_element((By.ID, ids.TRAIN_SHARED), f"as {name}"))
        assert prompts["Ann"] == prompts["Ben"]  # the same call first, for both
        driver.switch_to.new_window("tab")
        set_viewport(driver, 1280, 720)
        driver.get(f"{url}/trainer?code={code}")
        debrief = wait.until(ec.presence_of_element_located((By.ID, ids.TRAINER_DEBRIEF)))
        wait.until(lambda d: "Ann" in debrief.text and "Ben" in debrief.text and "Call 1:" in debrief.text)
        assert driver.save_screenshot(str(artifacts / "trainer-debrief.png"))


LAYOUT_JS = """
const doc = document.documentElement, map = document.querySelector('.map');
const clipped = [...document.querySelectorAll('.controls, .review, .experiments, .header')]
  .filter(el => el.scrollWidth > el.clientWidth + 1).map(c => {
    const r = c.getBoundingClientRect();  // what sticks out, outside any box of its own that hides or scrolls it
    const out = [...c.querySelectorAll('*')].filter(el => {
      if (el.getBoundingClientRect().right <= r.right + 1) return false;
      for (let a = el.parentElement; a && a !== c; a = a.parentElement) {
        if (getComputedStyle(a).overflowX !== 'visible') return false;
      }
      return true;
    }).slice(0, 3).map(el => el.tagName + '.' + (typeof el.className === 'string' ? el.className : 'svg'));
    const wide = [...c.querySelectorAll('*')].filter(el => el.scrollWidth > c.clientWidth + 1)
      .slice(-3).map(el => el.tagName + '.' + (typeof el.className === 'string' ? el.className : 'svg') + '#' + el.id);
    return c.className + ': ' + out.join(', ') + ' | wide: ' + wide.join(', ');
  });
return {scroll: doc.scrollWidth, inner: window.innerWidth, map: map ? map.getBoundingClientRect().width : null,
        clipped: clipped};
"""


@pytest.mark.parametrize("size", [(1280, 720), (1920, 1080)])
def test_every_page_fits_the_screen_with_no_sideways_scroll_and_the_map_at_least_half(
    app: Dash, workers: None, size: tuple[int, int], tmp_path: Path
) -> None:
    """At 1280x720 and 1920x1080: no page scrolls sideways, no panel clips its content, a map keeps at least half
    the width; a screenshot of each page is kept (``<page>-<width>.png``). The replay with a call selected."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    width, height = size
    artifacts = Path(os.environ.get("BLUELIGHT_ARTIFACTS") or tmp_path)
    artifacts.mkdir(parents=True, exist_ok=True)
    pages = {
        "replay": f"/?date={demo_day(1)}",
        "experiments": "/experiments",
        "training": "/training",
        "live": "/live",
        "trainer": "/trainer",
    }
    with serve_in_thread(app) as url, browser() as driver:
        set_viewport(driver, width, height)
        wait = WebDriverWait(driver, 120)
        for name, path in pages.items():
            driver.get(url + path)
            wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, f"#{ids.PAGE} > *"))
            if name == "replay":
                WebDriverWait(driver, 300).until(
                    ec.text_to_be_present_in_element((By.ID, ids.PROGRESS_TEXT), "✓")
                )
                driver.find_element(By.ID, ids.STEP).click()
                item = wait.until(ec.element_to_be_clickable((By.CSS_SELECTOR, ".call-item")))
                item.click()
                wait.until(ec.text_to_be_present_in_element((By.ID, ids.DETAIL), "Historical"))
            time.sleep(1.0)  # the layout settles (maps, charts)
            got = driver.execute_script(LAYOUT_JS)
            driver.save_screenshot(str(artifacts / f"{name}-{width}.png"))
            assert got["scroll"] <= got["inner"], (name, got)
            assert not got["clipped"], (name, got)
            if got["map"] is not None:
                assert got["map"] >= 0.5 * got["inner"] - 1, (name, got)
