"""The study's experiments: conditions, sampling, evaluation, statistics and results tables.

A condition is a period × a place: ``1M`` (January), ``12M`` (the whole year), or ``1W`` (the first week of the
data set, for quick runs on the demo), × ``1C`` (one CCG, Haringey as in the study) or ``nC`` (all CCGs). The
study sampled 100 Category A calls per condition; ``sample=None`` evaluates every Category A call in range.

:func:`benchmark_engines` is the study's engine benchmark: random Category A journeys (the first responder's
recorded dispatch location and time to the incident), the observed travel time beside each engine's estimate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from datetime import date, timedelta
from typing import Any

import numpy as np
import pandas as pd

from core.clock import LONDON_TZ
from core.dispatch.auction import bid_and_allocate
from core.dispatch.bids import BidContext, Bidders, CallInfo, read_weights
from core.errors import DataError
from core.records.categories import CATEGORY_A
from core.records.incidents import Dataset, first_sent
from core.routing.engine import RoutingEngine
from core.study.calls import has_bidder
from core.study.evaluation import CallEvaluator
from core.study.stats import Comparison, bootstrap_mean_ci, compare, wasserstein

__all__ = [
    "CONDITIONS",
    "LFB_CONDITION",
    "LFB_NAMES",
    "LFB_WHAT",
    "Condition",
    "EngineBenchmark",
    "ExperimentResult",
    "benchmark_engines",
    "calls_in",
    "category_a_ids",
    "distribution",
    "experiment_calls",
    "experiment_result",
    "fastest_station_calls",
    "gain_part",
    "own_ground_split",
    "run_experiment",
    "share_text",
]

LFB_CONDITION = "LFB-2009"
"""The condition name of the study's question asked of real LFB dispatches (:func:`fastest_station_calls`)."""

LFB_WHAT = "dwelling fires (REAL DATA, LFB 2009)"
"""How results on the bundled LFB records describe their calls."""

LFB_NAMES = ("first pump's station", "fastest station")
"""What the historical and the auction's choice are, for fires (figure legends)."""

STUDY_CCG = "haringey"
"""The one CCG of the study's 1C conditions."""


@dataclass(frozen=True)
class Condition:
    """A period and a place."""

    name: str
    period: str
    one_ccg: bool

    def days(self, ds: Dataset) -> tuple[date, date]:
        """First and last London date of the period, for this data set's year."""
        first_day = ds.days()[0]
        if self.period == "1W":
            return first_day, first_day + timedelta(days=6)
        year = first_day.year
        if self.period == "1M":
            return date(year, 1, 1), date(year, 1, 31)
        return date(year, 1, 1), date(year, 12, 31)


CONDITIONS = {
    c.name: c
    for c in (
        Condition("1M-1C", "1M", True),
        Condition("12M-1C", "12M", True),
        Condition("1M-nC", "1M", False),
        Condition("12M-nC", "12M", False),
        Condition("1W-1C", "1W", True),
        Condition("1W-nC", "1W", False),
    )
}
"""The study's four conditions, and two one-week ones for the demo data."""


def category_a_ids(ds: Dataset) -> list[str]:
    """Every Category A incident of the data set, in call order."""
    inc = ds.incidents
    cat_a = inc[inc["category"].isin([c.value for c in CATEGORY_A])]
    return cat_a.sort_values("call_time", kind="stable")["incident_id"].tolist()


def calls_in(ds: Dataset, condition: Condition, *, ccg: str = STUDY_CCG) -> pd.DataFrame:
    """The Category A incidents of the condition's period (and CCG), in time order.

    Raises
    ------
    DataError
        If the data set lacks days of the period (saying how to generate them).
    """
    first, last = condition.days(ds)
    ds.require_days(first, last, what=f"condition {condition.name}")
    inc = ds.incidents
    local_day = inc["call_time"].dt.tz_convert(LONDON_TZ).dt.date
    keep = inc["category"].isin([c.value for c in CATEGORY_A]) & (local_day >= first) & (local_day <= last)
    if condition.one_ccg:
        keep &= inc["ccg"] == ccg
    return pd.DataFrame(inc[keep].sort_values("call_time", kind="stable"))


