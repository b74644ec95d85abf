"""The replay's closed-loop world, simulated by real workers, drawn and reviewed by its callbacks called directly."""

from __future__ import annotations

from datetime import date

import dash_leaflet as dl
import pandas as pd
from dash import Dash, no_update

from core.clock import LONDON_TZ
from dashboard.callbacks.replay import day_so_far, show_call, start_day
from dashboard.callbacks.world import READY, SIMULATING, choose_world, poll_world
from dashboard.layout.replay import WORLDS, world_options
from dashboard.services import Services
from tests.conftest import demo_day
from tests.dashboard.conftest import finish, serving, text

DAY, AREA, CONFIG = str(demo_day(3)), "camden", "closest"


def test_the_closed_loop_world_replays_beside_the_record(app: Dash, workers: None) -> None:
    s: Services = app.server.extensions["bluelight"]
    with serving(app):
        world_run, ready, said = choose_world(CONFIG)
        assert ready is None and said == SIMULATING.format(config=CONFIG)
        assert choose_world(CONFIG)[0] == world_run  # the same choice is the same run
        run, *_ = start_day(DAY, AREA, None)
    finish(app, world_run["run_id"])
    finish(app, run["run_id"])
    finish(app, run["study_run_id"])  # (its results arriving would redraw the KPIs)
    with serving(app):
        ready, said = poll_world(1, world_run, None)
        assert ready == world_run["run_id"] and said == READY.format(config=CONFIG)
        assert poll_world(2, world_run, ready) == (no_update, no_update)  # said once
        world = s.world(ready)
        assert world is not None
        # the fleet at the clock is the world's: its busy vehicles are those on its own jobs then
        t = pd.Timestamp(f"{DAY} 18:00", tz=LONDON_TZ).tz_convert("UTC")
        at = {"t": t.timestamp()}
        kpis, _, fleet, drawn = day_so_far(1, run, at, None, None, ready)
        r = world.data.responses
        running = set(r.loc[(r["dispatch_time"] <= t) & (r["clear_time"] > t), "vehicle_id"])
        busy = {f["properties"]["id"] for f in fleet["features"] if f["properties"]["status"] == "busy"}
        assert busy == running
        record_fleet = day_so_far(1, run, at, None, None, None)[2]
        assert record_fleet != fleet  # not the record's fleet
        assert day_so_far(2, run, at, None, drawn, ready) == (no_update,) * 4
        # the KPIs set the world beside the record on the calls the clock has passed
        passed = s.calls(date.fromisoformat(DAY), AREA, None)
        passed = passed[passed["call_time"] <= t]
        rec, closed = world.kpis(passed)["Category A"]
        shown = text(kpis)
        assert f"Closed loop ({CONFIG})" in shown and "SYNTHETIC" in shown
        assert (
            f"{rec.mean_s:,.0f} s" in shown
            and f"{closed.mean_s:,.0f} s" in shown
            and f"(n {rec.n:,})" in shown
        )
        # a call's review says which vehicle the world sent, and puts it on the map
        sent = r[r["incident_id"].isin(passed["incident_id"])].sort_values("dispatch_time")
        chosen = str(sent["incident_id"].iloc[-1])
        review, routes, *_ = show_call(chosen, "1", ready, run)
        words = text(review)
        assert f"Closed loop ({CONFIG}, SYNTHETIC)" in words
        first = world.jobs_of(chosen).iloc[0]
        assert str(first["vehicle_id"]) in words and "Historical (sent)" in words  # beside the record
        (marker,) = [m for m in routes if isinstance(m, dl.CircleMarker) and m.color == "#ff7f0e"]
        assert marker.center == [float(first["dispatch_lat"]), float(first["dispatch_lon"])]
        # back to the record: its own fleet and no closed-loop card
        assert choose_world("") == (None, None, "")
        assert "Closed loop" not in text(show_call(chosen, "1", None, run)[0])


def test_bad_world_choices_are_a_message_and_queue_nothing(app: Dash) -> None:
    with serving(app):
        for bad in ("psi", {"config": "ssi"}, "ssi/60s+nowhere"):
            assert choose_world(bad)[:2] == (None, None)
            assert "not one of the closed-loop worlds" in choose_world(bad)[2]
        for malformed in ({"run_id": 7}, "r1", None):
            assert poll_world(1, malformed, None) == (no_update, no_update)
        assert poll_world(1, {"run_id": "rnotthere", "config": "ssi"}, None) == (no_update, no_update)
    offered = world_options(synthetic=False)
    assert [o["value"] for o in offered] == ["", *WORLDS] and all(o["disabled"] for o in offered[1:])
    assert not any(o.get("disabled") for o in world_options(synthetic=True))
