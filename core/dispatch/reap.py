"""REAP, the Resource Escalation Action Plan: how a control room escalates when its stack grows, as rules.

London, like every English ambulance service, declares a REAP level when demand outruns its crews, and each level
brings actions. The simulation's model of that (``reap`` in ``core/data/synth/london_2016.json``, each value marked
there as sourced or assumed):

1. **Review.** Every ``review_s`` the level is set anew: the highest level whose trigger is met, by the calls
   waiting for a first vehicle, of a priority more urgent than ``hold_from`` or past the longest hold (a held
   call must not keep the level up that holds it), (``stack_calls[k]`` or more for level ``k + 2``) or by how
   long the oldest of those of priority ``oldest_up_to`` or more urgent has waited (``oldest_wait_s[k]``; the
   lower categories wait hours on an ordinary day). Level 1 is normal working. No hysteresis beyond the review interval.
2. **Hear and treat.** At level ``k``, a new call of priority ``hear_and_treat_from`` or lower is closed with
   clinical telephone advice, no vehicle sent, with probability ``hear_and_treat_share[k - 1]``.
3. **Hold.** From level ``hold_at_level`` on, calls of priority ``hold_from`` or lower are held: no vehicle is
   offered to them, on arrival or from the stack, until the level drops or they have waited ``hold_max_s``
   since they were ready (their welfare callbacks go on). A held call is reviewed, not forgotten: past that
   wait it is offered again as if the level allowed it (the next vehicle freed, or the next review).
4. **Overtime.** From level ``overtime_at_level`` on, a vacant shift (one with no crew rostered,
   :mod:`core.simulation.synth.fleet`) that starts is filled by a crew on overtime with probability
   ``overtime_fill_share``.
"""

from __future__ import annotations

from dataclasses import dataclass

from core.dispatch.stack import PRIORITY
from core.errors import ConfigError

__all__ = ["ReapRules"]

_NEVER = len(PRIORITY) + 1
"""A level no plan reaches: switches an action off."""


@dataclass(frozen=True)
class ReapRules:
    """The escalation plan's settings (module docstring).

    Priorities are :data:`~core.dispatch.stack.PRIORITY` ranks, levels count from 1. The default never escalates.

    """

    review_s: float = 900.0
    stack_calls: tuple[float, ...] = ()
    """Per level above 1, the waiting calls that trigger it (rising)."""
    oldest_wait_s: tuple[float, ...] = ()
    """Per level above 1, the wait of the oldest call of priority ``oldest_up_to`` or better that triggers it."""
    oldest_up_to: int = PRIORITY["red2"]
    hear_and_treat_share: tuple[float, ...] = ()
    """Per level from 1, the share of new low-priority calls closed by telephone advice (empty: none)."""
    hear_and_treat_from: int = PRIORITY["green3"]
    hold_at_level: int = _NEVER
    hold_from: int = PRIORITY["green4"]
    hold_max_s: float = float("inf")
    """The longest a call is held (rule 3); infinite: until the level drops."""
    overtime_at_level: int = _NEVER
    overtime_fill_share: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.stack_calls)
        problem = None
        if len(self.oldest_wait_s) != n:
            problem = (
                f"one stack size and one oldest wait per level above 1 ({n} and {len(self.oldest_wait_s)})"
            )
        elif any(b <= a for a, b in zip(self.stack_calls, self.stack_calls[1:], strict=False)) or any(
            b <= a for a, b in zip(self.oldest_wait_s, self.oldest_wait_s[1:], strict=False)
        ):
            problem = "the triggers must rise with the level"
        elif self.hear_and_treat_share and len(self.hear_and_treat_share) != n + 1:
            problem = f"one hear-and-treat share per level ({n + 1}), not {len(self.hear_and_treat_share)}"
        elif not all(0 <= s <= 1 for s in (*self.hear_and_treat_share, self.overtime_fill_share)):
            problem = "shares lie in [0, 1]"
        elif not self.review_s > 0:
            problem = "the review interval must be positive"
        elif not self.hold_max_s > 0:
            problem = "the longest hold must be positive"
        if problem:
            msg = f"REAP rules: {problem}"
            raise ConfigError(msg)

    @property
    def active(self) -> bool:
        """Whether the plan can escalate at all."""
        return bool(self.stack_calls)

    @property
    def levels(self) -> int:
        """The highest level (1 when the plan never escalates)."""
        return len(self.stack_calls) + 1

    def level(self, waiting: int, oldest_wait_s: float) -> int:
        """The level that ``waiting`` calls, the oldest waiting ``oldest_wait_s``, trigger (rule 1).

        >>> ReapRules(stack_calls=(20, 40), oldest_wait_s=(1800, 3600)).level(25, 600)
        2
        """
        level = 1
        for k, (calls, wait) in enumerate(zip(self.stack_calls, self.oldest_wait_s, strict=True)):
            if waiting >= calls or oldest_wait_s >= wait:
                level = k + 2
        return level

    def hear_and_treat(self, level: int, priority: int) -> float:
        """The chance a new call of ``priority`` is closed by telephone advice at ``level`` (rule 2)."""
        if not self.hear_and_treat_share or priority < self.hear_and_treat_from:
            return 0.0
        return self.hear_and_treat_share[level - 1]

    def holds(self, level: int) -> int:
        """The priority from which calls are held at ``level`` (rule 3); past the last priority if none are."""
        return self.hold_from if level >= self.hold_at_level else _NEVER
