"""Decision epochs: every waiting call auctioned together among the idle ambulances, with one mechanism.

In the closed loop with ``--batch-s N`` the fleet simulation no longer serves the stack by the fixed rule of
:mod:`core.dispatch.stack` (the freed ambulance takes the next call it can reach). Instead, at each *decision
epoch* every AEU request still waiting, old and new, is a task, and every idle ambulance a bidder:

- **When.** Every ``every_s`` simulated seconds; whenever an ambulance becomes free (clears, starts its shift,
  ends its break); and at once for a new call of priority ``immediate_up_to`` or better (Category A by default:
  an 8-minute target does not wait for the next epoch).
- **Bids.** Vehicle ``v``'s bid for call ``t`` is its blue-light travel time from where it is plus
  ``priority_s`` × the call's stack priority (0 for red1, 1 for red2, ... :data:`core.dispatch.stack.PRIORITY`). Urgency
  thus enters through the bid: with the default 900 s a red1 call is preferred to a red2 call unless the red2 one
  is 15 minutes nearer. Only each call's ``candidates`` nearest idle ambulances (straight line) are routed; the
  others bid infinity (never win under a bidding mechanism). With ``weights`` the other bid factors enter as in a
  one-call auction (:mod:`core.dispatch.bids`): travel time times its weight, plus the vehicle's coverage loss
  (calls per hour only it reaches among the idle ambulances, London-wide), its jobs on shift, and 1 when the call
  lies outside its home CCG, each times its weight. Capability is 0 for every ambulance, so it never counts.
- **Allocation.** :func:`core.dispatch.mechanisms.allocate` with capacity 1, the tasks in stack order (most urgent, then
  longest waiting): ``ssi`` awards the lowest (vehicle, call) pair of all, then the next; ``osi`` gives each call
  in stack order its lowest free bidder; ``psi`` gives each call its lowest bidder at once, and a vehicle that
  wins several keeps its lowest bid (the others wait for the next epoch); ``rr`` ignores bids (a baseline);
  ``closest`` gives each call in stack order its nearest free ambulance by straight line.

Fast-response cars are not batched: they are sent by the closed loop's one-call auction as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from core.dispatch.bids import check_weights
from core.dispatch.mechanisms import Mechanism, TaskCosts, allocate
from core.errors import ConfigError

__all__ = ["BATCH_MECHANISMS", "MAX_BATCH_S", "ONE_CALL_EQUIVALENT", "BatchRules", "assign"]

BATCH_MECHANISMS: tuple[str, ...] = (
    Mechanism.SSI.value,
    Mechanism.OSI.value,
    Mechanism.PSI.value,
    Mechanism.RR.value,
    Mechanism.CLOSEST.value,
)
"""The mechanisms a decision epoch can use (``historical`` has no record to follow in a closed loop)."""

ONE_CALL_EQUIVALENT = {Mechanism.OSI.value: "ssi", Mechanism.PSI.value: "ssi", Mechanism.RR.value: "closest"}
"""The one-call mechanism each batch mechanism amounts to when an auction sells a single call
(:data:`core.dispatch.mechanisms.ONE_CALL_NOTE`): the closed loop's new calls and cars go by it."""

MAX_BATCH_S = 3600.0
"""The longest decision epoch accepted: a call waiting an hour for its first auction is no dispatch policy."""


@dataclass(frozen=True)
class BatchRules:
    """How decision epochs run (module docstring)."""

    every_s: float
    mechanism: str = Mechanism.SSI.value
    priority_s: float = 900.0
    immediate_up_to: int = 1
    candidates: int = 8
    weights: tuple[tuple[str, float], ...] = ()
    """Bid weights (factor, weight) as :func:`core.dispatch.bids.check_weights` takes them; none: travel time."""

    def __post_init__(self) -> None:
        if not 0 < self.every_s <= MAX_BATCH_S:
            msg = (
                f"batch window {self.every_s:g} s: a decision epoch lasts more than 0 s and at most "
                f"{MAX_BATCH_S:.0f} s (0 switches batching off)"
            )
            raise ConfigError(msg)
        if self.mechanism not in BATCH_MECHANISMS:
            msg = f"batch mechanism {self.mechanism!r} is not one of {', '.join(BATCH_MECHANISMS)}"
            raise ConfigError(msg)
        if self.priority_s < 0 or self.candidates < 1:
            msg = "batch rules: priority_s must be >= 0 and candidates >= 1"
            raise ConfigError(msg)
        if self.weights:
            check_weights(dict(self.weights), "decision epoch bid weights")

    @property
    def bid_weights(self) -> dict[str, float]:
        """The weights an epoch bids with: travel time at 1 unless given otherwise."""
        return {"travel_time": 1.0} if not self.weights else dict(self.weights)


def assign(
    travel_s: npt.NDArray[np.float64],
    priority: npt.NDArray[np.int64],
    crow_m: npt.NDArray[np.float64],
    rules: BatchRules,
) -> list[tuple[int, int]]:
    """The (vehicle, task) pairs one epoch dispatches; tasks are columns, in stack order.

    ``travel_s`` is (vehicles, tasks) with inf for a vehicle not routed to a task; ``crow_m`` the straight
    distances (for ``closest``). Each vehicle gets at most one task and each task at most one vehicle.
    """
    n_v, n_t = travel_s.shape
    if n_v == 0 or n_t == 0:
        return []
    bids = travel_s + rules.priority_s * np.asarray(priority, dtype=float)[None, :]
    if rules.mechanism == Mechanism.SSI.value:  # capacity 1, empty agendas: each round's bid is just ``bids``
        return _ssi_one_each(bids)
    alloc = allocate(rules.mechanism, TaskCosts(start=bids, crow_m=crow_m), capacity=1)
    best: dict[int, tuple[float, int]] = {}
    for t, v in enumerate(alloc.winner):
        if v is not None and (v not in best or bids[v, t] < best[v][0]):
            best[v] = (
                float(bids[v, t]),
                t,
            )  # PSI may award one vehicle several calls: it keeps its lowest bid
    return sorted((v, t) for v, (_, t) in best.items())


def _ssi_one_each(bids: npt.NDArray[np.float64]) -> list[tuple[int, int]]:
    """SSI with capacity 1, vectorised: the lowest (vehicle, task) pair of all, its row and column struck, again.

    The same awards as :func:`core.dispatch.mechanisms.allocate` ("ssi", capacity 1) including its tie-breaks
    (lower vehicle, then lower task): ``argmin`` over the row-major matrix finds the first of equal bids in that
    order.
    """
    left = bids.copy()
    out = []
    for _ in range(min(left.shape)):
        k = int(left.argmin())
        v, t = divmod(k, left.shape[1])
        if not np.isfinite(left[v, t]):
            break
        out.append((v, t))
        left[v, :] = np.inf
        left[:, t] = np.inf
    return sorted(out)
