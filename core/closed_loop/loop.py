"""Closed loop: the auction dispatching the fleet, against the historical record and the study's independent auction.

On the same calls (one seed: demand and every per-call draw are on their own random streams):

- *historical*: the fleet simulation with the historical-dispatcher model (what the synthetic record holds);
- *independent auction* (the study's method): each Category A call of the historical record evaluated on its own
  (:mod:`core.study.evaluation`), the winner's simulated travel time swapped for the historical vehicle's in that call's
  response time; the chosen vehicle is not taken away from later calls, so this is optimistic;
- *closed-loop auction*: the same fleet simulation with :class:`core.dispatch.policies.AuctionPolicy`: the
  winner becomes
  busy for its whole job cycle, and later calls see the consequences.

Response time is clock start to first arrival (:mod:`core.records.kpis`), Category A. :meth:`ClosedLoopResult.summary`
and :attr:`ClosedLoopResult.dispatches` are what ``bluelight closed-loop --out`` writes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import date

import numpy as np
import pandas as pd

from core.clock import LONDON_TZ
from core.dispatch.batch import BatchRules
from core.dispatch.conveyance import ConveyanceModel
from core.dispatch.coverage import DemandSurface
from core.dispatch.policies import AuctionPolicy
from core.dispatch.relocation import RelocationRules
from core.io.geography import load_geography
from core.records.categories import CATEGORY_A, CATEGORY_A_TARGET_S, TARGET_S, Category
from core.records.incidents import Dataset
from core.records.kpis import ResponseSummary, response_times
from core.routing.engine import RoutingEngine
from core.simulation.model import DECIDED_BY, SimulationResult
from core.simulation.synth.generate import SyntheticWorld, demand_history, generate_world
from core.study.calls import has_bidder
from core.study.evaluation import CallEvaluator

__all__ = [
    "HISTORY_DAYS",
    "LOWER_GROUPS",
    "ClosedLoopResult",
    "demand_surface",
    "dispatches_table",
    "group_summaries",
    "run_closed_loop",
]

HISTORY_DAYS = 7
"""Days of calls before the run that the live coverage factor and move-up know of (every hour of the week)."""
LOWER_GROUPS = {"green1": ("green1",), "green2-3": ("green2", "green3"), "green4": ("green4",)}
"""The lower categories as the calibration groups them (AmbSYS C2, C3 and C4)."""


@dataclass(frozen=True)
class ClosedLoopResult:
    """Category A response-time summaries of the three ways of dispatching the same calls."""

    historical: ResponseSummary
    independent: ResponseSummary
    closed_loop: ResponseSummary
    historical_data: Dataset
    closed_loop_data: Dataset
    dispatches: pd.DataFrame
    """The closed loop's every dispatch and how it was decided (:func:`dispatches_table`)."""
    factor_means: dict[str, float]
    """Each bid factor's mean over every bid of the closed loop (one-call auctions and epochs), in its own unit."""
    factor_bids: dict[str, int]
    """How many bids each mean is over."""
    driving_s: tuple[float, float]
    """Total simulated driving, historical and closed loop, seconds."""

    def summary(self) -> dict[str, object]:
        """KPIs per category group of the three ways, epochs, relocations, bid factors and driving.

        Plain data; an undefined figure is NaN (``bluelight.export.write_json`` writes it as null).
        """

        def kpis(s: ResponseSummary) -> dict[str, object]:
            return {
                "n": s.n,
                "mean_s": s.mean_s,
                "p90_s": s.p90_s,
                "within_target": s.within_target,
                "target_s": s.target_s,
            }

        lower = self.lower_categories()
        extra = self.closed_loop_data.meta.extra
        return {
            "kpis": {
                "historical": {"category_a": kpis(self.historical)}
                | {g: kpis(h) for g, (h, _) in lower.items()},
                "independent_auction": {"category_a": kpis(self.independent)},
                "closed_loop": {"category_a": kpis(self.closed_loop)}
                | {g: kpis(c) for g, (_, c) in lower.items()},
            },
            "batches": {
                "total": int(str(extra.get("batches", 0))),
                "with_several_calls": int(str(extra.get("batches_several", 0))),
            },
            "relocations": int(str(extra.get("relocations", 0))),
            "factor_means": self.factor_means,
            "factor_bids": self.factor_bids,
            "movement_s": {"historical": self.driving_s[0], "closed_loop": self.driving_s[1]},
            "dispatches_by": {
                str(k): int(n) for k, n in self.dispatches["decided_by"].value_counts().sort_index().items()
            },
            "unserved_calls": {
                "historical": self.historical_data.meta.extra.get("unserved_calls"),
                "closed_loop": extra.get("unserved_calls"),
            },
        }

    def table(self) -> str:
        """The three summaries as text, then the lower categories' waits, historical beside closed loop."""
        lines = [f"{'Category A':28s} {'n':>7s} {'mean (s)':>9s} {'p90 (s)':>8s} {'within 8 min':>13s}"]
        for name, s in (
            ("historical", self.historical),
            ("independent auction (study)", self.independent),
            ("closed-loop auction", self.closed_loop),
        ):
            lines.append(f"{name:28s} {s.n:7,d} {s.mean_s:9.0f} {s.p90_s:8.0f} {s.within_target:13.1%}")
        lines.append(
            f"{'lower categories':28s} {'n':>7s} {'mean (s)':>9s} {'p90 (s)':>8s} {'within target':>13s}"
        )
        for group, (hist, loop) in self.lower_categories().items():
            for name, s in (("historical", hist), ("closed-loop auction", loop)):
                label = f"{group} {name}"
                lines.append(f"{label:28s} {s.n:7,d} {s.mean_s:9.0f} {s.p90_s:8.0f} {s.within_target:13.1%}")
        extra = self.closed_loop_data.meta.extra
        if "batches" in extra:
            lines.append(
                f"decision epochs: {extra['batches']:,} ({extra['batches_several']:,} with several calls)"
            )
        return "\n".join(lines)

    def lower_categories(self) -> dict[str, tuple[ResponseSummary, ResponseSummary]]:
        """green1, green2-3 and green4: (historical, closed loop) response summaries."""
        hist, loop = group_summaries(self.historical_data), group_summaries(self.closed_loop_data)
        return {group: (hist[group], loop[group]) for group in LOWER_GROUPS}


