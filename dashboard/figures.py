"""Pure builders of plotly figures, shared by the dashboard and the command line (no Dash here)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from core.clock import LONDON_TZ
from core.dispatch.bids import FACTOR_UNITS
from core.study.call_detail import CallDetail, vehicle_of

__all__ = [
    "bid_breakdown_figure",
    "comparison_figure",
    "empty_figure",
    "engine_benchmark_figure",
    "experiment_figure",
    "observed_benchmark_figure",
    "sensitivity_figure",
    "stack_sparkline",
    "waiting_calls_figure",
]

HISTORICAL_COLOUR = "#1f77b4"
"""Blue: the vehicle the dispatcher sent (the dashboard draws its route in the same colour)."""
AUCTION_COLOUR = "#2ca02c"
"""Green: the auction's winner."""
CLOSED_LOOP_COLOUR = "#ff7f0e"
"""Orange: the closed-loop world's vehicles (SYNTHETIC), beside the record and the auction."""


def empty_figure(message: str, *, height: int) -> dict[str, Any]:
    """A chart with nothing to draw yet: the message where the data would be, and no bare axes."""
    hidden = {"visible": False}
    return {
        "data": [],
        "layout": {
            "height": height,
            "xaxis": hidden,
            "yaxis": hidden,
            "margin": {"l": 4, "r": 4, "t": 4, "b": 4},
            "plot_bgcolor": "#fff",
            "annotations": [
                {
                    "text": message,
                    "showarrow": False,
                    "xref": "paper",
                    "yref": "paper",
                    "x": 0.5,
                    "y": 0.5,
                    "font": {"size": 12, "color": "#777"},
                }
            ],
        },
    }


def _overlay_layout(fig: go.Figure, title: str, synthetic: bool, *, width: int) -> None:
    """Overlaid distributions, titled SYNTHETIC DATA when they are."""
    title += " (SYNTHETIC DATA)" if synthetic else ""
    fig.update_layout(barmode="overlay", title=title, height=480, width=width, template="plotly_white")


def experiment_figure(
    calls: pd.DataFrame, *, title: str, synthetic: bool, names: tuple[str, str] = ("historical", "auction")
) -> go.Figure:
    """Box plots and distributions of historical vs auction simulated travel times (calls with a bidder).

    ``names`` label the two (for LFB fires: the first pump's station and the fastest one).
    """
    historical, auction = names
    with_bidder = calls[calls["n_bidders"] > 0]
    if with_bidder.empty:
        return go.Figure(
            empty_figure(f"{title}: no call had a bidder, so there is nothing to compare", height=200)
        )
    hist = with_bidder["historical_travel_s"]
    auct = with_bidder["winner_travel_s"]
    fig = make_subplots(rows=1, cols=2, subplot_titles=("Box plot", "Distribution"), column_widths=[0.4, 0.6])
    fig.add_trace(go.Box(y=hist, name=historical, marker_color=HISTORICAL_COLOUR, boxmean=True), row=1, col=1)
    fig.add_trace(go.Box(y=auct, name=auction, marker_color=AUCTION_COLOUR, boxmean=True), row=1, col=1)
    bins = {"start": 0, "end": float(max(hist.max(), auct.max(), 60)), "size": 30}
    fig.add_trace(
        go.Histogram(
            x=hist,
            name=historical,
            marker_color=HISTORICAL_COLOUR,
            opacity=0.6,
            xbins=bins,
            showlegend=False,
        ),
        row=1,
        col=2,
    )
    fig.add_trace(
        go.Histogram(
            x=auct, name=auction, marker_color=AUCTION_COLOUR, opacity=0.6, xbins=bins, showlegend=False
        ),
        row=1,
        col=2,
    )
    _overlay_layout(fig, title, synthetic, width=1000)
    fig.update_yaxes(title_text="simulated travel time (s)", row=1, col=1)
    fig.update_xaxes(title_text="simulated travel time (s)", row=1, col=2)
    fig.update_yaxes(title_text="calls", row=1, col=2)
    return fig


