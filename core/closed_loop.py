"""Closed loop: the auction dispatching the fleet, against the historical record and the study's independent auction.

On the same calls (one seed: demand and every per-call draw are on their own random streams):

- *historical*: the fleet simulation with the historical-dispatcher model (what the synthetic record holds);
- *independent auction* (the study's method): each Category A call of the historical record evaluated on its own
  (:mod:`core.evaluation`), the winner's simulated travel time swapped for the historical vehicle's in that call's
  response time; the chosen vehicle is not taken away from later calls, so this is optimistic;
- *closed-loop auction*: the same fleet simulation with :class:`core.dispatchers.AuctionPolicy`: the winner becomes
  busy for its whole job cycle, and later calls see the consequences.

Response time is clock start to first arrival (:mod:`core.kpis`), Category A.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import date

import numpy as np
import pandas as pd

from core.auctions.conveyance import ConveyanceModel
from core.categories import CATEGORY_A, CATEGORY_A_TARGET_S
from core.dispatchers import AuctionPolicy
from core.evaluation import CallEvaluator, has_bidder
from core.incidents import Dataset
from core.io.geography import load_geography
from core.kpis import ResponseSummary, response_times
from core.routing import RoutingEngine
from core.synth import generate_dataset

__all__ = ["ClosedLoopResult", "run_closed_loop"]


@dataclass(frozen=True)
class ClosedLoopResult:
    """Category A response-time summaries of the three ways of dispatching the same calls."""

    historical: ResponseSummary
    independent: ResponseSummary
    closed_loop: ResponseSummary
    historical_data: Dataset
    closed_loop_data: Dataset

    def table(self) -> str:
        """The three summaries as text."""
        lines = [f"{'Category A':28s} {'n':>7s} {'mean (s)':>9s} {'p90 (s)':>8s} {'within 8 min':>13s}"]
        for name, s in (("historical", self.historical), ("independent auction (study)", self.independent),
                        ("closed-loop auction", self.closed_loop)):  # fmt: skip
            lines.append(f"{name:28s} {s.n:7,d} {s.mean_s:9.0f} {s.p90_s:8.0f} {s.within_target:13.1%}")
        return "\n".join(lines)


def _category_a(times: pd.DataFrame) -> pd.DataFrame:
    return times[times["category"].isin([c.value for c in CATEGORY_A])]


def run_closed_loop(
    engine: RoutingEngine,
    *,
    start: date,
    days: int,
    seed: int,
    weights: dict[str, float],
    mechanism: str = "ssi",
    conveyance: ConveyanceModel | None = None,
) -> ClosedLoopResult:
    """Simulate ``days`` from ``start`` twice (historical dispatcher, auction) and evaluate the independent auction.

    With ``conveyance`` the closed-loop run also lets hospitals bid for each conveyed patient.
    """
    historical = generate_dataset(engine, start=start, days=days, seed=seed)
    policy = AuctionPolicy(engine, weights, mechanism=mechanism, ccg_codes=load_geography().ccg_codes)
    auction = generate_dataset(
        engine, start=start, days=days, seed=seed, policy=policy, conveyance=conveyance
    )
    auction = dataclasses.replace(auction, meta=dataclasses.replace(
        auction.meta, name=auction.meta.name + f", closed-loop auction ({mechanism})"))  # fmt: skip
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
    )