def group_summaries(ds: Dataset) -> dict[str, ResponseSummary]:
    """Response summaries of Category A (``category_a``) and of each of :data:`LOWER_GROUPS`."""
    t = response_times(ds)
    out = {"category_a": ResponseSummary.of(_category_a(t)["response_s"], CATEGORY_A_TARGET_S)}
    for group, cats in LOWER_GROUPS.items():
        out[group] = ResponseSummary.of(
            t.loc[t["category"].isin(cats), "response_s"], TARGET_S[Category(cats[0])]
        )
    return out


def dispatches_table(world: SyntheticWorld, epoch: pd.Timestamp, policy: AuctionPolicy) -> pd.DataFrame:
    """One row per dispatch of ``world`` (time 0 at ``epoch``): who went where, decided how, for what bid.

    ``decided_by`` is one of :data:`core.simulation.model.DECIDED_BY`; ``batch`` the decision epoch (null outside one);
    ``bid_s`` the winning bid (seconds-equivalent) and ``bids`` how many bids there were (an epoch's: the
    ambulances routed to the call), for the dispatches an auction decided; null for the stack's and diversions'.
    """
    rows, data = world.simulation.responses, world.data
    chosen = pd.DataFrame(
        policy.decisions, columns=["call", "vehicle", "dispatch_s", "policy_bid", "policy_bids"]
    )
    rows = rows.merge(chosen, on=["call", "vehicle", "dispatch_s"], how="left", validate="many_to_one")
    by_policy = rows["decided_by"] == DECIDED_BY.index("policy")
    bids = rows["n_bids"].where(~by_policy, rows["policy_bids"])
    out = pd.DataFrame(
        {
            "incident_id": data.incidents["incident_id"].to_numpy(object)[rows["call"].to_numpy()],
            "vehicle_id": data.vehicles["vehicle_id"].to_numpy(object)[rows["vehicle"].to_numpy()],
            "dispatch_time": epoch + pd.to_timedelta(np.round(rows["dispatch_s"].to_numpy(float)), unit="s"),
            "decided_by": np.asarray(DECIDED_BY, dtype=object)[rows["decided_by"].to_numpy()],
            "batch": rows["batch"].where(rows["batch"] >= 0).astype("Int64"),  # -1 (no epoch) becomes null
            "bid_s": rows["bid"].where(~by_policy, rows["policy_bid"]),
            "bids": bids.where(bids >= 0).astype("Int64"),
        }
    )
    return out.sort_values(["dispatch_time", "incident_id", "vehicle_id"], ignore_index=True)


def _category_a(times: pd.DataFrame) -> pd.DataFrame:
    return times[times["category"].isin([c.value for c in CATEGORY_A])]


