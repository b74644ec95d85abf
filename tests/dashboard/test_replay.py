"""Replay page callbacks, called as plain functions against a real Redis and real workers."""

from __future__ import annotations

import dash_leaflet as dl
import pandas as pd
import pytest
from dash import Dash, dcc, html, no_update
from redis import Redis

from core.io.geography import ccg_outlines
from core.records.incidents import Dataset, epoch_ns
from core.study.calls import auction_kpis, category_a_gains
from dashboard import ids
from dashboard.app import create_app
from dashboard.callbacks.pages import display_page
from dashboard.callbacks.replay import (
    LIST_LENGTH,
    day_so_far,
    poll_progress,
    show_call,
    start_day,
)
from dashboard.layout.map import BASEMAP_URL, CCG_URL, LEGENDS
from dashboard.services import Services
from tests.conftest import demo_day
from tests.dashboard.conftest import SETTINGS, find, finish, serving, text
from workers.embedded import free_port, private_redis
from workers.queue import connect, wait

DAY, AREA = str(demo_day(1)), "haringey"


def test_the_frame_names_the_data_and_credits_its_sources(app: Dash) -> None:
    shown = text(app.layout)
    assert "SYNTHETIC DATA" in shown and "OpenStreetMap contributors" in shown and "Crown copyright" in shown
    with serving(app):
        assert len(find(display_page("/", ""), dl.Map)) == 1
        assert "Experiments" in text(display_page("/experiments", ""))
        assert find(display_page("/training", ""), dl.Map)
        assert "no page /nope" in text(display_page("/nope", ""))
        (picker,) = find(display_page("/", f"?date={DAY}"), dcc.DatePickerSingle)
        assert (
            picker.date == DAY
            and picker.min_date_allowed == str(demo_day(0))
            and picker.max_date_allowed == str(demo_day(6))
        )
        assert (
            find(display_page("/", "?date=2019-01-01"), dcc.DatePickerSingle)[0].date is None
        )  # not in the data


def test_no_tiles_when_switched_off_and_the_ccgs_served_locally(app: Dash) -> None:
    with serving(app):
        page = display_page("/", "")
        assert not find(page, dl.TileLayer)
        served = {g.url: g for g in find(page, dl.GeoJSON) if getattr(g, "url", None)}
        assert set(served) == {CCG_URL, BASEMAP_URL}  # CCGs, and the roads and the Thames under them
        outlines = served[CCG_URL]
    answer = app.server.test_client().get(outlines.url)  # the map still has London without tiles
    assert answer.status_code == 200 and "max-age" in answer.headers["Cache-Control"]
    assert len(answer.get_json()["features"]) == len(ccg_outlines()["features"]) == 32


@pytest.fixture(scope="module")
def day_run(app: Dash, workers: None) -> dict:  # type: ignore[type-arg]
    with serving(app):
        run, day_calls, message, stack = start_day(DAY, AREA, None)
    assert message == ""
    finish(app, run["run_id"])
    finish(app, run["study_run_id"])
    return {"run": run, "day_calls": day_calls, "stack": stack}


def test_a_day_starts_pending_and_becomes_ready(app: Dash, day_run: dict) -> None:  # type: ignore[type-arg]
    s: Services = app.server.extensions["bluelight"]
    calls = s.ds.calls_on(demo_day(1), ccgs=[AREA])
    run, day = day_run["run"], day_run["day_calls"]
    assert run["total"] == len(calls) > 50 and day["id"] == calls["incident_id"].tolist()
    assert len(day["lat"]) == len(day["lon"]) == len(day["cat"]) == len(day["t"]) == len(calls)
    times = day["t"]
    assert (
        times == sorted(times) and run["start"] <= times[0] and times[-1] < run["end"] == run["start"] + 86400
    )
    with serving(app):
        value, maximum, progress, ready, message = poll_progress(1, run, None, None)
        assert (value, maximum, message) == (str(len(calls)), str(len(calls)), "")
        assert progress == f"{len(calls)} of {len(calls)} calls evaluated ✓"
        assert ready == [1] * len(calls)
        assert poll_progress(2, run, ready, progress) == (no_update,) * 5  # nothing new: nothing sent


