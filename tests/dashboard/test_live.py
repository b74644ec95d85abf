"""Live mode through the app: the ingest API (Flask's test client, a real Redis, real workers) and the live page's
callbacks called directly."""

from __future__ import annotations

import dataclasses
import gzip
import json
import time
import uuid
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from dash import Dash, Patch, html, no_update
from dash.exceptions import PreventUpdate
from flask.testing import FlaskClient
from rq import Queue
from rq.serializers import JSONSerializer

from core.io.geography import load_geography
from core.live.shadow import LiveCall, parse_call
from core.records.incidents import Dataset
from dashboard import ids
from dashboard.app import create_app
from dashboard.callbacks.live import live_poll, mark_sent, show_live_call
from dashboard.headless import serve_in_thread
from dashboard.layout.live import DEFAULT_VIEW, live_view, supervisor_panel, waiting_calls
from dashboard.services import Services
from tests.cli.runner import run
from tests.conftest import demo_day
from tests.dashboard.conftest import SETTINGS, find, serving, text, triggered, triggered_together
from workers import live
from workers.queue import connect

pytestmark = pytest.mark.usefixtures("workers")


def _services(app: Dash) -> Services:
    found: Services = app.server.extensions["bluelight"]
    return found


@pytest.fixture
def client(app: Dash) -> FlaskClient:
    c = app.server.test_client()
    c.environ_base["HTTP_AUTHORIZATION"] = f"Bearer {SETTINGS.api_token}"
    return c


def a_call(demo: Dataset, k: int, **change: Any) -> dict[str, Any]:
    """A new live call where the demo week's red1 call of row ``k`` was (a fresh id)."""
    row = demo.incidents[demo.incidents["category"] == "red1"].iloc[k]
    body = {
        "incident_id": f"T{uuid.uuid4().hex[:12]}",
        "call_time": row.call_time.isoformat(),
        "lat": float(row.lat),
        "lon": float(row.lon),
        "category": "red1",
    }
    return {**body, **change}


def ready(client: FlaskClient, incident_id: str, timeout_s: float = 60) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        body: dict[str, Any] = client.get(f"/api/v1/calls/{incident_id}").get_json()
        if body["status"] != "pending":
            return body
        assert time.monotonic() < deadline, f"no recommendation for {incident_id}"
        time.sleep(0.02)


def test_a_call_posted_gets_its_recommendation_with_the_bid_breakdown(
    client: FlaskClient, app: Dash, demo: Dataset, served: list[int]
) -> None:
    body = a_call(demo, served[0])
    answer = client.post("/api/v1/calls", json=body)
    assert answer.status_code == 202 and answer.headers["Location"] == f"/api/v1/calls/{body['incident_id']}"
    got = ready(client, body["incident_id"])
    assert got["status"] == "ready" and got["call"]["ccg"]
    rec = got["recommendation"]
    assert rec["mechanism"] == "ssi" and rec["eta_s"] > 0 and rec["distance_m"] > 0
    assert rec["bids"][0]["vehicle_id"] == rec["vehicle_id"]
    assert [b["bid"] for b in rec["bids"]] == sorted(b["bid"] for b in rec["bids"])
    assert set(rec["bids"][0]["factors"]) >= {"travel_time", "coverage_loss", "workload"}
    again = client.post("/api/v1/calls", json=body)
    assert again.status_code == 202 and again.get_json()["new"] is False
    clash = client.post("/api/v1/calls", json={**body, "category": "red2"})
    assert clash.status_code == 409 and clash.get_json()["field"] == "incident_id"
    record = _services(app).live([body["incident_id"]])[body["incident_id"]]
    assert record is not None and record.evaluations == 1 and record.call.category == "red1"


def test_the_fleet_is_what_the_vehicles_reported(
    client: FlaskClient, demo: Dataset, served: list[int]
) -> None:
    body = a_call(demo, served[1])
    first = ready(client, (client.post("/api/v1/calls", json=body).get_json()["incident_id"]))
    nearby = [b["vehicle_id"] for b in first["recommendation"]["bids"]]
    before = (pd.Timestamp(body["call_time"]) - pd.Timedelta(minutes=1)).isoformat()
    where = {"lat": body["lat"], "lon": body["lon"]}
    for v in nearby:
        sent = client.post(
            f"/api/v1/vehicles/{v}/status", json={"time": before, "status": "dispatched", **where}
        )
        assert sent.status_code == 202
    door = next(v for v in demo.vehicles["vehicle_id"] if v not in nearby)
    near = {"time": before, "status": "available", "lat": body["lat"] + 0.0004, "lon": body["lon"]}
    assert client.post(f"/api/v1/vehicles/{door}/status", json=near).status_code == 202
    later = (pd.Timestamp(body["call_time"]) + pd.Timedelta(minutes=1)).isoformat()
    client.post(
        f"/api/v1/vehicles/{door}/status", json={"time": later, "status": "dispatched"}
    )  # after the call
    second = a_call(demo, served[1])
    rec = ready(client, client.post("/api/v1/calls", json=second).get_json()["incident_id"])["recommendation"]
    assert rec["vehicle_id"] == door and [b["vehicle_id"] for b in rec["bids"]] == [door]