def engine_benchmark_figure(journeys: pd.DataFrame, *, title: str, synthetic: bool) -> go.Figure:
    """Distributions of observed travel times and each engine's estimates for the same journeys."""
    fig = go.Figure()
    colours = {"observed": "#444444", "blue-light": "#1f77b4", "civilian": "#ff7f0e"}
    for col in journeys.columns:
        if col.endswith("_s"):
            name = col.removesuffix("_s")
            fig.add_trace(
                go.Histogram(
                    x=journeys[col],
                    name=name,
                    opacity=0.55,
                    marker_color=colours.get(name),
                    xbins={"start": 0, "size": 30},
                )
            )
    _overlay_layout(fig, title, synthetic, width=900)
    fig.update_xaxes(title_text="travel time (s)")
    fig.update_yaxes(title_text="journeys")
    return fig


_PROFILE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def observed_benchmark_figure(
    observed_s: pd.Series, predicted: dict[str, pd.Series], distance_km: pd.Series, *, title: str
) -> go.Figure:
    """Observed vs held-out predicted times per profile, and the residuals by straight-line distance."""
    fig = make_subplots(
        rows=1,
        cols=2,
        subplot_titles=("Observed vs predicted", "Residual (predicted - observed) by distance"),
    )
    top = float(observed_s.quantile(0.995))
    for k, (name, pred) in enumerate(predicted.items()):
        colour = _PROFILE_COLOURS[k % len(_PROFILE_COLOURS)]
        fig.add_trace(
            go.Scattergl(
                x=pred,
                y=observed_s,
                mode="markers",
                name=name,
                legendgroup=name,
                marker={"size": 3, "opacity": 0.35, "color": colour},
            ),
            row=1,
            col=1,
        )
        fig.add_trace(
            go.Box(
                x=distance_km.round().clip(upper=6),
                y=pred - observed_s,
                name=name,
                legendgroup=name,
                showlegend=False,
                marker_color=colour,
                boxpoints=False,
            ),
            row=1,
            col=2,
        )
    fig.add_trace(
        go.Scatter(
            x=[0, top],
            y=[0, top],
            mode="lines",
            name="observed = predicted",
            line={"color": "#444444", "dash": "dash"},
        ),
        row=1,
        col=1,
    )
    fig.update_layout(title=title, height=520, width=1200, template="plotly_white", boxmode="group")
    fig.update_xaxes(title_text="predicted (s, held-out fold)", range=[0, top], row=1, col=1)
    fig.update_yaxes(title_text="observed (s)", range=[0, top], row=1, col=1)
    fig.update_xaxes(title_text="straight-line distance (km, rounded; 6 = 6 or more)", row=1, col=2)
    fig.update_yaxes(title_text="residual (s)", range=[-400, 400], row=1, col=2)
    return fig


def sensitivity_figure(table: pd.DataFrame, *, title: str) -> go.Figure:
    """The gain with its 95% CI for each setting of :func:`core.study.sensitivity.run_sensitivity` (SYNTHETIC)."""
    labels = [
        f"{a}: {v}" if a != "baseline" else "baseline"
        for a, v in zip(table["assumption"], table["value"], strict=True)
    ]
    gain = table["gain_s"]
    fig = go.Figure(
        go.Scatter(
            x=gain,
            y=labels,
            mode="markers",
            marker={"size": 9, "color": AUCTION_COLOUR},
            name="gain",
            error_x={
                "type": "data",
                "symmetric": False,
                "array": table["gain_ci95_high_s"] - gain,
                "arrayminus": gain - table["gain_ci95_low_s"],
            },
        )
    )
    base = table.loc[table["assumption"] == "baseline", "gain_s"]
    if len(base):
        fig.add_vline(
            x=float(base.iloc[0]), line={"dash": "dash", "color": "#888888"}, annotation_text="baseline"
        )
    fig.add_vline(x=0.0, line={"color": "#444444"})
    fig.update_layout(
        title=title + " (SYNTHETIC DATA)",
        height=120 + 36 * len(table),
        width=1000,
        template="plotly_white",
        showlegend=False,
        margin={"l": 360},
    )
    fig.update_yaxes(autorange="reversed")
    fig.update_xaxes(title_text="mean gain, historical - auction (s), 95% bootstrap CI")
    return fig


