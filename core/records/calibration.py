"""``bluelight calibrate-report``: a data set's figures beside the published ones they are calibrated to."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.bundled import bundled_path
from core.clock import LONDON_TZ
from core.errors import DataError
from core.records.categories import CATEGORY_A, TARGET_S, Category
from core.records.incidents import Dataset, epoch_ns, first_sent
from core.records.kpis import ResponseSummary, calls_waiting, response_times, summarise

__all__ = [
    "AMBSYS_MONTH",
    "AMBSYS_PROXY",
    "PUBLISHED",
    "CalibrationRow",
    "calibration_document",
    "calibration_report",
    "calibration_targets",
    "pooled_summary",
    "published_arp",
    "reap_level_at",
    "reap_level_by_hour",
    "transport_within",
    "utilisation",
    "waiting_calls_by_hour",
]


@dataclass(frozen=True)
class CalibrationRow:
    """One figure: what the data set has, what was published, and where that comes from."""

    figure: str
    value: float
    published: float | None
    source: str
    fmt: str = "{:,.1f}"

    def text(self, x: float | None) -> str:
        """A value formatted for the table."""
        return "n/a" if x is None or pd.isna(x) else self.fmt.format(x)


PUBLISHED = {
    "incidents_per_day": (3005.0, "LAS 2016: about 1.1 million incidents (1.1 M / 366)"),
    "calls_per_day": (
        5000.0,
        "LAS 2016: about 5,000 emergency calls a day (calls are not in the incidents table)",
    ),
    "responses_per_incident": (
        1.36,
        "LAS 2016: about 1.5 M responses to 1.1 M incidents (counted here: vehicles that arrived on scene; "
        "those stood down on the way are shown apart)",
    ),
    "cat_a_within_8": (0.65, "LAS 2016: about 65% of Category A reached within 8 minutes"),
    "cat_a_mean": (None, "not published for 2016; ARP C1 (narrower) was 395-405 s in 2019-2026 (AmbSYS)"),
    "cat_a_p90": (None, "not published for 2016; ARP C1 90th centile 656-697 s in 2019-2026 (AmbSYS)"),
    "red1_share": (None, "ARP C1 is 12-15% of LAS incidents (AmbSYS 2019-2026); Red 1 was narrower"),
    "conveyance": (
        0.60,
        "approximate share of attended LAS patients taken to hospital (assumption to check)",
    ),
}
"""Published figures: value (None: none comparable) and source."""


def _arrived(ds: Dataset) -> int:
    """Responses that reached the scene (a vehicle stood down on the way to a more urgent call did not respond)."""
    return int(ds.responses["arrival_time"].notna().sum())


def calibration_report(ds: Dataset) -> list[CalibrationRow]:
    """The figures of ``ds`` beside :data:`PUBLISHED`."""
    inc, r = ds.incidents, ds.responses
    n_days = max(len(ds.days()), 1)
    times = response_times(ds)
    summary = summarise(times)
    a = summary["A"]
    attended = r["incident_id"].nunique()
    conveyed = r.loc[r["conveyed"].astype(bool), "incident_id"].nunique()

    def row(key: str, figure: str, value: float, fmt: str = "{:,.1f}") -> CalibrationRow:
        published, source = PUBLISHED[key]
        return CalibrationRow(figure, value, published, source, fmt)

    rows = [
        row("incidents_per_day", "incidents per day", len(inc) / n_days, "{:,.0f}"),
        row("calls_per_day", "calls answered per day", float("nan"), "{:,.0f}"),
        row("responses_per_incident", "responses per incident", _arrived(ds) / max(len(inc), 1), "{:.2f}"),
        row("cat_a_within_8", "Category A within 8 min", a.within_target, "{:.1%}"),
        row("cat_a_mean", "Category A mean response (s)", a.mean_s, "{:,.0f}"),
        row("cat_a_p90", "Category A 90th centile (s)", a.p90_s, "{:,.0f}"),
        row("red1_share", "Red 1 share of incidents", float((inc["category"] == "red1").mean()), "{:.1%}"),
        row("conveyance", "conveyed / attended incidents", conveyed / max(attended, 1), "{:.1%}"),
        CalibrationRow(
            "hear and treat or closed unsent",
            1 - attended / max(len(inc), 1),
            None,
            "no vehicle ever sent: the plans' 'none' share and welfare-callback closures (assumptions)",
            "{:.1%}",
        ),
        CalibrationRow(
            "see and treat",
            1 - conveyed / max(attended, 1),
            None,
            "attended, not conveyed (assumption: one minus the convey probabilities)",
            "{:.1%}",
        ),
        CalibrationRow(
            "stood down on the way",
            float(r["arrival_time"].isna().mean()),
            None,
            "responses diverted to a more urgent call (the stack's diversion rule)",
            "{:.1%}",
        ),
    ]
    for cat, share in inc["category"].value_counts(normalize=True).sort_index().items():
        rows.append(
            CalibrationRow(
                f"share {cat}", float(share), None, "category mix (config: london_2016.json)", "{:.1%}"
            )
        )
    for cat, s in summary.items():
        if cat != "A":
            rows.append(
                CalibrationRow(
                    f"{cat} within {s.target_s // 60} min",
                    s.within_target,
                    None,
                    f"mean {s.mean_s:,.0f} s, 90th centile {s.p90_s:,.0f} s, n = {s.n:,}",
                    "{:.1%}",
                )
            )
    return rows


AMBSYS_PROXY = {
    "A": "C1",
    "red1": "C1",
    "red2": "C1",
    "green1": "C2",
    "green2": "C3",
    "green3": "C3",
    "green2-3": "C3",
    "green4": "C4",
}
"""Pre-2017 category -> the ARP category whose published London figures it is set beside (a proxy: ARP re-triaged
calls, so this is a correspondence of urgency, not an identity)."""

AMBSYS_MONTH = (2019, 7)
"""The LAS month of AmbSYS the report compares with (the nearest published London figures under ARP)."""

_AMBSYS_COLUMNS = {"C1": ("A25", "A26"), "C2": ("A31", "A32"), "C3": ("A34", "A35"), "C4": ("A37", "A38")}
"""ARP category -> AmbSYS columns of its mean and 90th-centile response (s)."""


def published_arp(
    path: Path | None = None, *, month: tuple[int, int] = AMBSYS_MONTH
) -> dict[str, dict[str, float]]:
    """LAS's published mean and 90th-centile response (s) per ARP category, from the bundled AmbSYS extract."""
    path = path or bundled_path("stats", "ambsys_las_england_selected_months.csv")
    table = pd.read_csv(path)
    row = table[(table["org_code"] == "RRU") & (table["year"] == month[0]) & (table["month"] == month[1])]
    if row.empty:
        msg = f"{path.name}: no LAS (RRU) row for {month[0]}-{month[1]:02d}"
        raise DataError(msg)
    r = row.iloc[0]
    return {arp: {"mean_s": float(r[m]), "p90_s": float(r[p])} for arp, (m, p) in _AMBSYS_COLUMNS.items()}


