"""Components that present evaluated calls: the side-by-side review, the bid table, the KPIs and the call list."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import dash_leaflet as dl
import pandas as pd
from dash import dcc, html

from core.clock import LONDON_TZ
from core.closed_loop.replay_world import ClosedLoopWorld
from core.io.geography import load_geography
from core.records.categories import CATEGORY_A
from core.records.kpis import ResponseSummary
from core.study.call_detail import CallDetail, Journey, vehicle_of
from core.study.calls import AuctionKPIs, auction_kpis, category_a_gains
from core.study.stats import bootstrap_mean_ci
from dashboard import ids
from dashboard.figures import AUCTION_COLOUR, CLOSED_LOOP_COLOUR, HISTORICAL_COLOUR
from dashboard.glossary import explain
from workers.live import LiveRecord

__all__ = [
    "bid_chart",
    "bid_table",
    "call_list",
    "day_summary",
    "detail_viewport",
    "fitting_viewport",
    "kpi_panel",
    "live_cards",
    "live_item",
    "review_cards",
    "route_lines",
    "seconds",
    "shown_chart",
    "world_card",
    "world_kpi_panel",
    "world_marker",
]

DECIDED = {
    "policy": "its one-call auction",
    "epoch": "a decision epoch (the waiting calls together)",
    "stack": "the stack (the next waiting call)",
    "diversion": "a diversion (a nearer call on its way)",
}
"""How the closed loop's dispatches read (:data:`core.simulation.model.DECIDED_BY`)."""


