"""The one bid-then-allocate chain (core.dispatch.auction): each mechanism sees what it needs of the call's bids."""

from __future__ import annotations

import numpy as np
import pytest

from core.dispatch.auction import bid_and_allocate
from core.dispatch.bids import BidContext, Bidders, CallInfo, compute_bids, read_weights
from core.errors import ConfigError
from core.routing.engine import RoutingEngine


def test_the_study_auction_picks_the_lowest_bid_of_the_bid_table(
    engine: RoutingEngine,
    bidders: Bidders,
    call: CallInfo,
) -> None:
    ctx, weights = BidContext(router=engine.router("blue-light")), read_weights("balanced")
    table, pick = bid_and_allocate(bidders, call, ctx, weights, "ssi")
    np.testing.assert_array_equal(table.bids, compute_bids(bidders, call, ctx, weights).bids)
    assert pick == int(np.argmin(table.bids))


def test_the_baselines_get_the_distances_and_the_historical_bidder(
    engine: RoutingEngine,
    bidders: Bidders,
    call: CallInfo,
) -> None:
    ctx, weights = BidContext(router=engine.router("blue-light")), read_weights("study")
    crow = np.array([900.0, 50.0, 700.0, 300.0])  # not the bids' order: the closest is the second
    assert bid_and_allocate(bidders, call, ctx, weights, "closest", crow_m=crow)[1] == 1
    assert bid_and_allocate(bidders, call, ctx, weights, "historical", historical=3)[1] == 3
    assert bid_and_allocate(bidders, call, ctx, weights, "historical", historical=-1)[1] is None
    with pytest.raises(ConfigError, match="closest"):
        bid_and_allocate(bidders, call, ctx, weights, "closest")  # no distances: a message, not a guess