@pytest.mark.parametrize(
    ("body", "field", "status"),
    [
        ({"category": "purple"}, "category", 400),
        ({"lat": 53.48, "lon": -2.24}, "lat", 400),  # Manchester: outside London's box, the schema's
        ({"lon": None}, "lon", 400),  # half a place
        ({"lat": 51.30, "lon": 0.30}, "lat", 422),  # inside the box, outside the boroughs (Kent)
        ({"call_time": "1999-01-01T00:00:00Z"}, "call_time", 422),  # a date-time, far from now and the data
        ({"incident_id": None}, "incident_id", 400),
    ],
)
def test_a_bad_call_is_refused_naming_the_field(
    client: FlaskClient, demo: Dataset, body: dict[str, Any], field: str, status: int
) -> None:
    """400 for a body that breaks the schema, 422 for one that keeps to it but cannot be taken (both documented)."""
    payload = {k: v for k, v in a_call(demo, 400, **body).items() if v is not None}
    answer = client.post("/api/v1/calls", json=payload)
    assert answer.status_code == status and answer.get_json()["field"] == field, answer.get_json()
    assert (
        str(status) in client.get("/api/v1/openapi.json").get_json()["paths"]["/calls"]["post"]["responses"]
    )


def test_malformed_json_a_stranger_vehicle_and_a_huge_body_are_refused(client: FlaskClient) -> None:
    bad = client.post("/api/v1/calls", data="{not json", content_type="application/json")
    assert bad.status_code == 400 and bad.get_json()["field"] == "body"
    nan = client.post("/api/v1/calls", data='{"lat": NaN}', content_type="application/json")
    assert nan.status_code == 400 and "NaN" in nan.get_json()["error"]
    who = client.post(
        "/api/v1/vehicles/NOT-OURS/status", json={"time": "2016-01-05T08:00:00Z", "status": "off_duty"}
    )
    assert who.status_code == 422 and who.get_json()["field"] == "vehicle_id"
    wrong = client.get("/api/v1/calls")  # a method the route does not serve: 405 and what it does serve
    assert wrong.status_code == 405 and wrong.headers["Allow"] == "OPTIONS, POST"
    assert client.options("/api/v1/calls").headers["Allow"] == "OPTIONS, POST"
    huge = client.post("/api/v1/calls", data="x" * 1_000_000, content_type="application/json")
    assert huge.status_code == 413
    assert client.get("/api/v1/calls/never-sent").status_code == 404


def test_without_the_token_nothing_is_taken(app: Dash, demo: Dataset) -> None:
    anon = app.server.test_client()
    body = a_call(demo, 400)
    assert anon.post("/api/v1/calls", json=body).status_code == 401
    wrong = anon.post("/api/v1/calls", json=body, headers={"Authorization": "Bearer not-it"})
    assert wrong.status_code == 401 and "token" in wrong.get_json()["error"]
    assert anon.get("/api/v1/health").status_code == 401
    assert _services(app).live([body["incident_id"]])[body["incident_id"]] is None
    spec = anon.get("/api/v1/openapi.json").get_json()
    assert spec["openapi"].startswith("3.1") and "/calls" in spec["paths"]
    assert spec["components"]["schemas"]["Call"]["required"] == ["incident_id", "call_time", "category"]


def test_health_reports_redis_workers_and_the_queue(client: FlaskClient) -> None:
    body = client.get("/api/v1/health").get_json()
    assert body["redis"] == "ok" and body["workers"] >= 2 and body["queue_depth"] >= 0


def test_a_client_over_its_rate_is_refused(redis_url: str, demo: Dataset) -> None:
    strict = create_app(
        SETTINGS.__class__(tile_url=None, api_token="t", api_rate_limit="3/minute"),
        conn=connect(redis_url),
        redis_url=redis_url,
        ds=demo,
    )
    c = strict.server.test_client()
    codes = [c.get("/api/v1/health", headers={"Authorization": "Bearer t"}).status_code for _ in range(5)]
    assert codes[:3] == [200] * 3 and codes[3:] == [429, 429]


