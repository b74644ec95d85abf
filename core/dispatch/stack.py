"""The stack: how calls waiting for a vehicle are served, as documented rules the fleet simulation follows.

A control room keeps the calls it cannot yet send a vehicle to on a *stack*, most urgent first. The rules here are
the simulation's model of that; every value is a setting (``stack`` in ``core/data/synth/london_2016.json``, each
marked there as sourced or assumed):

1. **Order.** Waiting calls are ranked by priority (the category's rank, red1 first), then by how long they have
   waited (:func:`stack_order`).
2. **Offer.** A vehicle that becomes free (clears a job, starts its shift, ends its break) is offered the stack:
   it takes the first call in that order that lies within the call's *reach* (``reach_m``, straight line from
   where the vehicle is). An ambulance that can reach none takes the nearest waiting call instead, so that no
   call starves while ambulances stand idle (the documented exception to rule 1). A new call is offered the idle
   vehicles nearest it, at any distance. A fast-response car takes only calls of priority ``fru_up_to`` or better
   that have no unit yet, and only within reach (a car cannot convey); such a call that finds no ambulance is
   sent an idle car at once. With ``cars_lower_if_no_category_a`` a car may also take (or be sent at once to) a
   less urgent call that has no unit yet and found no idle ambulance, within reach, but only while no call of
   priority ``fru_up_to`` or better waits on the stack: cars are kept for Category A. Since a vehicle goes idle
   only when the stack holds nothing it may take, a new call finding an idle vehicle never jumps a more urgent
   call that vehicle could serve.
3. **Diversion.** A call of priority ``divert_up_to`` or better that finds no idle ambulance may take one that is
   on its way to (not yet at) a call of priority ``divert_from`` or worse, and strictly less urgent than itself:
   the nearest within its reach. That vehicle is stood down (the record shows it dispatched, no arrival) and, free
   again, is offered the stack; the call it left goes back on the stack in its old place. Diversion only ever moves
   a vehicle to a more urgent call.
4. **Welfare callback.** A call of priority ``welfare_from`` or worse still waiting ``welfare_after_s`` after it
   became ready gets a callback, and another every ``welfare_every_s``: with probability
   ``welfare_cancel_share`` the caller no longer needs an ambulance (the call leaves the stack, unserved, like
   hear-and-treat); with ``welfare_upgrade_share`` it is re-triaged one priority up (its recorded category stays
   as first triaged: the upgrade changes only its place on the stack); otherwise it waits on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from core.errors import ConfigError

__all__ = ["PRIORITY", "StackRules", "stack_order", "stack_pick"]

PRIORITY = {"red1": 0, "red2": 1, "green1": 2, "green2": 3, "green3": 4, "green4": 5}
"""The stack order of the categories: lower first."""

_NEVER = len(PRIORITY)
"""A priority no call has: ``divert_up_to = -1`` or ``welfare_from = _NEVER`` switch a rule off."""


@dataclass(frozen=True)
class StackRules:
    """The stack's settings (module docstring); priorities are :data:`PRIORITY` ranks."""

    reach_m: tuple[float, ...] = (math.inf,) * len(PRIORITY)
    """Per priority: how far (straight line) a freed vehicle looks for a call of that priority."""
    fru_up_to: int = PRIORITY["red2"]
    divert_up_to: int = -1
    """Calls this urgent or more may divert an ambulance; -1: no diversion."""
    divert_from: int = _NEVER
    welfare_from: int = _NEVER
    welfare_after_s: float = 3600.0
    welfare_every_s: float = 3600.0
    welfare_cancel_share: float = 0.0
    welfare_upgrade_share: float = 0.0
    cars_lower_if_no_category_a: bool = False
    """Cars are kept for calls of priority ``fru_up_to`` or better; with this, a car may take a less urgent call
    that found no idle ambulance, but only while no call that urgent waits on the stack (rule 2)."""

    def __post_init__(self) -> None:
        if len(self.reach_m) != len(PRIORITY) or any(not r > 0 for r in self.reach_m):
            msg = f"stack reach: one positive distance per category ({len(PRIORITY)}), not {self.reach_m}"
            raise ConfigError(msg)
        if self.welfare_after_s <= 0 or self.welfare_every_s <= 0:
            msg = "stack welfare callbacks: the times must be positive"
            raise ConfigError(msg)
        if not (
            self.welfare_cancel_share >= 0
            and self.welfare_upgrade_share >= 0
            and self.welfare_cancel_share + self.welfare_upgrade_share <= 1
        ):
            msg = (
                "stack welfare callbacks: the cancel and upgrade shares lie in [0, 1] and add up to at most 1"
            )
            raise ConfigError(msg)

    @cached_property
    def reach_by_priority(self) -> npt.NDArray[np.float64]:
        """``reach_m`` as an array, indexed by priority (read on every offer of the stack)."""
        return np.asarray(self.reach_m, dtype=float)

    def may_divert(self, urgent: int, current: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """Whether a call of priority ``urgent`` may take an ambulance heading to calls of priority ``current``."""
        return np.asarray((urgent <= self.divert_up_to) & (current >= self.divert_from) & (current > urgent))


def stack_order(priority: npt.ArrayLike, ready_s: npt.ArrayLike) -> npt.NDArray[np.intp]:
    """Positions of waiting calls in stack order: most urgent first, then longest waiting, then first queued."""
    return np.lexsort((np.asarray(ready_s, dtype=float), np.asarray(priority)))


def stack_pick(
    priority: npt.NDArray[np.int64],
    ready_s: npt.NDArray[np.float64],
    distance_m: npt.NDArray[np.float64],
    rules: StackRules,
    *,
    eligible: npt.NDArray[np.bool_] | None = None,
    nearest_if_none: bool = True,
) -> int | None:
    """Position of the waiting call a freed vehicle takes (rule 2), or None.

    ``distance_m`` is from the vehicle to each waiting call; ``eligible`` masks the calls it may take at all.
    """
    within = distance_m <= rules.reach_by_priority[priority]
    near = (within if eligible is None else eligible & within).nonzero()[0]
    if near.size:  # the first of them in stack order, as stack_order(...)[0] without the sort
        p = priority[near]
        best = near[p == p.min()]
        return int(best[ready_s[best].argmin()])
    ok = np.ones(len(priority), dtype=bool) if eligible is None else eligible
    if nearest_if_none and ok.any():
        far = ok.nonzero()[0]
        return int(far[distance_m[far].argmin()])
    return None
