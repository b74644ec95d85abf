"""Choosing vehicles: bids, allocation mechanisms, and the rules a dispatcher follows around them.

Owns the bid factors (:mod:`~core.dispatch.bids`), the mechanisms that share one interface (SSI, OSI, PSI, RR
and the baselines; :mod:`~core.dispatch.mechanisms`), conveyance (:mod:`~core.dispatch.conveyance`), batch
decision epochs (:mod:`~core.dispatch.batch`), coverage (:mod:`~core.dispatch.coverage`), move-up
(:mod:`~core.dispatch.relocation`), the stack's rules (:mod:`~core.dispatch.stack`), the dispatch-policy
interface with the vehicle codes (:mod:`~core.dispatch.policy`) and the policies themselves
(:mod:`~core.dispatch.policies`). May import the base modules, :mod:`core.records`, :mod:`core.routing` and
:mod:`core.io`.
"""

from core.dispatch.bids import (
    FACTORS,
    BidContext,
    Bidders,
    BidTable,
    CallInfo,
    check_weights,
    compute_bids,
    read_weights,
)
from core.dispatch.mechanisms import (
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