def test_the_live_page_lists_new_calls_first_and_redraws_only_what_changed(
    app: Dash, client: FlaskClient, demo: Dataset, served: list[int]
) -> None:
    with serving(app):
        items, state, _, fleet, counts, _ = live_poll(1, state=None)
        assert (
            isinstance(items, list) and "call(s) received" in counts and fleet["type"] == "FeatureCollection"
        )
        body = a_call(demo, served[2])
        client.post("/api/v1/calls", json=body)
        ready(client, body["incident_id"])
        patch, state2, changed2, _, _, _ = live_poll(2, state=state)
        assert isinstance(patch, Patch) and state2["shown"][0] == body["incident_id"]
        ops = patch.to_plotly_json()["operations"]
        assert [o["operation"] for o in ops] == ["Prepend"] and body["incident_id"] in str(ops[0]["params"])
        assert body["incident_id"] in changed2  # its recommendation came in the same poll
        with pytest.raises(PreventUpdate):
            live_poll(3, state=state2)  # nothing new: nothing sent
        with triggered(ids.LIVE_SELECTED, "data", body["incident_id"]):
            detail, table, routes, bidders, viewport, options, chart, style = show_live_call(
                body["incident_id"], []
            )
        assert (
            style == {"display": "block", "height": f"{chart['layout']['height']}px"}
            and len(chart["data"]) >= 1
        )
        assert "travel time" in text(table) and "What the factors mean" in text(table)
        shown = text(detail)
        rec = client.get(f"/api/v1/calls/{body['incident_id']}").get_json()["recommendation"]
        assert "Recommended" in shown and rec["vehicle_id"] in shown and "not marked yet" in shown
        assert (
            bidders["features"]
            and routes
            and viewport["zoom"] >= 10
            and options[0]["value"] == rec["vehicle_id"]
        )
        other = options[-1]["value"]
        said = mark_sent(1, body["incident_id"], other)
        assert f"Recorded: {other} sent" in said and f"the recommendation was {rec['vehicle_id']}" in said
        patch3, state3, changed3, _, _, problems = live_poll(4, state=state2)
        ops = patch3.to_plotly_json()["operations"]
        assert [o["operation"] for o in ops] == ["Assign"] and ops[0]["location"] == [0]
        assert changed3 == [body["incident_id"]] and state3["shown"] == state2["shown"]
        assert problems is no_update  # none refused meanwhile
        client.post("/api/v1/calls", json={**body, "category": "purple"})
        *_, refused = live_poll(5, state=state3)
        assert "Refused by the API" in text(refused) and "400 /api/v1/calls: category" in text(refused)
        with triggered(ids.LIVE_CHANGED, "data", changed3):
            again = show_live_call(body["incident_id"], changed3)
        assert f"{other}, marked" in text(again[0]) and "not the recommended" in text(again[0])
        # a selection the browser merged with a poll's changes of other calls is still shown
        with triggered_together(
            (ids.LIVE_CHANGED, "data", ["X1"]), (ids.LIVE_SELECTED, "data", body["incident_id"])
        ):
            merged = show_live_call(body["incident_id"], ["X1"])
        assert "Recommended" in text(merged[0])
    assert client.get(f"/api/v1/calls/{body['incident_id']}").get_json()["sent"]["vehicle_id"] == other


def test_the_offline_basemap_is_served_compressed_and_cached(app: Dash) -> None:
    c = app.server.test_client()
    packed = c.get("/bluelight/basemap.geojson", headers={"Accept-Encoding": "gzip"})
    plain = c.get("/bluelight/basemap.geojson")
    assert packed.headers["Content-Encoding"] == "gzip" and "max-age" in packed.headers["Cache-Control"]
    assert gzip.decompress(packed.data) == plain.data and len(packed.data) < 2_000_000
    layers = [
        f["properties"].get("road_class", f["properties"]["layer"])
        for f in json.loads(plain.data)["features"]
    ]
    assert layers == ["river", "motorway", "a_road", "b_road"]