def comparison_figure(table: pd.DataFrame, kpis: tuple[str, ...] | None = None) -> go.Figure:
    """A closed-loop comparison (:func:`core.closed_loop.comparison.compare`), SYNTHETIC: KPIs by row, cases by column.

    A bar per configuration with its 95% CI: green where the CI lies wholly on the better side, red on the worse.
    """
    from core.closed_loop.comparison import HIGHER_IS_BETTER, KPIS

    kpis = kpis or (KPIS[0], *KPIS[2:5])
    cases = list(dict.fromkeys(table["case"]))
    fig = make_subplots(
        rows=len(kpis),
        cols=len(cases),
        shared_xaxes=True,
        column_titles=cases,
        row_titles=list(kpis),
        vertical_spacing=0.05,
        horizontal_spacing=0.06,
    )
    for i, k in enumerate(kpis, start=1):
        sign = 1.0 if k in HIGHER_IS_BETTER else -1.0
        for j, case in enumerate(cases, start=1):
            t = table[(table["kpi"] == k) & (table["case"] == case)]
            lo, hi = sign * t["ci_low"], sign * t["ci_high"]
            colour = np.where(
                np.minimum(lo, hi) > 0, AUCTION_COLOUR, np.where(np.maximum(lo, hi) < 0, "#d62728", "#999999")
            )
            fig.add_trace(
                go.Bar(
                    x=t["config"],
                    y=t["effect"],
                    marker_color=colour,
                    showlegend=False,
                    error_y={
                        "type": "data",
                        "symmetric": False,
                        "array": t["ci_high"] - t["effect"],
                        "arrayminus": t["effect"] - t["ci_low"],
                    },
                    hovertemplate="%{x}: %{y:.1f}<extra></extra>",
                ),
                row=i,
                col=j,
            )
    fig.update_layout(
        title="Closed loop, configuration minus the historical model: mean over seeds, 95% CI "
        "(SYNTHETIC DATA)",
        height=220 * len(kpis) + 180,
        width=max(420 * len(cases) + 200, 900),
        template="plotly_white",
        bargap=0.25,
    )
    return fig


def waiting_calls_figure(by_hour: list[float], *, title: str, synthetic: bool) -> go.Figure:
    """Calls waiting for a first vehicle, mean by hour (:func:`core.records.calibration.waiting_calls_by_hour`)."""
    fig = go.Figure(
        go.Bar(x=list(range(24)), y=by_hour, marker_color=HISTORICAL_COLOUR, name="waiting calls")
    )
    fig.update_layout(
        title=title + (" (SYNTHETIC DATA)" if synthetic else ""),
        height=420,
        width=900,
        template="plotly_white",
        showlegend=False,
    )
    fig.update_xaxes(title_text="hour of day (London time)", dtick=1)
    fig.update_yaxes(title_text="calls answered, no vehicle sent yet (mean)")
    return fig


FACTOR_COLOURS = {
    "travel_time": "#2ca02c",
    "coverage_loss": "#ff7f0e",
    "workload": "#9467bd",
    "capability": "#8c564b",
    "leaving_home_ccg": "#e377c2",
    "late_risk": "#8c564b",
}


def stack_sparkline(
    at: pd.DatetimeIndex,
    waiting: npt.NDArray[np.int64],
    *,
    synthetic: bool,
    reap_level: npt.NDArray[np.float64] | None = None,
) -> dict[str, Any]:
    """Calls waiting for a vehicle over a day (:func:`core.records.kpis.calls_waiting`), for the replay page.

    ``reap_level``, the escalation level in force at each time (:func:`core.records.calibration.reap_level_at`),
    is drawn as a step line on its own axis, when the data set records one.
    """
    local = [t.strftime("%Y-%m-%d %H:%M") for t in at.tz_convert(LONDON_TZ)]
    peak = int(waiting.max(initial=0))
    fig = go.Figure(
        go.Scatter(
            x=local,
            y=[int(w) for w in waiting],
            mode="lines",
            line={"color": "#d32f2f", "width": 1.5},
            fill="tozeroy",
            fillcolor="rgba(211,47,47,.15)",
            hovertemplate="%{x|%H:%M}: %{y} waiting<extra></extra>",
            name="calls waiting",
        )
    )
    title = f"waiting (peak {peak})"
    if reap_level is not None:
        fig.add_trace(
            go.Scatter(
                x=local,
                y=[int(v) for v in reap_level],
                mode="lines",
                line={"color": "#37474f", "width": 1.2, "shape": "hv", "dash": "dot"},
                yaxis="y2",
                hovertemplate="%{x|%H:%M}: REAP level %{y}<extra></extra>",
                name="REAP level",
            )
        )
        fig.update_layout(
            yaxis2={"overlaying": "y", "side": "right", "range": [0.5, 4.5], "dtick": 1, "showgrid": False}
        )
        title += f" · REAP ≤ {int(reap_level.max(initial=1))}"
    fig.update_layout(
        title={
            "text": title + (" · SYNTHETIC" if synthetic else ""),
            "font": {"size": 11},
        },
        height=110,
        margin={
            "l": 28,
            "r": 28 if reap_level is not None else 6,
            "t": 24,
            "b": 20,
        },  # room for the REAP axis
        template="plotly_white",
        showlegend=False,
    )
    fig.update_xaxes(tickformat="%H:%M", nticks=5)
    return dict(fig.to_plotly_json())