def demand_surface(engine: RoutingEngine, historical: Dataset, *, start: date, seed: int) -> DemandSurface:
    """What the closed loop knows of demand: each day's rates from the days before it.

    Those are the week before the run (:data:`HISTORY_DAYS` of the same seed's calls), then the run's own days.
    """
    before = demand_history(engine, start=start, days=HISTORY_DAYS, seed=seed)
    return DemandSurface(
        pd.concat([before, historical.incidents], ignore_index=True),
        extra_lat=historical.stations["lat"],
        extra_lon=historical.stations["lon"],
    )


def run_closed_loop(
    engine: RoutingEngine,
    *,
    start: date,
    days: int,
    seed: int,
    weights: dict[str, float],
    mechanism: str = "ssi",
    conveyance: ConveyanceModel | None = None,
    batch: BatchRules | None = None,
    relocation: RelocationRules | None = None,
) -> ClosedLoopResult:
    """Simulate ``days`` from ``start`` twice (historical dispatcher, auction) and evaluate the independent auction.

    With ``conveyance`` the closed-loop run also lets hospitals bid for each conveyed patient; with ``batch`` its
    waiting ambulance requests are auctioned together at decision epochs (:mod:`core.dispatch.batch`, whose
    mechanism then allocates them with the same ``weights``; single new calls still go by ``mechanism``'s
    one-call auction). ``relocation``
    says where the closed loop's idle ambulances wait (:mod:`core.dispatch.relocation`; move-up weighs the demand of the
    days before).
    """
    if batch is not None:  # the epochs bid with the same weights as the one-call auction
        batch = dataclasses.replace(batch, weights=tuple(weights.items()))
    hist_world = generate_world(engine, start=start, days=days, seed=seed)
    historical = hist_world.data
    live = weights.get("coverage_loss", 0.0) > 0 or (relocation is not None and relocation.moves)
    demand = demand_surface(engine, historical, start=start, seed=seed) if live else None
    epoch = pd.Timestamp(start.isoformat(), tz=LONDON_TZ).tz_convert("UTC")
    policy = AuctionPolicy(
        engine, weights, mechanism=mechanism, ccg_codes=load_geography().ccg_codes, demand=demand, epoch=epoch
    )
    world = generate_world(
        engine,
        start=start,
        days=days,
        seed=seed,
        policy=policy,
        conveyance=conveyance,
        batch=batch,
        relocation=relocation,
        demand=demand,
    )
    means, counts = _factor_means(policy, world.simulation)
    auction = dataclasses.replace(
        world.data,
        meta=dataclasses.replace(
            world.data.meta,
            name=world.data.meta.name
            + f", closed-loop auction ({mechanism}"
            + ("" if batch is None else f"; {batch.mechanism} every {batch.every_s:g} s")
            + ")",
        ),
    )
    hist_times = _category_a(response_times(historical)).set_index("incident_id")
    evaluator = CallEvaluator(historical, engine, mechanism=mechanism, weights=weights)
    evals = evaluator.evaluate_many(hist_times.index.tolist()).set_index("incident_id")
    swap = np.where(has_bidder(evals), evals["winner_travel_s"] - evals["historical_travel_s"], 0.0)
    independent = hist_times["response_s"] + pd.Series(swap, index=evals.index).reindex(
        hist_times.index
    ).fillna(0.0)
    return ClosedLoopResult(
        historical=ResponseSummary.of(hist_times["response_s"], CATEGORY_A_TARGET_S),
        independent=ResponseSummary.of(independent, CATEGORY_A_TARGET_S),
        closed_loop=ResponseSummary.of(
            _category_a(response_times(auction))["response_s"], CATEGORY_A_TARGET_S
        ),
        historical_data=historical,
        closed_loop_data=auction,
        dispatches=dispatches_table(world, epoch, policy),
        factor_means=means,
        factor_bids=counts,
        driving_s=(hist_world.simulation.driving_s, world.simulation.driving_s),
    )


def _factor_means(policy: AuctionPolicy, sim: SimulationResult) -> tuple[dict[str, float], dict[str, int]]:
    """Each factor's mean over the one-call auctions' bids and the epochs' together; how many bids it is over.

    Epochs also bid stack priority; the other factors are summed over their bids only where weighted.
    """
    sums, counts = dict(policy.factor_sums), dict(policy.factor_counts)
    for name, total in sim.epoch_factor_sums.items():
        sums[name] = sums.get(name, 0.0) + total
        counts[name] = counts.get(name, 0) + sim.epoch_bids
    return {k: sums[k] / counts[k] if counts[k] else float("nan") for k in sums}, counts
