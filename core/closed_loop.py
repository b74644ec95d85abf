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
from core.batch_dispatch import BatchRules
from core.categories import CATEGORY_A, CATEGORY_A_TARGET_S, TARGET_S, Category
from core.coverage import DemandSurface
from core.dispatchers import AuctionPolicy
from core.errors import ConfigError
from core.evaluation import CallEvaluator, has_bidder
from core.incidents import Dataset
from core.io.geography import load_geography
from core.kpis import ResponseSummary, response_times
from core.profiles import LONDON_TZ
from core.routing import RoutingEngine
from core.synth import generate_dataset

__all__ = ["LOWER_GROUPS", "ClosedLoopResult", "run_closed_loop"]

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

    def table(self) -> str:
        """The three summaries as text, then the lower categories' waits, historical beside closed loop."""
        lines = [f"{'Category A':28s} {'n':>7s} {'mean (s)':>9s} {'p90 (s)':>8s} {'within 8 min':>13s}"]
        for name, s in (("historical", self.historical), ("independent auction (study)", self.independent),
                        ("closed-loop auction", self.closed_loop)):  # fmt: skip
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
        hist, loop = (response_times(d) for d in (self.historical_data, self.closed_loop_data))

        def of(t: pd.DataFrame, cats: tuple[str, ...]) -> ResponseSummary:
            return ResponseSummary.of(
                t.loc[t["category"].isin(cats), "response_s"], TARGET_S[Category(cats[0])]
            )

        return {group: (of(hist, cats), of(loop, cats)) for group, cats in LOWER_GROUPS.items()}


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
    batch: BatchRules | None = None,
) -> ClosedLoopResult:
    """Simulate ``days`` from ``start`` twice (historical dispatcher, auction) and evaluate the independent auction.

    With ``conveyance`` the closed-loop run also lets hospitals bid for each conveyed patient; with ``batch`` its
    waiting ambulance requests are auctioned together at decision epochs (:mod:`core.batch_dispatch`, whose
    mechanism then allocates them; single new calls still go by ``mechanism``'s one-call auction).
    """
    if batch is not None:
        others = sorted(k for k, w in weights.items() if k != "travel_time" and w > 0)
        if others:  # said, not silently ignored
            msg = (f"decision epochs bid travel time plus stack priority only; weights for {', '.join(others)} are "
                   f"not used there yet: use the study weights with --batch-s")  # fmt: skip
            raise ConfigError(msg)
    historical = generate_dataset(engine, start=start, days=days, seed=seed)
    # the same calls' history: each day's rates come from the days before it (core.coverage)
    demand = DemandSurface.of(historical) if weights.get("coverage_loss", 0.0) > 0 else None
    policy = AuctionPolicy(
        engine,
        weights,
        mechanism=mechanism,
        ccg_codes=load_geography().ccg_codes,
        demand=demand,
        epoch=pd.Timestamp(start.isoformat(), tz=LONDON_TZ).tz_convert("UTC"),
    )
    auction = generate_dataset(
        engine, start=start, days=days, seed=seed, policy=policy, conveyance=conveyance, batch=batch
    )
    auction = dataclasses.replace(auction, meta=dataclasses.replace(
        auction.meta, name=auction.meta.name + f", closed-loop auction ({mechanism}"
        + ("" if batch is None else f"; {batch.mechanism} every {batch.every_s:g} s") + ")"))  # fmt: skip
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