def test_bluelight_feed_plays_a_recorded_hour_and_reports_latencies(app: Dash, tmp_path: Path) -> None:
    token = SETTINGS.api_token
    out = tmp_path / "feed.json"
    with serve_in_thread(app) as url:
        code, stdout, stderr = run(
            "feed",
            "--date",
            str(demo_day(2)),
            "--from",
            "9",
            "--hours",
            "0.15",
            "--speed",
            "200",
            "--url",
            url,
            "--token",
            token,
            "--json",
            out,
        )
        refused = run("feed", "--date", str(demo_day(2)), "--token", "wrong", "--url", url, "--hours", "0.05")
    assert code == 0, stdout + stderr
    assert "POST to readable recommendation: p50" in stdout and "feeding" in stderr
    summary = json.loads(out.read_text())
    assert (
        summary["calls"] >= 10 and len(summary["latency_s"]) == summary["calls"] and not summary["unanswered"]
    )
    assert (
        0
        < summary["percentiles_s"]["p50"]
        <= summary["percentiles_s"]["p95"]
        <= summary["percentiles_s"]["max"]
    )
    assert refused[0] == 1 and "401" in refused[2]  # every message refused, each saying why


def test_bluelight_feed_of_a_day_without_calls_says_so() -> None:
    code, _, stderr = run("feed", "--date", "2031-01-01", "--token", "t")
    assert code == 1 and "no calls on 2031-01-01" in stderr


def test_a_call_stored_but_never_submitted_is_submitted_when_asked_for(
    client: FlaskClient, app: Dash, demo: Dataset, served: list[int]
) -> None:
    """The web process died between storing a call and submitting its run: asking for it submits it."""
    body = a_call(demo, served[3])
    call = parse_call(
        body, geography=load_geography(), window=_services(app).live_window, now=pd.Timestamp.now(tz="UTC")
    )
    assert live.store_call(_services(app).conn, call)
    first = client.get(f"/api/v1/calls/{body['incident_id']}").get_json()
    assert first["status"] == "pending"
    assert ready(client, body["incident_id"])["recommendation"] is not None


def test_a_live_job_run_again_after_its_result_was_stored_evaluates_nothing(
    client: FlaskClient, app: Dash, demo: Dataset, served: list[int]
) -> None:
    """rq retries a job whose worker died after storing its result and before saying so: it must not count as a
    second evaluation (the fault test caught one)."""
    s = _services(app)
    body = a_call(demo, served[4])
    run_id = client.post("/api/v1/calls", json=body).get_json()["run_id"]
    ready(client, body["incident_id"])
    again = Queue(s.settings.queue, connection=s.conn, serializer=JSONSerializer).enqueue_call(
        "workers.jobs.live_call",
        kwargs={"run_id": run_id, "dataset": s.fingerprint, "incident_id": body["incident_id"]},
    )
    deadline = time.monotonic() + 60
    while again.get_status(refresh=True) != "finished":
        assert time.monotonic() < deadline and again.get_status() != "failed", again.get_status()
        time.sleep(0.05)
    assert again.return_value() == {"kept": False, "bidders": None, "seconds": 0.0}
    record = s.live([body["incident_id"]])[body["incident_id"]]
    assert record is not None and record.evaluations == 1


def test_a_cad_status_naming_a_call_allocates_it_and_a_dispatchers_mark_stays(
    client: FlaskClient, app: Dash, demo: Dataset
) -> None:
    conn = _services(app).conn
    vehicle, other = (str(v) for v in demo.vehicles["vehicle_id"].iloc[:2])
    by_cad, marked = a_call(demo, 5), a_call(demo, 6)
    for body in (by_cad, marked):
        assert client.post("/api/v1/calls", json=body).status_code == 202
    live.mark_sent(conn, marked["incident_id"], other, pd.Timestamp.now(tz="UTC"))
    for body in (by_cad, marked, {"incident_id": "T-never-received"}):
        status = {"time": by_cad["call_time"], "status": "dispatched", "incident_id": body["incident_id"]}
        assert client.post(f"/api/v1/vehicles/{vehicle}/status", json=status).status_code == 202
    records = _services(app).live([by_cad["incident_id"], marked["incident_id"]], detail=False)
    sent = records[by_cad["incident_id"]].sent
    assert sent is not None and sent["vehicle_id"] == vehicle and sent["by"] == "CAD"
    assert records[marked["incident_id"]].sent["vehicle_id"] == other  # the dispatcher's own mark is kept
    assert records[by_cad["incident_id"]].received_at is not None
    assert (
        conn.hget("bluelight:live:sent", "T-never-received") is None
    )  # a call never received is not made up


def _record(category: str, received_at: float, vehicle: str | None, *, sent: bool = False) -> live.LiveRecord:
    call = LiveCall(
        f"S-{uuid.uuid4().hex[:8]}",
        pd.Timestamp("2016-01-05 12:00", tz="UTC"),
        51.5,
        -0.1,
        category,
        None,
        None,
    )
    return live.LiveRecord(
        call=call,
        ready=True,
        recommendation=None if vehicle is None else {"vehicle_id": vehicle},
        detail=None,
        sent={"vehicle_id": "X", "at": "2016-01-05T12:01:00+00:00"} if sent else None,
        evaluations=1,
        received_at=received_at,
    )