@dataclass(frozen=True)
class ExperimentResult:
    """An experiment's per-call table and its summary."""

    condition: str
    engine: str
    mechanism: str
    seed: int
    calls: pd.DataFrame
    """One row per evaluated call (:meth:`~core.study.evaluation.CallEvaluator.evaluate_many` columns)."""
    comparison: Comparison
    """Historical vs auction travel times, over calls where the auction had a bidder."""
    what: str = "Category A"
    """What the calls are, for the summary ("dwelling fires (REAL DATA, LFB 2009)")."""
    unit: str = "vehicle"
    """What bids for a call, for the summary ("station" when stations bid for fires)."""

    @property
    def share_different(self) -> float:
        """Share of calls (with a bidder) where the auction chose another vehicle."""
        with_bidder = self.calls[has_bidder(self.calls)]
        return float(with_bidder["different"].mean()) if len(with_bidder) else float("nan")

    @property
    def share_without_bidders(self) -> float:
        """Share of calls with no idle vehicle in the neighbourhood."""
        return float((self.calls["n_bidders"] == 0).mean()) if len(self.calls) else float("nan")

    def figures(self) -> dict[str, Any]:
        """Every figure of the result, as ``summary.json``, the experiments page and scripts read them.

        Calls without a bidder keep their historical vehicle, so ``all_calls_mean_difference_s`` counts them with
        zero gain; the gain is also split between calls where the historical vehicle was itself a bidder (a
        better choice among the same vehicles) and calls where it was not (the estimate put it elsewhere).
        """
        calls, c = self.calls, self.comparison
        bid = has_bidder(calls)
        gain = (calls["historical_travel_s"] - calls["winner_travel_s"]).where(bid, 0.0)
        known = np.isfinite(gain.to_numpy(float))
        among = (
            calls["historical_bidder"].astype(bool)
            if "historical_bidder" in calls
            else pd.Series(False, index=calls.index)
        )
        compared = gain[bid & known]

        return {
            "calls": len(calls),
            "n_with_bidders": int(bid.sum()),
            "n_without_bidders": int((~bid).sum()),
            "without_bidders_historical_mean_s": _mean(calls.loc[~bid, "historical_travel_s"]),
            "share_without_bidders": self.share_without_bidders,
            "share_different": self.share_different,
            "all_calls_mean_difference_s": float(gain[known].mean()) if known.any() else _NAN,
            "historical_among_bidders_share": float(among[bid].mean()) if bid.any() else _NAN,
            "gain_historical_bidder": gain_part(compared, among),
            "gain_historical_not_bidder": gain_part(compared, ~among),
            **self._type_split(),
            **asdict(c),
            "mean_difference_s": c.mean_difference_s,
            **self.oracle_figures(),
        }

    def _type_split(self) -> dict[str, Any]:
        """The gain split by whether the winner has the historical vehicle's type (a car for an ambulance, say)."""
        if "winner_type" not in self.calls:
            return {}
        gain = self.compared_gain()
        c = self.calls.set_index("incident_id").loc[gain.index]
        same = pd.Series((c["historical_type"] == c["winner_type"]).to_numpy(bool), index=gain.index)
        return {"gain_same_type": gain_part(gain, same), "gain_other_type": gain_part(gain, ~same)}

    def compared_gain(self) -> pd.Series:
        """Historical minus auction time (s) of each compared call, by incident id.

        Compared: a bidder, a historical vehicle, both times finite.
        """
        c = self.calls[has_bidder(self.calls) & self.calls["historical_vehicle"].notna()]
        gain = pd.Series(
            (c["historical_travel_s"] - c["winner_travel_s"]).to_numpy(float), index=c["incident_id"]
        )
        return pd.Series(gain[np.isfinite(gain.to_numpy())])

    def oracle_figures(self) -> dict[str, Any]:
        """With the simulation's truth (SYNTHETIC; else empty): the winner timed from where it really was.

        ``estimation_bias_s`` is the mean of (true-position time - estimated-position time) of the winner over the
        compared calls, with its bootstrap CI: how much the estimate flatters the auction. ``oracle_mean_difference_s``
        is the gain left when the winner is timed from its true position; ``winner_position_error_m`` the
        distribution of the winner's estimated-position error.
        """
        calls = self.calls
        if "winner_true_travel_s" not in calls:
            return {}
        ok = has_bidder(calls) & calls["historical_vehicle"].notna()
        est, true = (
            calls.loc[ok, "winner_travel_s"].to_numpy(float),
            calls.loc[ok, "winner_true_travel_s"].to_numpy(float),
        )
        hist = calls.loc[ok, "historical_travel_s"].to_numpy(float)
        finite = np.isfinite(est) & np.isfinite(true) & np.isfinite(hist)
        bias, gain = (true - est)[finite], (hist - true)[finite]
        return {
            "oracle_n": int(finite.sum()),
            "winner_true_mean_s": _mean(pd.Series(true[finite])),
            "estimation_bias_s": _mean(pd.Series(bias)),
            "estimation_bias_ci95_s": bootstrap_mean_ci(bias, seed=self.seed),
            "oracle_mean_difference_s": _mean(pd.Series(gain)),
            "oracle_mean_difference_ci95_s": bootstrap_mean_ci(gain, seed=self.seed),
            "winner_position_error_m": distribution(calls.loc[ok, "winner_position_error_m"]),
        }

    def summary(self) -> str:
        """The result as text, in the study's terms, with every call counted."""
        c, f = self.comparison, self.figures()
        among, other = f["gain_historical_bidder"], f["gain_historical_not_bidder"]
        return "\n".join(
            [
                f"condition {self.condition}, engine {self.engine}, mechanism {self.mechanism}, seed {self.seed}",
                f"calls evaluated: {len(self.calls):,} {self.what}; with at least one bidding {self.unit}: "
                f"{f['n_with_bidders']:,}; without: {f['n_without_bidders']:,}"
                + (
                    f" ({self.share_without_bidders:.0%}, historical mean "
                    f"{f['without_bidders_historical_mean_s']:,.0f} s; they keep their vehicle, no gain)"
                    if f["n_without_bidders"]
                    else ""
                ),
                f"mean simulated response (travel) time over the {c.n:,} compared calls: "
                f"historical {c.mean_a_s:,.0f} s, "
                f"auction {c.mean_b_s:,.0f} s; mean difference {c.mean_difference_s:,.1f} s (bootstrap 95% CI "
                f"{c.mean_difference_ci95_s[0]:,.1f} to {c.mean_difference_ci95_s[1]:,.1f}); over all "
                f"{len(self.calls):,} calls {f['all_calls_mean_difference_s']:,.1f} s",
                f"paired two-tailed t-test (primary): t = {c.paired_t:.2f}, p = {c.paired_p:.3g}; Student's pooled "
                f"(the study's): t = {c.student_t:.2f}, p = {c.student_p:.3g}; Welch: t = {c.welch_t:.2f}, "
                f"p = {c.welch_p:.3g}; Wilcoxon signed rank: p = {c.wilcoxon_p:.3g}",
                f"auction chose a different {self.unit}: {self.share_different:.1%}",
                f"historical {self.unit} among the bidders: {f['historical_among_bidders_share']:.0%} of "
                f"compared calls, {share_text(among['share_of_gain'])} of the gain; "
                f"not among them: {share_text(other['share_of_gain'])}",
                *self._type_lines(f),
                *self._oracle_lines(f),
            ]
        )

    @staticmethod
    def _type_lines(f: dict[str, Any]) -> list[str]:
        if "gain_same_type" not in f:
            return []
        same, other = f["gain_same_type"], f["gain_other_type"]
        return [
            f"winner of the historical vehicle's type: {same['n']:,} calls, {same['mean_difference_s']:,.1f} s "
            f"({share_text(same['share_of_gain'])} of the gain); of another type (a car for an ambulance or "
            f"the reverse): {other['n']:,} calls, {other['mean_difference_s']:,.1f} s "
            f"({share_text(other['share_of_gain'])})"
        ]

    @staticmethod
    def _oracle_lines(f: dict[str, Any]) -> list[str]:
        if "estimation_bias_s" not in f:
            return []
        (b0, b1), (g0, g1) = f["estimation_bias_ci95_s"], f["oracle_mean_difference_ci95_s"]
        err = f["winner_position_error_m"]
        return [
            f"oracle (SYNTHETIC truth), {f['oracle_n']:,} calls: the winner timed from where it really was takes "
            f"{f['winner_true_mean_s']:,.0f} s; estimation bias {f['estimation_bias_s']:,.1f} s (95% CI {b0:,.1f} "
            f"to {b1:,.1f}); gain left {f['oracle_mean_difference_s']:,.1f} s (95% CI {g0:,.1f} to {g1:,.1f})",
            f"winner's estimated position off by: median {err['p50']:,.0f} m, p90 {err['p90']:,.0f} m",
        ]