def test_the_stack_is_the_calls_waiting_for_a_vehicle_by_the_record(app: Dash, day_run: dict) -> None:  # type: ignore[type-arg]
    s: Services = app.server.extensions["bluelight"]
    day, stack = day_run["day_calls"], day_run["stack"]
    calls = s.ds.calls_on(demo_day(1), ccgs=[AREA]).set_index("incident_id")
    first = s.ds.responses.groupby("incident_id")["dispatch_time"].min()
    for k in (0, len(day["id"]) // 2, len(day["id"]) - 1):
        sent = first.get(day["id"][k])
        assert day["sent"][k] == (None if sent is None else int(sent.timestamp()))
    assert all(s is None or s >= t for s, t in zip(day["sent"], day["t"], strict=True))
    # the sparkline counts, every five minutes, the calls answered by then and not yet sent a vehicle
    line, reap = stack["data"]
    at = pd.DatetimeIndex(line["x"]).tz_localize("Europe/London").tz_convert("UTC")
    # beside it, the REAP level the record declared (its escalation table) at each of those times
    assert s.ds.escalation is not None and reap["yaxis"] == "y2"
    declared = s.ds.escalation.sort_values("start_time")
    for j in (0, len(at) // 3, len(at) - 1):
        before = declared[declared["start_time"] <= at[j]]
        assert reap["y"][j] == (int(before["level"].iloc[-1]) if len(before) else 1)
    k = len(at) // 2
    answered = calls["call_time"] <= at[k]
    sent_by = first.reindex(calls.index) <= at[k]
    assert list(line["y"])[k] == int((answered & ~sent_by & first.reindex(calls.index).notna()).sum())
    assert max(line["y"]) > 0 and "SYNTHETIC" in stack["layout"]["title"]["text"]


def test_kpis_list_and_fleet_follow_the_clock(app: Dash, day_run: dict) -> None:  # type: ignore[type-arg]
    run = day_run["run"]
    s: Services = app.server.extensions["bluelight"]
    with serving(app):
        kpis, listing, fleet, drawn = day_so_far(1, run, {"t": run["end"]}, None, None, None)
        assert (
            day_so_far(2, run, {"t": run["end"]}, None, drawn, None) == (no_update,) * 4
        )  # unchanged: nothing sent
        assert (
            day_so_far(2, run, {"t": run["end"]}, "I1", drawn, None)[2] is no_update
        )  # the fleet has not moved
        results = s.results(run["run_id"])
        expected = auction_kpis(results)
        assert f"{expected.historical.mean_s:,.0f} s" in text(
            kpis
        ) and f"{expected.auction.mean_s:,.0f} s" in text(kpis)
        assert f"{expected.calls:,} calls evaluated" in text(kpis)
        # the corrected estimator's figures; the study's method beside them, its gain only, labelled
        assert "compared (corrected estimator)" in text(kpis) and "The study's method" in text(kpis)
        relation = s.engine_error("blue-light")
        real = relation.expected(category_a_gains(results)).mean()
        assert f"expected real gain {real:,.0f} s" in text(kpis)
        study = auction_kpis(s.results(run["study_run_id"]))
        gain = f"a gain of {study.historical.mean_s - study.auction.mean_s:,.0f} s ("
        assert gain in text(kpis) and f"over {study.with_bidder:,} calls with a bidder" in text(kpis)
        # one share within 8 minutes a panel (so far, the whole day): the corrected estimator's, not the study's
        assert text(kpis).count("within 8 min") == 2 and "So far (to " in text(kpis)
        whole = text(kpis).split("The whole day")[1]
        assert f"{len(results):,} of {len(results):,} calls evaluated" in whole
        gains = category_a_gains(results)
        assert "sooner (95% CI " in whole and f"n {len(gains):,})" in whole
        assert "no negative control for a single day" in whole
        items = find(listing, html.Button)
        assert len(items) == LIST_LENGTH
        listed = [b.id["index"] for b in items]
        assert listed == results.sort_values("call_time")["incident_id"].tolist()[::-1][:LIST_LENGTH]
        statuses = {f["properties"]["status"] for f in fleet["features"]}
        assert statuses == {"busy", "idle"}
        noon = run["start"] + 12 * 3600
        kpis, listing, _, _ = day_so_far(3, run, {"t": noon}, None, drawn, None)
        shown = [b.id["index"] for b in find(listing, html.Button)]
        before_noon = results[epoch_ns(results["call_time"]) // 10**9 <= noon]
        assert shown[0] == before_noon.sort_values("call_time")["incident_id"].iloc[-1]
        assert f"{len(before_noon):,} calls evaluated" in text(kpis).split("The whole day")[0]
        assert f"{len(results):,} of {len(results):,} calls evaluated" in text(kpis)  # the whole day, still
        kpis, *_ = day_so_far(4, run, {"t": run["start"]}, None, drawn, None)
        assert "No evaluated call before the clock yet" in text(kpis)  # not "0 calls evaluated"


def test_a_selected_call_side_by_side_with_routes_and_bids(app: Dash, day_run: dict) -> None:  # type: ignore[type-arg]
    run = day_run["run"]
    s: Services = app.server.extensions["bluelight"]
    results = s.results(run["run_id"])
    sent = results["historical_vehicle"].notna()
    chosen = results[(results["n_bidders"] >= 2) & results["different"] & sent]["incident_id"].iloc[0]
    with serving(app):
        review, routes, bidders, figure, style, table, viewport = show_call(chosen, "1", None, run)
    detail = s.detail(run["run_id"], chosen)
    assert detail is not None
    shown = text(review)
    assert detail["historical"]["vehicle_id"] in shown and detail["winner"]["vehicle_id"] in shown
    assert "different vehicle" in shown
    w = detail["winner"]
    assert (
        w["travel_p10_s"] < w["travel_s"] < w["travel_p90_s"]
    )  # how sure the engine is (the profile's spread)
    assert "8 in 10 drives take" in shown and f"{w['p_within_target']:.0%}" in shown
    held = pd.Timestamp(detail["auction_time"]).tz_convert("Europe/London")
    assert detail["estimator"] == "corrected" and f"held when it was sent ({held:%H:%M:%S})" in shown
    assert detail["auction_time"] == detail["historical"]["dispatch_time"]  # the first arrival's dispatch
    lines = {r.id: r for r in routes if isinstance(r, dl.Polyline)}
    assert set(lines) == {ids.HISTORICAL_ROUTE, ids.WINNER_ROUTE}
    assert lines[ids.WINNER_ROUTE].positions == detail["winner"]["route"]
    assert len(bidders["features"]) == len(detail["bidders"])
    assert [f["properties"]["status"] for f in bidders["features"]].count("winner") == 1
    counted = [k for k, w in enumerate(detail["weights"]) if w != 0]
    assert 0 < len(counted) < len(detail["factors"])  # the study's weights: travel time alone counts
    assert len(figure["data"]) == len(counted) and chosen in figure["layout"]["title"]["text"]
    not_counted = figure["layout"]["annotations"][0]["text"]
    assert not_counted.startswith("not counted (weight 0):<br>") and "coverage loss" in not_counted
    assert [sum(x) for x in zip(*(t["x"] for t in figure["data"]), strict=True)] == pytest.approx(
        [b["bid"] for b in detail["bidders"]], abs=0.5
    )  # the stacked bars add up to the bids
    assert [t["customdata"] for t in figure["data"]] == [
        [b["values"][k] for b in detail["bidders"]] for k in counted
    ]  # each bar's hover shows the factor's own value beside its contribution
    k = detail["factors"].index("coverage_loss")
    coverage = [
        b["values"][k]
        for iid in results["incident_id"].iloc[:150]
        if (d := s.detail(run["run_id"], iid)) is not None
        for b in d["bidders"]
    ]
    assert any(
        v is not None and v > 0 for v in coverage
    )  # live coverage in the breakdown, whatever its weight
    assert style == {"display": "block", "height": f"{figure['layout']['height']}px"}
    lines = table.children[
        0
    ].children.splitlines()  # header, rule, weights, then one row per bidder, the winner first in bold
    assert len(lines) == 3 + len(detail["bidders"]) and lines[3].startswith(
        f"| **{detail['winner']['vehicle_id']}**"
    )
    lats = [p[0] for p in detail["winner"]["route"] + detail["historical"]["route"]]
    half_height = 650 / 2 * 360 / (256 * 2 ** viewport["zoom"]) * 0.6  # degrees of latitude shown, roughly
    assert 10 <= viewport["zoom"] <= 15
    assert all(abs(la - viewport["center"][0]) < half_height for la in lats)  # both routes fit the view


def test_a_call_no_vehicle_was_sent_to_says_so(app: Dash, day_run: dict) -> None:  # type: ignore[type-arg]
    """A call closed without a vehicle (hear and treat, a welfare callback) is not "a different vehicle"."""
    run = day_run["run"]
    s: Services = app.server.extensions["bluelight"]
    results = s.results(run["run_id"])
    unsent = results[(results["n_bidders"] >= 1) & results["historical_vehicle"].isna()]["incident_id"]
    assert len(unsent) > 0
    with serving(app):
        review, *_ = show_call(unsent.iloc[0], "1", None, run)
    shown = text(review)
    assert "No vehicle was sent" in shown and "hear and treat" in shown and "different vehicle" not in shown


def test_a_call_not_yet_evaluated_is_pending(app: Dash) -> None:
    with serving(app):
        review, routes, *_ = show_call("I20160105-00001", "0", None, {"run_id": "rnotthere"})
    assert "pending" in review and routes == []


def test_an_area_without_calls_says_so(app: Dash) -> None:
    with serving(app):
        run, calls, message, _ = start_day(DAY, AREA, ["C1"])  # ARP categories: none in 2016 data
    assert run is None and calls is None and message.startswith(f"no calls on {DAY} in haringey")


def test_no_worker_running_says_how_to_start_one(demo) -> None:  # type: ignore[no-untyped-def]
    with private_redis() as url:
        lonely = create_app(SETTINGS, conn=connect(url), redis_url=url, ds=demo)
        with serving(lonely):
            run, day, message, _ = start_day(DAY, AREA, None)
            assert f"bluelight worker --url {url}" in message
            _, _, progress, ready, again = poll_progress(1, run, None, None)
            assert ready == [0] * len(day["id"]) and progress.startswith("0 of")  # pending, never missing
            assert f"bluelight worker --url {url}" in again


def test_unreachable_redis_is_a_message_not_a_traceback(demo) -> None:  # type: ignore[no-untyped-def]
    url = f"redis://127.0.0.1:{free_port()}/0"
    down = create_app(SETTINGS, conn=Redis.from_url(url, socket_connect_timeout=0.5), redis_url=url, ds=demo)
    with serving(down):
        run, _, message, _ = start_day(DAY, AREA, None)
        assert run is None and f"Redis at {url} cannot be reached" in message
        assert "cannot be reached" in show_call("I1", "0", None, {"run_id": "r1"})[0]


def test_a_failed_job_shows_its_reason(demo, redis_url: str, workers: None) -> None:  # type: ignore[no-untyped-def]
    wrong = create_app(SETTINGS, conn=connect(redis_url), redis_url=redis_url, ds=demo)
    services: Services = wrong.server.extensions["bluelight"]
    services.fingerprint = "0123456789abcdef"  # a data set no worker serves
    with serving(wrong):
        run, _, _, _ = start_day(DAY, AREA, None)
        assert not wait(services.conn, run["run_id"], timeout_s=3, poll_s=0.1)
        message = poll_progress(1, run, None, None)[4]
    assert "A job failed" in message and "the job asks for 0123456789abcdef" in message


def test_a_malformed_day_or_a_misspelt_ccg_is_a_message(app: Dash) -> None:
    with serving(app):
        assert start_day("not-a-day", AREA, None) == (
            None,
            None,
            "'not-a-day' is not a date such as 2016-01-05",
            no_update,
        )
        run, _, message, _ = start_day(DAY, "atlantis", None)
    assert run is None and "CCG 'atlantis' is not in this data set" in message and "haringey" in message


def test_a_malformed_selection_is_a_message_not_a_redis_error(app: Dash) -> None:
    with serving(app):
        text, routes, *_ = show_call({"incident_id": "I1"}, None, None, {"run_id": "r1"})  # type: ignore[arg-type]
    assert text == "{'incident_id': 'I1'} is not a call of this replay." and routes == []


def test_a_malformed_replay_or_clock_from_the_browser_is_no_http_500(app: Dash) -> None:
    with serving(app):
        assert (
            poll_progress(1, {"run_id": 5}, None, None)[-1]
            == "The page's replay is malformed: choose the day again."
        )
        empty = {"type": "FeatureCollection", "features": []}
        assert day_so_far(1, ["junk"], None, None, None, None) == ("", "", empty, None)


def test_malformed_filters_from_the_page_are_a_message(app: Dash) -> None:
    with serving(app):
        run, _, message, _ = start_day(DAY, {"x": 1}, None)  # type: ignore[arg-type]
        assert run is None and "malformed" in message
        run, _, message, _ = start_day(DAY, AREA, [{"x": 1}])  # type: ignore[list-item]
    assert run is None and "malformed" in message


def test_every_map_has_its_legend_and_every_word_its_explanation(app: Dash, demo: Dataset) -> None:
    from core.dispatch.bids import FACTORS
    from dashboard.glossary import TERMS

    with serving(app):
        for path, page in (("/", "replay"), ("/live", "live"), ("/training", "training")):
            legends = [d for d in find(display_page(path, ""), html.Details) if d.className == "map-legend"]
            assert len(legends) == 1, path
            shown = text(legends[0])
            assert "LAS ambulance station" in shown and all(label in shown for *_, label in LEGENDS[page])
    words = {*demo.incidents["category"].astype(str).unique(), *FACTORS, "AEU", "FRU", "bid", "weight"}
    assert words <= set(TERMS), words - set(TERMS)


def test_the_area_comes_from_the_url_and_is_outlined_and_zoomed_to(app: Dash) -> None:
    from dashboard.callbacks.replay import show_area

    with serving(app):
        page = display_page("/", f"?date={demo_day(1)}&area=haringey")
        assert next(d for d in find(page, dcc.Dropdown) if d.id == ids.CCG).value == "haringey"
        stores = {
            c.id: getattr(c, "data", None)
            for c in find(display_page("/", f"?date={demo_day(1)}&call=I1-2"), dcc.Store)
        }
        assert stores[ids.SELECTED] == "I1-2"  # the selected call from the URL
        assert {c.id: getattr(c, "data", None) for c in find(display_page("/", "?call=<b>"), dcc.Store)}[
            ids.SELECTED
        ] is None
        unknown = display_page("/", "?area=atlantis")
        assert next(d for d in find(unknown, dcc.Dropdown) if d.id == ids.CCG).value == ""
    outline, view = show_area("haringey")
    assert [f["properties"]["name"] for f in outline["features"]] == ["Haringey"]
    assert view["zoom"] >= 11 and 51.55 < view["center"][0] < 51.62 and -0.18 < view["center"][1] < -0.04
    sector, wide = show_area("sector:NE")
    assert len(sector["features"]) > 1 and wide["zoom"] < view["zoom"]
    london, whole = show_area("")
    assert london["features"] == [] and whole["zoom"] == 10