def test_the_supervisor_sees_the_category_a_calls_waiting_longest_first_and_a_vehicle_wanted_twice() -> None:
    now = 10_000.0
    long_wait, short_wait = _record("red2", now - 300, "A1"), _record("red1", now - 30, "A1")
    alone, green, allocated = (
        _record("red1", now - 100, None),
        _record("green2", now - 900, "A2"),
        _record("red1", now - 600, "A3", sent=True),
    )
    panel = supervisor_panel(
        waiting_calls([short_wait, green, long_wait, allocated, alone]),
        reporting=16,
        fleet=73,
        last_age_s=4.0,
        now=now,
    )
    beat, banner, waiting = panel
    assert (
        "Feed: last message" in text(beat)
        and find(beat, html.Span)[0].to_plotly_json()["props"]["data-shown"] == "0:04"
    )
    assert "16 of 73 vehicles have reported" in text(banner)
    lines = waiting.children[1:]
    assert text(waiting.children[0]) == "Category A waiting: 3"
    assert [line.children[1] for line in lines] == [
        f" {r.call.incident_id} · waiting " for r in (long_wait, alone, short_wait)
    ]
    clocks = [line.children[2].to_plotly_json()["props"]["data-shown"] for line in lines]
    assert clocks == ["5:00", "1:40", "0:30"]
    flagged = [("also recommended for 1 other" in text(line)) for line in lines]
    assert flagged == [True, False, True] and "no vehicle free" in text(lines[1])
    quiet = supervisor_panel(
        waiting_calls([allocated, green]), reporting=73, fleet=73, last_age_s=None, now=now
    )
    assert [text(c) for c in quiet] == ["Feed: no message yet", "No Category A call waiting"]  # no banner


def test_the_live_list_filters_by_category_status_and_area_and_sorts() -> None:
    newest_first = [
        _record("green2", 5.0, "A1"),
        _record("red2", 4.0, "A2", sent=True),
        _record("red1", 3.0, None),
        _record("red1", 2.0, "A3"),
    ]
    newest_first[0] = dataclasses.replace(
        newest_first[0], call=dataclasses.replace(newest_first[0].call, ccg="E1")
    )
    ids_of = lambda shown: [newest_first.index(r) for r in shown]  # noqa: E731
    assert ids_of(live_view(newest_first, DEFAULT_VIEW)) == [0, 1, 2, 3]
    assert ids_of(live_view(newest_first, {**DEFAULT_VIEW, "categories": ["red1"]})) == [2, 3]
    assert ids_of(live_view(newest_first, {**DEFAULT_VIEW, "status": "sent"})) == [1]
    assert ids_of(live_view(newest_first, {**DEFAULT_VIEW, "status": "waiting", "sort": "oldest"})) == [
        3,
        2,
        0,
    ]
    assert ids_of(live_view(newest_first, {**DEFAULT_VIEW, "sort": "category"})) == [2, 3, 1, 0]
    assert ids_of(live_view(newest_first, {**DEFAULT_VIEW, "area": "E1"})) == [0]


def test_a_view_of_the_live_list_is_drawn_whole_and_kept_as_calls_arrive(
    app: Dash, client: FlaskClient, demo: Dataset, served: list[int]
) -> None:
    red, green = a_call(demo, served[3]), a_call(demo, served[4], category="green2")
    with serving(app):
        items, state, *_ = live_poll(1, ["green2"], "all", None, "newest", state=None)
        assert state["view"]["categories"] == ["green2"]
        for body in (red, green):
            assert client.post("/api/v1/calls", json=body).status_code == 202
        items, state, *_ = live_poll(2, ["green2"], "all", None, "newest", state=state)
        assert (
            isinstance(items, list) and state["shown"][0] == green["incident_id"]
        )  # drawn whole, not patched
        assert red["incident_id"] not in state["shown"]
        assert all("green2" in text(i) for i in items)
        items, state, *_ = live_poll(3, ["green2"], "all", "no-such-area", "newest", state=state)
        assert "No call of the newest 200 matches this view." in text(items)
        items, state, *_ = live_poll(
            4, None, None, None, None, state=state
        )  # back to every call: a fresh draw
        assert state["view"] == DEFAULT_VIEW and state["shown"][:2] == [
            green["incident_id"],
            red["incident_id"],
        ]
