"""Market-based dispatch: bids and allocation mechanisms.

Bids are weighted factors with breakdowns; the mechanisms (SSI, OSI, PSI, RR and the baselines) share one
interface, chosen by name.
"""

from core.auctions.bids import (
    FACTORS,
    BidContext,
    Bidders,
    BidTable,
    CallInfo,
    check_weights,
    compute_bids,
    read_weights,
)
from core.auctions.mechanisms import (
    LOWEST_BID_WINS,
    MECHANISMS,
    ONE_CALL_MECHANISMS,
    ONE_CALL_NOTE,
    Allocation,
    Mechanism,
    TaskCosts,
    allocate,
    lowest_bid,
    lowest_bids,
)

__all__ = [
    "FACTORS",
    "LOWEST_BID_WINS",
    "MECHANISMS",
    "ONE_CALL_MECHANISMS",
    "ONE_CALL_NOTE",
    "Allocation",
    "BidContext",
    "BidTable",
    "Bidders",
    "CallInfo",
    "Mechanism",
    "TaskCosts",
    "allocate",
    "check_weights",
    "compute_bids",
    "lowest_bid",
    "lowest_bids",
    "read_weights",
]
