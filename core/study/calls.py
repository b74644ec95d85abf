"""The calls table: one row an evaluated call, the historical vehicle beside the auction's winner.

:class:`~core.study.evaluation.CallEvaluator` makes the rows; the results store, the experiments and the pages
read them. Its KPIs compare the two sides over the calls with a bidder, as the study does.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.dispatch import BidTable
from core.records.categories import CATEGORY_A, CATEGORY_A_TARGET_S
from core.records.kpis import ResponseSummary
from core.study.idle import IdlePositions

__all__ = [
    "CALL_COLUMNS",
    "AuctionKPIs",
    "CallEvaluation",
    "auction_kpis",
    "calls_fingerprint",
    "calls_frame",
    "calls_table",
    "category_a_gains",
    "has_bidder",
]


@dataclass(frozen=True)
class CallEvaluation:
    """One call: who was sent, who the auction chose, and both simulated travel times (s)."""

    incident_id: str
    call_time: pd.Timestamp
    category: str
    ccg: str | None
    historical_vehicle: str | None
    historical_travel_s: float
    """The engine's time from the historical vehicle's dispatch location (at its dispatch time) to the call."""
    historical_observed_s: float
    """Its recorded arrival minus dispatch (NaN if it never arrived)."""
    winner_vehicle: str | None
    winner_travel_s: float
    n_bidders: int
    bids: BidTable | None
    idle: IdlePositions | None = None
    """The bidders' estimated positions at the call time, in the order of ``bids``; None where ``bids`` is, without
    the truth (:meth:`~core.study.evaluation.CallEvaluator.evaluate_batch`)."""
    historical_bidder: bool = False
    """Whether the historical vehicle was among the bidders (idle in the neighbourhood by the estimate)."""
    historical_type: str | None = None
    winner_type: str | None = None
    """The two vehicles' types (AEU, FRU): the study's bidders are idle vehicles of any type."""
    oracle: tuple[float, float] | None = None
    """With the truth (SYNTHETIC): the winner's travel time from its true position, and how far (m) its estimated
    position was from it; NaN without a winner."""
    auction_time: pd.Timestamp | None = None
    """When the auction was held: the call time (the study's estimator; None says so too) or, corrected, when the
    historical vehicle was sent."""

    @property
    def different(self) -> bool:
        """Whether the auction chose another vehicle than the dispatcher."""
        return self.winner_vehicle != self.historical_vehicle


CALL_COLUMNS = (
    "incident_id",
    "call_time",
    "category",
    "ccg",
    "historical_vehicle",
    "historical_travel_s",
    "historical_observed_s",
    "winner_vehicle",
    "winner_travel_s",
    "n_bidders",
    "different",
    "historical_bidder",
    "historical_type",
    "winner_type",
)
"""The calls table's columns, in order; with the truth, ``winner_true_travel_s`` and ``winner_position_error_m``
follow (the oracle's, SYNTHETIC)."""


def calls_frame(columns: dict[str, Any], oracle: tuple[Any, Any] | None = None) -> pd.DataFrame:
    """The calls table from its columns (:data:`CALL_COLUMNS`, ``different`` derived here), however they were made.

    The one place a row of the calls table is built: :func:`calls_table` makes the columns from evaluated calls,
    :meth:`~core.study.evaluation.CallEvaluator.evaluate_many` from a batch's arrays.
    """
    different = np.asarray(columns["winner_vehicle"], dtype=object) != np.asarray(
        columns["historical_vehicle"], dtype=object
    )
    table = {name: different if name == "different" else columns[name] for name in CALL_COLUMNS}
    if oracle is not None:
        table["winner_true_travel_s"], table["winner_position_error_m"] = oracle
    return pd.DataFrame(table)


def calls_table(evaluations: Sequence[CallEvaluation]) -> pd.DataFrame:
    """One row per evaluated call: the calls table (:func:`calls_frame`), the oracle's two columns where known."""
    columns = {name: [getattr(e, name) for e in evaluations] for name in CALL_COLUMNS if name != "different"}
    oracle = None
    if any(e.oracle is not None for e in evaluations):
        pairs = [e.oracle or (float("nan"), float("nan")) for e in evaluations]
        oracle = ([p[0] for p in pairs], [p[1] for p in pairs])
    return calls_frame(columns, oracle)


def calls_fingerprint(calls: pd.DataFrame) -> str:
    """A short id of an evaluated calls table's content, order included.

    Times are rounded to the microsecond first, so that a last-bit difference of a platform's trigonometry does not
    change it; any other change of a vehicle, a time or a flag does. A speed-up of the evaluation must keep it.
    """
    rounded = calls.apply(lambda c: c.round(6) if c.dtype.kind == "f" else c)
    digest = hashlib.sha1(",".join(map(str, calls.columns)).encode())
    digest.update(pd.util.hash_pandas_object(rounded, index=False).to_numpy().tobytes())
    return digest.hexdigest()[:16]


def has_bidder(calls: pd.DataFrame) -> pd.Series:
    """Which evaluated calls had at least one idle vehicle in the neighbourhood (only they are compared)."""
    return pd.Series(calls["n_bidders"] > 0)


@dataclass(frozen=True)
class AuctionKPIs:
    """Historical vs auction over evaluated calls: Category A calls with at least one idle bidder, as in the study.

    Response times here are the *simulated* travel times of both vehicles (:mod:`core.study.evaluation`).
    """

    calls: int
    category_a: int
    with_bidder: int
    historical: ResponseSummary
    auction: ResponseSummary
    share_different: float


def category_a_gains(results: pd.DataFrame) -> npt.NDArray[np.float64]:
    """Historical minus auction time (s) of the Category A calls with a bidder and both times finite."""
    cat_a = results[results["category"].isin(list(CATEGORY_A)) & has_bidder(results)]
    gain: npt.NDArray[np.float64] = (cat_a["historical_travel_s"] - cat_a["winner_travel_s"]).to_numpy(float)
    return gain[np.isfinite(gain)]


def auction_kpis(results: pd.DataFrame) -> AuctionKPIs:
    """KPIs of evaluated calls (rows of the calls table, :func:`calls_frame`)."""
    if results.empty:
        empty = ResponseSummary.of(np.zeros(0), CATEGORY_A_TARGET_S)
        return AuctionKPIs(0, 0, 0, empty, empty, float("nan"))
    cat_a = results[results["category"].isin(list(CATEGORY_A))]
    bid = cat_a[has_bidder(cat_a)]
    return AuctionKPIs(
        calls=len(results),
        category_a=len(cat_a),
        with_bidder=len(bid),
        historical=ResponseSummary.of(bid["historical_travel_s"], CATEGORY_A_TARGET_S),
        auction=ResponseSummary.of(bid["winner_travel_s"], CATEGORY_A_TARGET_S),
        share_different=float(bid["different"].astype(bool).mean()) if len(bid) else float("nan"),
    )