def seconds(value: float | None) -> str:
    """``412 s (6:52)``, or ``–`` for a missing or unreachable time."""
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:,.0f} s ({int(value // 60)}:{int(value % 60):02d})"


def _km(metres: float | None) -> str:
    return "–" if metres is None else f"{metres / 1000:.1f} km"


def _md(text: object) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace("\\", "\\\\").replace("|", "\\|").replace("*", "\\*").replace("_", "\\_")


def _table(head: list[str], rows: list[list[str]]) -> str:
    """A Markdown table, which one ``dcc.Markdown`` draws: not a component per cell.

    The Dash renderer's work on every update grows with the number of components on the page.
    """
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _card(
    title: str, journey: Journey | None, css: str, extra: list[tuple[str, str]], *, none: str = "none"
) -> html.Div:
    if journey is None:
        return html.Div([html.H4(title), html.P(none)], className=f"card {css}")
    rows = [
        ("Vehicle", f"{journey['vehicle_id']} ({journey['vehicle_type']})"),
        ("Travel time", seconds(journey["travel_s"])),
        *_how_sure(journey),
        ("Distance", _km(journey["distance_m"])),
        ("Came from", journey["origin"]),
        *extra,
    ]
    return html.Div(
        [html.H4(title), dcc.Markdown(_table(["", ""], [[f"**{k}**", _md(v)] for k, v in rows]))],
        className=f"card {css}",
        title=explain(str(journey["vehicle_type"])),  # what an AEU or an FRU is
    )


def _how_sure(journey: Journey) -> list[tuple[str, str]]:
    """The drive's 10-90% interval and its chance of meeting the target, when the profile carries a spread."""
    low, high = journey.get("travel_p10_s"), journey.get("travel_p90_s")
    if low is None or high is None:
        return []
    rows = [("8 in 10 drives take", f"{seconds(low)} to {seconds(high)}")]
    chance = journey.get("p_within_target")
    if chance is not None:
        rows.append(("Chance within the target", f"{chance:.0%}"))
    return rows


def estimator_note(detail: CallDetail) -> str:
    """How this call was judged: the corrected estimator (its historical side and auction moment), or the study's."""
    if detail.get("estimator") != "corrected":
        return "The study's method: the vehicle flagged first, the auction at the call time."
    held = pd.Timestamp(detail.get("auction_time") or detail["call_time"]).tz_convert(LONDON_TZ)
    return (
        f"Corrected estimator: the historical vehicle is the first to arrive of those sent first; the auction is "
        f"held when it was sent ({held:%H:%M:%S}), among staffed vehicles."
    )


def review_cards(detail: CallDetail) -> html.Div:
    """The call, then the historical vehicle (blue) beside the auction's winner (green)."""
    when = pd.Timestamp(detail["call_time"]).tz_convert(LONDON_TZ).strftime("%a %d %b %Y %H:%M:%S")
    hist = detail["historical"]
    hist_extra = [] if hist is None else [("Recorded travel", seconds(hist.get("observed_s")))]
    n = len(detail["bidders"])
    if not n:
        verdict = "No idle vehicle could be offered."
    elif hist is None:
        verdict = "No vehicle was sent: the call was closed without one; the auction would have sent one."
    elif detail["different"]:
        verdict = "The auction chose a different vehicle."
    else:
        verdict = "The auction chose the vehicle that was sent."
    return html.Div(
        [
            html.H3(
                f"{detail['incident_id']} · {detail['category']} · {load_geography().name_of(detail['ccg'])}",
                title=explain(detail["category"]),
            ),
            html.P(f"{when} · {n} bidder(s) · mechanism {detail['mechanism'].upper()} · {verdict}"),
            html.P(estimator_note(detail), className="estimator-note"),
            html.Div(
                [
                    _card(
                        "Historical (sent)",
                        hist,
                        "historical",
                        hist_extra,
                        none="none: hear and treat, or closed on a welfare callback while it waited",
                    ),
                    _card("Auction's choice", detail["winner"], "auction", []),
                ],
                className="cards",
            ),
        ]
    )


def live_cards(detail: CallDetail, sent: dict[str, str] | None) -> html.Div:
    """A live call: the auction's recommendation (green) with its runners-up, beside what the dispatcher sent."""
    when = pd.Timestamp(detail["call_time"]).tz_convert(LONDON_TZ).strftime("%a %d %b %Y %H:%M:%S")
    winner = vehicle_of(detail["winner"])
    others = [b for b in detail["bidders"] if b["vehicle_id"] != winner][:3]
    runners = ", ".join(f"{b['vehicle_id']} ({seconds(b['bid'])})" for b in others) or "none"
    n = len(detail["bidders"])
    if sent is None:
        marked = html.Div(
            [html.H4("Sent (dispatcher)"), html.P("not marked yet")], className="card historical"
        )
    else:
        agree = (
            "as recommended" if sent["vehicle_id"] == winner else f"not the recommended {winner or 'none'}"
        )
        at = pd.Timestamp(sent["at"]).tz_convert(LONDON_TZ).strftime("%H:%M:%S")
        marked = html.Div(
            [html.H4("Sent (dispatcher)"), html.P(f"{sent['vehicle_id']}, marked {at}: {agree}")],
            className="card historical",
        )
    return html.Div(
        [
            html.H3(
                f"{detail['incident_id']} · {detail['category']} · {load_geography().name_of(detail['ccg'])}",
                title=explain(detail["category"]),
            ),
            html.P(
                f"{when} · {n} bidder(s) · mechanism {detail['mechanism'].upper()}"
                + ("" if n else " · no idle vehicle in the neighbourhood")
            ),
            html.Div(
                [
                    _card(
                        "Recommended",
                        detail["winner"],
                        "auction",
                        [("Runners-up (bid)", runners)],
                        none="none: no idle vehicle in the neighbourhood",
                    ),
                    marked,
                ],
                className="cards",
            ),
        ]
    )


def live_item(record: LiveRecord) -> html.Button:
    """One row of the live list: the call, and its recommendation (or that it is pending) and what was sent."""
    call, rec = record.call, record.recommendation
    if not record.ready:
        status = "recommending…"
    elif rec is None:
        status = "no idle vehicle near"
    else:
        status = f"→ {rec['vehicle_id']} in {seconds(rec['eta_s'])}"
    if record.sent is not None:
        status += f" · sent {record.sent['vehicle_id']}"
    urgent = " cat-a" if call.category in CATEGORY_A or call.category == "C1" else ""
    css = f"call-item cat-{call.category}{urgent}" + ("" if record.ready else " pending")
    label = f"{call.call_time.tz_convert(LONDON_TZ):%H:%M:%S}  {call.category}  {call.incident_id}\n{status}"
    data: dict[str, Any] = {"data-incident": call.incident_id}
    return html.Button(
        label,
        id={"type": ids.LIVE_ITEM, "index": call.incident_id},
        n_clicks=0,
        className=css,
        title=explain(call.category),
        **data,
    )


def _clock(t: pd.Timestamp) -> str:
    return "–" if pd.isna(t) else f"{t.tz_convert(LONDON_TZ):%H:%M:%S}"


def world_card(world: ClosedLoopWorld, incident_id: str, jobs: pd.DataFrame) -> html.Div:
    """What the closed-loop world did with the call: every vehicle it sent (``jobs``), how, and both response times."""
    title = f"Closed loop ({world.config}, SYNTHETIC)"
    if incident_id not in world.outcome.index or jobs.empty:
        return html.Div(
            [html.H4(title), html.P("sent no vehicle (hear and treat, or closed while it waited)")],
            className="card closed-loop",
        )
    o: dict[str, Any] = {c: world.outcome.at[incident_id, c] for c in world.outcome.columns}
    rows = [
        [_md(f"{v} ({t})"), _clock(d), _clock(a), _md(DECIDED.get(str(how), "–"))]
        for v, t, d, a, how in zip(
            jobs["vehicle_id"],
            jobs["vehicle_type"],
            jobs["dispatch_time"],
            jobs["arrival_time"],
            jobs["decided_by"],
            strict=True,
        )
    ]
    record = "none reached it" if pd.isna(o["record_vehicle_id"]) else f"{o['record_vehicle_id']}"
    verdict = (
        f"Response {seconds(float(o['response_s']))} against the record's "
        f"{seconds(float(o['record_response_s']))} ({record})."
    )
    return html.Div(
        [
            html.H4(title),
            html.P(verdict),
            dcc.Markdown(_table(["Sent", "dispatched", "arrived", "decided by"], rows)),
        ],
        className="card closed-loop",
    )


def world_marker(jobs: pd.DataFrame) -> list[Any]:
    """Where the closed loop's first vehicle (``jobs``, first sent first) was when sent to the call: an orange ring."""
    if jobs.empty or pd.isna(jobs["dispatch_lat"].iloc[0]):
        return []
    first = jobs.iloc[0]
    return [
        dl.CircleMarker(
            center=[float(first["dispatch_lat"]), float(first["dispatch_lon"])],
            radius=8,
            color=CLOSED_LOOP_COLOUR,
            weight=3,
            fillColor=CLOSED_LOOP_COLOUR,
            fillOpacity=0.4,
            children=dl.Tooltip(f"closed loop: {first['vehicle_id']} when sent"),
        )
    ]


def world_kpi_panel(kpis: dict[str, tuple[ResponseSummary, ResponseSummary]], config: str) -> dcc.Markdown:
    """The record beside the closed-loop world on the calls the clock has passed: mean and share within target."""

    def cell(s: ResponseSummary) -> str:
        return "–" if not s.n else f"{seconds(s.mean_s)}, {s.within_target:.0%} (n {s.n:,})"

    rows = [[f"**{name}**", cell(rec), cell(closed)] for name, (rec, closed) in kpis.items()]
    table = _table(["mean, within target", "Record", f"Closed loop ({_md(config)})"], rows)
    return dcc.Markdown(
        f"{table}\n\nSYNTHETIC: the same calls, dispatched by the closed loop", className="kpi-table"
    )


def route_lines(detail: CallDetail) -> list[Any]:
    """The incident, and the historical (blue) and the winner's (green) routes for the map."""
    out: list[Any] = [
        dl.CircleMarker(
            center=[detail["lat"], detail["lon"]],
            radius=9,
            color="#000",
            weight=2,
            fillColor="#ffeb3b",
            fillOpacity=0.9,
            children=dl.Tooltip(detail["incident_id"]),
        )
    ]
    for key, journey, colour, line_id, dash in (
        ("historical", detail["historical"], HISTORICAL_COLOUR, ids.HISTORICAL_ROUTE, "6 4"),
        ("winner", detail["winner"], AUCTION_COLOUR, ids.WINNER_ROUTE, None),
    ):
        if journey is not None and len(journey["route"]) > 1:
            out.append(
                dl.Polyline(
                    id=line_id,
                    positions=journey["route"],
                    color=colour,
                    weight=5,
                    opacity=0.85,
                    dashArray=dash,
                    className=f"route-{key}",
                )
            )
    return out


def detail_viewport(
    detail: CallDetail, *, also: Sequence[Sequence[float]] = (), width_px: int = 700, height_px: int = 650
) -> dict[str, Any]:
    """Centre and whole zoom level at which the call, both routes, every bidder and ``also`` fit a map this size.

    A whole zoom level, not ``fitBounds``: consecutive calls then mostly share one, and the map only pans (a zoom
    re-projects every marker on the page).
    """
    points = [[detail["lat"], detail["lon"]], *([b["lat"], b["lon"]] for b in detail["bidders"]), *also]
    for journey in (detail["historical"], detail["winner"]):
        if journey is not None:
            points += journey["route"]
    return fitting_viewport(points, width_px=width_px, height_px=height_px)


def fitting_viewport(
    points: Sequence[Sequence[float]], *, width_px: int = 700, height_px: int = 650, min_zoom: int = 10
) -> dict[str, Any]:
    """Centre and whole zoom level (``min_zoom`` to 15) at which every ``[lat, lon]`` fits a map this size."""
    lats, lons = [p[0] for p in points], [p[1] for p in points]
    y = [math.log(math.tan(math.pi / 4 + math.radians(la) / 2)) for la in (min(lats), max(lats))]
    fit_x = math.log2(width_px * 360 / (256 * max(max(lons) - min(lons), 1e-6)))
    fit_y = math.log2(height_px * 2 * math.pi / (256 * max(y[1] - y[0], 1e-9)))
    zoom = int(min(max(math.floor(min(fit_x, fit_y) - 0.25), min_zoom), 15))
    centre = [(min(lats) + max(lats)) / 2, (min(lons) + max(lons)) / 2]
    return {"center": centre, "zoom": zoom, "transition": "setView"}


def bid_chart(graph_id: str) -> dcc.Graph:
    """Where a selected call's bid chart (:func:`dashboard.figures.bid_breakdown_figure`) goes, hidden until then.

    Responsive: as wide as the review column on any screen, its height set with the figure (:func:`shown_chart`).
    """
    return dcc.Graph(
        id=graph_id,
        figure={"data": [], "layout": {"height": 300}},
        config={"displayModeBar": False},
        responsive=True,
        style={"display": "none"},
    )


def shown_chart(figure: dict[str, Any], *, show: bool = True) -> dict[str, Any]:
    """The bid chart's style for ``figure``: shown, as tall as the figure asks.

    A responsive graph takes its container's height, so the height goes here.
    """
    return {"display": "block", "height": f"{figure['layout']['height']}px"} if show else {"display": "none"}


def bid_table(detail: CallDetail) -> dcc.Markdown | html.Div:
    """Every bidder with each factor's value (its own unit) and the bid, lowest first; the weights on top.

    A factor of weight 0 is marked "not counted", its values in italics; what each factor means folds out below.
    """
    if not detail["bidders"]:
        return dcc.Markdown("No bids: no idle vehicle could be offered for this call.")
    winner = vehicle_of(detail["winner"])
    counted = [w != 0 for w in detail["weights"]]
    head = [
        "Vehicle",
        "Type",
        *[
            f.replace("_", " ") + ("" if c else " (not counted)")
            for f, c in zip(detail["factors"], counted, strict=True)
        ],
        "Bid",
    ]
    rows = [["*weight*", "", *[f"*{w:g}*" for w in detail["weights"]], ""]]
    for b in detail["bidders"]:
        values = [
            "–" if v is None else f"{v:,.1f}" if c else f"*{v:,.1f}*"  # a factor of weight 0: in italics
            for v, c in zip(b["values"], counted, strict=True)
        ]
        cells = [
            _md(b["vehicle_id"]),
            b["vehicle_type"],
            *values,
            "cannot reach" if b["bid"] is None else f"{b['bid']:,.0f}",
        ]
        rows.append([f"**{c}**" if c else c for c in cells] if b["vehicle_id"] == winner else cells)
    meaning = "\n".join(
        f"- {explain(f) or f}" + ("" if c else " Weight 0 here: not counted.")
        for f, c in zip(detail["factors"], counted, strict=True)
    )
    terms = "\n".join(f"- {explain(t)}" for t in ("bid", "weight", "AEU", "FRU"))
    return html.Div(
        [
            dcc.Markdown(_table(head, rows)),
            html.Details([html.Summary("What the factors mean"), dcc.Markdown(f"{meaning}\n{terms}")]),
        ],
        className="bid-table",
    )


def kpi_panel(
    kpis: AuctionKPIs, study: AuctionKPIs | None = None, *, real_gain_s: float | None = None
) -> dcc.Markdown:
    """Category A (calls with a bidder), historical vs auction: mean, share within 8 minutes; share different.

    The figures are the corrected estimator's, with ``real_gain_s``, its gain once the engine's error on real
    journeys is carried in (:mod:`core.study.rank_check`); ``study``, the study's method on the same calls, is shown
    beside them as its mean gain only: its shares within 8 minutes are its own artefact (docs/method/estimator.md).
    """

    def share(x: float) -> str:
        return "–" if not math.isfinite(x) else f"{x:.0%}"

    h, a = kpis.historical, kpis.auction
    table = _table(
        ["", "Historical", "Auction"],
        [
            ["**Cat A mean**", f"{seconds(h.mean_s)} (n {h.n:,})", f"{seconds(a.mean_s)} (n {a.n:,})"],
            [
                "**within 8 min**",
                f"{share(h.within_target)} (n {h.n:,})",
                f"{share(a.within_target)} (n {a.n:,})",
            ],
            ["**different vehicle**", f"{share(kpis.share_different)} (n {kpis.with_bidder:,})", ""],
        ],
    )
    left_out = kpis.category_a - kpis.with_bidder
    note = (
        f"{kpis.calls:,} calls evaluated; of their {kpis.category_a:,} Category A calls, {kpis.with_bidder:,} are "
        f"compared (corrected estimator) and {left_out:,} left out: no idle vehicle could bid for them"
    )
    if 0 < kpis.with_bidder < 30:
        note += f". **Few calls ({kpis.with_bidder}): read these shares as anecdotes, not rates**"
    if real_gain_s is not None:
        note += (
            f"; expected real gain {seconds(real_gain_s)} (the engine's error on LFB fire engines carried in)"
        )
    if study is not None and study.with_bidder:
        gain = study.historical.mean_s - study.auction.mean_s
        note += (
            f"\n\n*The study's method* on the same calls: a gain of {seconds(gain)} over {study.with_bidder:,} "
            "calls with a bidder, for reproduction only (the method docs say why it is no finding)."
        )
    return dcc.Markdown(f"{table}\n\n{note}", className="kpi-table")


def day_summary(
    results: pd.DataFrame, study: pd.DataFrame | None, real_gain_s: float | None, *, total: int
) -> html.Div:
    """The whole day (every call of the area and categories, whatever the clock): the KPIs and the gain with its CI.

    A single day has no negative control of its own (the Experiments page measures the method's bias over a week
    or more), so the gain is given with its CI and that caveat, never as a finding.
    """
    if not len(results):
        return html.Div(f"None of the day's {total:,} calls is evaluated yet.", className="muted")
    gains = category_a_gains(results)
    low, high = bootstrap_mean_ci(gains) if len(gains) > 1 else (float("nan"), float("nan"))
    gain = (
        f"Per compared Category A call the auction's choice is {seconds(float(gains.mean()))} sooner "
        f"(95% CI {seconds(low)} to {seconds(high)}, n {len(gains):,})"
        if len(gains)
        else "No Category A call had a bidder: nothing to compare"
    )
    caveat = (
        " · no negative control for a single day: the method's own bias, measured on the Experiments page, "
        "may be as large"
    )
    done = f"{len(results):,} of {total:,} calls evaluated" + (
        "" if len(results) == total else " (still running)"
    )
    whole = kpi_panel(
        auction_kpis(results),
        None if study is None or not len(study) else auction_kpis(study),
        real_gain_s=real_gain_s,
    )
    return html.Div([html.P(done, className="muted"), whole, html.P(gain + caveat, className="day-gain")])


def call_list(calls: pd.DataFrame, results: pd.DataFrame, selected: str | None) -> html.Div:
    """The latest calls (newest first), one button each (one component: the page stays light); pending say so."""
    by_id = results.set_index("incident_id") if len(results) else None
    items = []
    for iid, t, cat in zip(calls["incident_id"], calls["call_time"], calls["category"], strict=True):
        status = "pending"
        if by_id is not None and iid in by_id.index:
            r = by_id.loc[iid]
            sent = "none sent" if pd.isna(r["historical_travel_s"]) else f"{r['historical_travel_s']:.0f} s"
            status = f"{sent} → {r['winner_travel_s']:.0f} s" if r["n_bidders"] else "no bidder"
        css = (
            f"call-item cat-{cat}"
            + (" selected" if iid == selected else "")
            + (" pending" if status == "pending" else "")
        )
        label = f"{t.tz_convert(LONDON_TZ):%H:%M:%S}  {cat}  {iid}\n{status}"
        items.append(
            html.Button(
                label,
                id={"type": ids.CALL_ITEM, "index": iid},
                n_clicks=0,
                className=css,
                title=explain(str(cat)),
                **{"data-incident": iid},
            )
        )
    return html.Div(items)