def waiting_calls_by_hour(ds: Dataset) -> list[float]:
    """The stack: calls answered but not yet sent a vehicle, averaged over every minute of each hour of day.

    London local hours 0-23. A call counts from its answer to its first dispatch; one never sent a vehicle (hear
    and treat, or the data ends first) does not count: the record cannot say how long it waited.
    """
    first = first_sent(ds.responses).set_index("incident_id")["dispatch_time"]
    inc = ds.incidents.assign(sent=ds.incidents["incident_id"].map(first)).dropna(subset=["sent"])
    if inc.empty:
        return [0.0] * 24
    minutes = pd.date_range(inc["call_time"].min().floor("h"), inc["sent"].max().ceil("h"), freq="min")
    waiting = calls_waiting(inc["call_time"], inc["sent"], minutes)
    hour = minutes.tz_convert(LONDON_TZ).hour
    by_hour = pd.Series(waiting, index=hour).groupby(level=0).mean().reindex(range(24), fill_value=0.0)
    return [float(x) for x in by_hour]


def pooled_summary(times: pd.DataFrame, categories: tuple[str, ...]) -> ResponseSummary:
    """Mean, p90 and share within target of several categories together, each call against its own target.

    ``target_s`` is the first category's (the pooled share is not against one target).
    """
    rows = times[times["category"].isin(categories)]
    targets = rows["category"].map(lambda c: TARGET_S[Category(c)])
    s = ResponseSummary.of(rows["response_s"], TARGET_S[Category(categories[0])])
    ok = np.isfinite(rows["response_s"].to_numpy(float))
    within = float((rows["response_s"][ok] <= targets[ok]).mean()) if ok.any() else float("nan")
    return ResponseSummary(s.n, s.mean_s, s.p90_s, within, s.target_s)