def bid_breakdown_figure(detail: CallDetail) -> dict[str, Any]:
    """One bar per bidder (lowest bid first), stacked by each factor's weighted contribution (seconds-equivalent).

    ``detail`` is a call's explanation (:func:`core.study.call_detail.explain`). The winner's label is starred and the
    historical vehicle's is marked "(sent)" when it was among the bidders. A plain figure dict: building a
    ``go.Figure`` (with its validation and template) costs 20 ms, a seventh of the budget for showing a call; a
    fixed height and left margin spare plotly.js most of its measuring; the width follows the review column.
    """
    bidders = detail["bidders"]
    winner = vehicle_of(detail["winner"])
    sent = vehicle_of(detail["historical"])
    labels = [
        ("★ " if b["vehicle_id"] == winner else "")
        + b["vehicle_id"]
        + (" (sent)" if b["vehicle_id"] == sent else "")
        for b in bidders
    ]
    data = [
        {
            "type": "bar",
            "orientation": "h",
            "y": labels,
            "x": [b["contributions"][k] for b in bidders],
            "customdata": [b["values"][k] for b in bidders],
            "name": factor.replace("_", " "),
            "marker": {"color": FACTOR_COLOURS.get(factor, "#999")},
            "hovertemplate": "%{y}<br>"
            + factor
            + ": %{customdata:.2f} "
            + FACTOR_UNITS.get(factor, "")
            + " → %{x:.0f} s<extra></extra>",
        }
        for k, factor in enumerate(detail["factors"])
        if detail["weights"][k] != 0  # a factor of weight 0 is computed, but does not count: not charted
    ]
    left_out = [
        f.replace("_", " ") for f, w in zip(detail["factors"], detail["weights"], strict=True) if w == 0
    ]
    note_px = 16 + 14 * (1 + math.ceil(len(left_out) / 2)) if left_out else 0  # the not-counted lines' room
    layout = {
        "barmode": "relative",
        "autosize": True,  # as wide as the review column, whatever the screen (one measuring pass)
        "height": 150 + 26 * len(bidders) + note_px,
        "margin": {"l": 175, "r": 10, "t": 40 + note_px, "b": 40},
        "title": {
            "text": f"Bids for {detail['incident_id']}: seconds-equivalent, lowest wins",
            "font": {"size": 13},
        },
        "legend": {"orientation": "h", "y": -0.25},
        "annotations": [
            {
                "text": "not counted (weight 0):<br>"
                + "<br>".join(", ".join(left_out[k : k + 2]) for k in range(0, len(left_out), 2)),
                "xref": "paper",
                "yref": "paper",
                "x": 1.0,  # right-aligned, so a narrow chart lends it the labels' margin on the left
                "xanchor": "right",
                "align": "right",
                "y": 1.0,
                "yanchor": "bottom",
                "showarrow": False,
                "font": {"size": 10, "color": "#888"},
            }
        ]
        if left_out
        else [],
        "yaxis": {"autorange": "reversed", "tickfont": {"size": 11}},
        "xaxis": {"gridcolor": "#eee", "zerolinecolor": "#ccc"},
        "plot_bgcolor": "#fff",
        "paper_bgcolor": "#fff",
    }
    return {"data": data, "layout": layout}