_NAN = float("nan")


def _mean(values: pd.Series) -> float:
    x = values.to_numpy(float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else _NAN


def distribution(values: pd.Series) -> dict[str, float | int]:
    """n, mean and quantiles (p10 … p99) of the finite values: an error distribution as summary.json holds it."""
    x = values.to_numpy(float)
    x = x[np.isfinite(x)]
    qs = {f"p{q}": float(np.percentile(x, q)) if len(x) else _NAN for q in (10, 25, 50, 75, 90, 99)}
    return {"n": len(x), "mean": float(x.mean()) if len(x) else _NAN, **qs}


def share_text(x: float) -> str:
    """A share as a whole percentage, or a dash when there is none."""
    return "–" if not np.isfinite(x) else f"{x:.0%}"


def gain_part(gain: pd.Series, mask: pd.Series) -> dict[str, float | int]:
    """The calls of ``gain`` (s per call) selected by ``mask``: how many, their mean gain, their share of the total."""
    part = gain[mask.reindex(gain.index, fill_value=False)]
    total = float(gain.sum())
    return {
        "n": len(part),
        "mean_difference_s": float(part.mean()) if len(part) else _NAN,
        "share_of_gain": float(part.sum() / total) if total else _NAN,
    }


def experiment_calls(
    ds: Dataset, condition: Condition, *, sample: int | None = 100, seed: int = 0
) -> list[str]:
    """The condition's Category A calls: a seeded sample of ``sample`` (or all when None), in time order."""
    ids = calls_in(ds, condition)["incident_id"].tolist()
    if sample is not None and sample < len(ids):
        rng = np.random.default_rng(seed)
        position = {iid: k for k, iid in enumerate(ids)}  # the pool is in time order
        ids = sorted(rng.choice(ids, size=sample, replace=False).tolist(), key=position.__getitem__)
    return ids


def experiment_result(
    calls: pd.DataFrame,
    condition: str,
    *,
    engine: str,
    mechanism: str,
    seed: int,
    what: str = "Category A",
    unit: str = "vehicle",
) -> ExperimentResult:
    """Compare the two travel times of evaluated calls (wherever they were evaluated: here or in workers)."""
    with_bidder = calls[has_bidder(calls)]
    comparison = compare(with_bidder["historical_travel_s"], with_bidder["winner_travel_s"], seed=seed)
    return ExperimentResult(condition, engine, mechanism, seed, calls, comparison, what, unit)


def run_experiment(
    evaluator: CallEvaluator,
    condition: Condition,
    *,
    sample: int | None = 100,
    seed: int = 0,
    engine: str = "blue-light",
) -> ExperimentResult:
    """Evaluate the condition's Category A calls (a seeded sample, or all) and compare the two travel times.

    Raises
    ------
    DataError
        If the data set has no responses (no historical vehicle to compare with), or no call had a bidder: never a
        result computed from nothing.
    """
    ds = evaluator.ds
    if ds.responses.empty:
        msg = f"{ds.meta.label}: the data set has no responses, so no call has a historical vehicle to compare with"
        raise DataError(msg)
    ids = experiment_calls(ds, condition, sample=sample, seed=seed)
    result = experiment_result(
        evaluator.evaluate_many(ids), condition.name, engine=engine, mechanism=evaluator.mechanism, seed=seed
    )
    if result.comparison.n == 0:
        msg = (
            f"condition {condition.name}: none of the {len(ids):,} calls had an idle vehicle within "
            f"{evaluator.area_km2:g} km² (or a historical vehicle); there is nothing to compare"
        )
        raise DataError(msg)
    return result


@dataclass(frozen=True)
class EngineBenchmark:
    """Observed travel times beside each engine's estimates for the same journeys."""

    journeys: pd.DataFrame
    """``incident_id, observed_s`` and one ``<engine>_s`` column per engine."""

    def rows(self) -> list[tuple[str, float, float]]:
        """(name, mean s, Wasserstein distance from observed) for the observed times and each engine."""
        obs = self.journeys["observed_s"].to_numpy(float)
        out = [("observed", float(np.nanmean(obs)), 0.0)]
        for col in self.journeys.columns:
            if col.endswith("_s") and col != "observed_s":
                est = self.journeys[col].to_numpy(float)
                out.append((col.removesuffix("_s"), float(np.nanmean(est)), wasserstein(obs, est)))
        return out


def benchmark_engines(
    ds: Dataset,
    engine: RoutingEngine,
    *,
    n: int = 2000,
    seed: int = 0,
    profiles: tuple[str, ...] = ("blue-light", "civilian"),
) -> EngineBenchmark:
    """``n`` random Category A journeys of the first responder: recorded arrival - dispatch vs each engine.

    Raises
    ------
    DataError
        If the data set has no Category A response with an arrival time (nothing to benchmark).
    """
    r = first_sent(ds.responses)
    cat = r["incident_id"].map(ds.incidents.set_index("incident_id")["category"])
    r = r[cat.isin([c.value for c in CATEGORY_A]) & r["arrival_time"].notna()]
    if r.empty:
        msg = f"{ds.meta.label}: no Category A response with an arrival time, so no journey to benchmark"
        raise DataError(msg)
    rng = np.random.default_rng(seed)
    pick = r.iloc[np.sort(rng.choice(len(r), size=min(n, len(r)), replace=False))]
    inc = ds.incidents.set_index("incident_id").loc[pick["incident_id"]]
    starts = engine.net.on_road(pick["dispatch_lat"].to_numpy(float), pick["dispatch_lon"].to_numpy(float))
    targets = engine.snap(inc["lat"].to_numpy(float), inc["lon"].to_numpy(float))
    out = {
        "incident_id": pick["incident_id"].to_numpy(),
        "observed_s": (pick["arrival_time"] - pick["dispatch_time"]).dt.total_seconds().to_numpy(),
    }
    when = pick["dispatch_time"].tolist()
    for name in profiles:
        router = engine.router(name)
        out[f"{name}_s"] = np.array(
            [
                router.one_to_one(starts[i], targets[i], depart=when[i].to_pydatetime())
                for i in range(len(pick))
            ]
        )
    return EngineBenchmark(pd.DataFrame(out))


def fastest_station_calls(
    engine: RoutingEngine,
    fires: pd.DataFrame,
    stations: pd.DataFrame,
    *,
    profile: str = "blue-light",
    mechanism: str = "ssi",
    weights: dict[str, float] | None = None,
) -> pd.DataFrame:
    """The study's question asked of real dispatches: was each first pump sent from the fastest station.

    Every station bids for every fire (**all stations are assumed available**: the records say nothing of pump
    availability, so a "different" station may simply have been busy), with the same bids and mechanism as the
    ambulance experiments; the historical station is the one the first pump to arrive was deployed from. Both
    are timed by the same engine from the station to the fire at the call time. ``fires`` and ``stations`` are
    :class:`core.io.lfb.LfbRecords` tables.

    Returns the columns of :meth:`core.study.evaluation.CallEvaluator.evaluate_many` (vehicles are stations) plus
    ``own_ground`` (the first pump came from the station whose ground the fire is in) and ``observed_s``.
    """
    router = engine.router(profile)
    weights = weights if weights is not None else read_weights("study")
    names = stations["name"].tolist()
    position = engine.net.on_road(stations["lat"].to_numpy(float), stations["lon"].to_numpy(float))
    bidders = Bidders(
        vehicle_id=names,
        vehicle_type=["pump"] * len(names),
        position=position,
        home_ccg=[None] * len(names),
        jobs_done=np.zeros(len(names), dtype=np.int64),
    )
    targets = engine.snap(fires["lat"].to_numpy(float), fires["lon"].to_numpy(float))
    index = {n: k for k, n in enumerate(names)}
    ctx = BidContext(router=router)
    when = [t.to_pydatetime() for t in pd.DatetimeIndex(fires["call_time"])]
    first = fires["first_pump_station"].astype(str).tolist()
    hist_travel, winner, winner_travel = [], [], []
    for i, incident in enumerate(fires["incident_id"].astype(str)):
        hist = index[first[i]]
        call = CallInfo(incident, targets[i], when[i], None, 0.0)
        table, pick = bid_and_allocate(bidders, call, ctx, weights, mechanism, historical=hist)
        travel = table.values[:, table.factors.index("travel_time")]
        hist_travel.append(float(travel[hist]))
        winner.append(None if pick is None else names[pick])
        winner_travel.append(float("inf") if pick is None else float(travel[pick]))
    observed = fires["attendance_s"].to_numpy(float)
    return pd.DataFrame(
        {
            "incident_id": fires["incident_id"].astype(str).to_numpy(),
            "call_time": fires["call_time"].to_numpy(),
            "category": "dwelling fire",
            "ccg": None,
            "historical_vehicle": first,
            "historical_travel_s": hist_travel,
            "historical_observed_s": observed,
            "winner_vehicle": winner,
            "winner_travel_s": winner_travel,
            "n_bidders": len(names),
            "different": [w != h for w, h in zip(winner, first, strict=True)],
            "historical_bidder": True,
            "own_ground": (fires["station_ground"].to_numpy() == fires["first_pump_station"].to_numpy()),
            "observed_s": observed,
        }
    )


def own_ground_split(result: ExperimentResult) -> dict[str, ExperimentResult]:
    """The same comparison over fires whose first pump came from their own station's ground, and the others."""
    own = result.calls["own_ground"].astype(bool)
    return {
        part: experiment_result(
            result.calls[mask],
            f"{result.condition} {part}",
            engine=result.engine,
            mechanism=result.mechanism,
            seed=result.seed,
            what=result.what,
            unit=result.unit,
        )
        for part, mask in (("own ground", own), ("outside own ground", ~own))
    }