TRANSPORT_TARGET_S = 19 * 60
"""The 2016 standard: a transport-capable vehicle within 19 minutes (of the clock start) for 95% of Category A."""


def transport_within(
    ds: Dataset, target_s: float = TRANSPORT_TARGET_S, times: pd.DataFrame | None = None
) -> float:
    """Share of attended Category A incidents whose first ambulance (AEU) arrived within ``target_s`` of the clock.

    An attended incident no ambulance reached (a car alone) counts as missed, as the standard counts it.
    ``times`` is ``response_times(ds)`` when the caller has it already (a year's takes a while).
    """
    times = (response_times(ds) if times is None else times).set_index("incident_id")
    cat_a = times[times["category"].isin(list(CATEGORY_A)) & times["first_arrival"].notna()]
    r = ds.responses
    aeu = r[(r["vehicle_type"] == "AEU") & r["arrival_time"].notna()]
    first_aeu = aeu.groupby("incident_id")["arrival_time"].min().reindex(cat_a.index)
    if cat_a.empty:
        return float("nan")
    within = (first_aeu - cat_a["clock_start"]).dt.total_seconds() <= target_s
    return float(within.mean())


def utilisation(ds: Dataset) -> dict[str, float] | None:
    """Busy hours over staffed hours of each vehicle type (None without a ``shifts`` table to count staffing by).

    Busy: dispatch to clear of every response (to the stand-down of one diverted); staffed: the shifts a crew
    logged on to. A meal break is neither busy nor taken off the staffed hours.
    """
    if ds.shifts is None:
        return None
    vtype = ds.vehicles.set_index("vehicle_id")["vehicle_type"]
    on = ds.shifts[ds.shifts["logged_on"].astype(bool)]
    staffed = (
        ((on["end_time"] - on["start_time"]).dt.total_seconds()).groupby(on["vehicle_id"].map(vtype)).sum()
    )
    r = ds.responses
    busy = ((r["clear_time"] - r["dispatch_time"]).dt.total_seconds()).groupby(r["vehicle_type"]).sum()
    return {str(k): float(busy.get(k, 0.0) / staffed[k]) for k in staffed.index if staffed[k] > 0}


def reap_level_at(ds: Dataset, at: pd.DatetimeIndex) -> npt.NDArray[np.float64] | None:
    """The REAP level in force at each time of ``at`` (1 before the first declared; None without the table)."""
    table = ds.escalation
    if table is None or table.empty:
        return None
    order = table.sort_values("start_time", kind="stable")
    k = np.searchsorted(epoch_ns(order["start_time"]), at.as_unit("ns").asi8, side="right") - 1
    return np.where(k >= 0, order["level"].to_numpy(float)[np.maximum(k, 0)], 1.0)


def reap_level_by_hour(ds: Dataset) -> list[float] | None:
    """The REAP level in force, averaged over every minute of each London hour of day (None without the table)."""
    calls = ds.incidents["call_time"]
    minutes = pd.date_range(calls.min().floor("h"), calls.max().ceil("h"), freq="min")
    level = reap_level_at(ds, minutes)
    if level is None:
        return None
    by_hour = pd.Series(level, index=minutes.tz_convert(LONDON_TZ).hour).groupby(level=0).mean()
    return [float(x) for x in by_hour.reindex(range(24), fill_value=1.0)]


def _target(name: str, published: float | None, value: float | None, source: str) -> dict[str, Any]:
    """One target's row: ``residual`` is the data set's value less the published one, ``relative`` over it."""
    residual = None if published is None or value is None or pd.isna(value) else float(value) - published
    relative = None if residual is None or not published else residual / published
    return {
        "target": name,
        "published": published,
        "synthetic": value,
        "residual": residual,
        "relative": relative,
        "source": source,
    }


