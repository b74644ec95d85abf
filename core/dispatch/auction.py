"""The one bid-then-allocate chain: a call's bidders bid, and a mechanism picks one of them.

Every single-call auction in Bluelight runs through :func:`bid_and_allocate`, so they cannot drift apart: the
study's evaluation and the live recommendation (:meth:`core.study.evaluation.CallEvaluator.auction`), the closed
loop's auction policy (:class:`core.dispatch.policies.AuctionPolicy`) and the study's question asked of real fire
dispatches (:func:`core.study.experiments.fastest_station_calls`). A batch of the study's auctions, where travel
time alone weighs, is :func:`core.dispatch.mechanisms.lowest_bids` over the same bids, tested to pick the same.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from core.dispatch.bids import BidContext, Bidders, BidTable, CallInfo, compute_bids
from core.dispatch.mechanisms import Mechanism, TaskCosts, allocate

__all__ = ["bid_and_allocate"]


def bid_and_allocate(
    bidders: Bidders,
    call: CallInfo,
    context: BidContext,
    weights: Mapping[str, float],
    mechanism: Mechanism | str,
    *,
    crow_m: npt.NDArray[np.float64] | None = None,
    historical: int | None = None,
    only: frozenset[str] | None = None,
) -> tuple[BidTable, int | None]:
    """The bidders' bids for the call, and the mechanism's pick (an index into the bidders, or None).

    ``crow_m`` is each bidder's straight-line distance, for the ``closest`` baseline; ``historical`` the bidder the
    dispatcher sent (-1: none among them), for the ``historical`` baseline; ``only`` the factors to compute
    (:func:`core.dispatch.bids.compute_bids`: the others are 0).
    """
    table = compute_bids(bidders, call, context, weights, only=only)
    costs = TaskCosts(
        start=table.bids[:, None],
        crow_m=None if crow_m is None else crow_m[:, None],
        historical=None if historical is None else [historical],
    )
    return table, allocate(mechanism, costs).winner[0]