def calibration_targets(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """Each figure the synthetic world is calibrated to: its published value, the data set's, and the residual.

    ``doc`` is :func:`calibration_document`'s (without ``targets``); a figure with no published value is
    reported, not fitted (its ``published`` and ``residual`` are None).
    """
    cats = doc["categories"]

    def published(key: str, name: str, value: float) -> dict[str, Any]:
        return _target(name, *PUBLISHED[key][:1], value, PUBLISHED[key][1])

    out = [
        published("cat_a_within_8", "Category A within 8 min", cats["A"]["within_target"]),
        _target(
            "transport-capable within 19 min",
            0.95,
            doc["transport_within_19min_share"],
            "the 2016 standard, 95% (REFERENCES.md); LAS's own 2016 share is not in the sources",
        ),
        published("responses_per_incident", "responses per incident", doc["responses_per_incident"]),
    ]
    for group in ("green1", "green2-3", "green3", "green4"):
        pub = cats.get(group, {}).get("published")
        if pub is None:
            continue
        for stat in ("mean_s",) if group == "green3" else ("mean_s", "p90_s"):
            source = f"{pub['source']}, {pub['proxy']} (a proxy)"
            out.append(_target(f"{group} {stat}", pub[stat], cats[group][stat], source))
    for vtype, u in (doc["utilisation"] or {}).items():
        out.append(_target(f"{vtype} utilisation", None, u, "not published for 2016: reported, not fitted"))
    out.append(
        _target(
            "Category A first unit the nearest available",
            None,
            doc["first_unit_nearest_share"],
            "the simulation's ground truth (synthetic data only); the dispatcher errors behind the rest are "
            "assumptions (core/data/synth/dispatcher.json)",
        )
    )
    return out


def calibration_document(ds: Dataset) -> dict[str, Any]:
    """The report as ``--json`` writes it: totals, every category beside its published proxy, the stack by hour.

    ``{"incidents_per_day", "responses_per_incident", "dispatches_per_incident", "categories": {"red1": {"n",
    "mean_s", "p90_s", "within_target", "target_s", "published": {"proxy", "mean_s", "p90_s", "source"}}, ...},
    "waiting_calls_by_hour": [24 values]}``; ``"A"`` is Category A (red1 + red2) and ``"green2-3"`` the two
    categories set beside C3 together; responses are the vehicles that
    reached the scene, dispatches include those stood down on the way.
    """
    n_days = max(len(ds.days()), 1)
    published = published_arp()
    source = f"AmbSYS, LAS {AMBSYS_MONTH[0]}-{AMBSYS_MONTH[1]:02d} (OGL v3)"
    categories: dict[str, Any] = {}
    times = response_times(ds)
    summaries = summarise(times)
    summaries["green2-3"] = pooled_summary(times, ("green2", "green3"))
    for cat, s in summaries.items():
        proxy = AMBSYS_PROXY.get(cat)
        categories[cat] = {
            "n": s.n,
            "mean_s": s.mean_s,
            "p90_s": s.p90_s,
            "within_target": s.within_target,
            "target_s": s.target_s,
            "published": None if proxy is None else {"proxy": proxy, **published[proxy], "source": source},
        }
    doc: dict[str, Any] = {
        "data": ds.meta.label,
        "synthetic": ds.meta.synthetic,
        "incidents_per_day": len(ds.incidents) / n_days,
        "responses_per_incident": _arrived(ds) / max(len(ds.incidents), 1),
        "dispatches_per_incident": len(ds.responses) / max(len(ds.incidents), 1),
        "categories": categories,
        "waiting_calls_by_hour": waiting_calls_by_hour(ds),
        "transport_within_19min_share": transport_within(ds, times=times),
        "utilisation": utilisation(ds),
        "reap_level_by_hour": reap_level_by_hour(ds),
        "first_unit_nearest_share": ds.meta.extra.get("first_unit_nearest_share"),
        "first_unit_choices": ds.meta.extra.get("first_unit_choices"),
    }
    doc["targets"] = calibration_targets(doc)
    return doc
