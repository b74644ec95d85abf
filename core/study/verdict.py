"""One sentence an analyst can act on: the gain, its CI, its negative control, and what may be concluded.

A gain is a finding only when the method's own bias on the same calls is small (the negative control passes:
its 95% CI within ±:data:`core.study.negative_control.TOLERANCE_S`) *and* the gain beyond that bias, call by
call (:func:`core.study.negative_control.beyond_bias`), has a 95% CI above zero. A gain that lies inside the
bias's CI is never worded as a finding, whatever the paired figure says. On real data there is no truth to build
a control from, so no verdict is given beyond "an upper bound" (the engine's errors favour the auction: the
winner's curse).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.study.negative_control import TOLERANCE_S

__all__ = ["Estimate", "Verdict", "verdict"]


@dataclass(frozen=True)
class Estimate:
    """A mean difference (s) with its 95% CI and the calls it is over."""

    mean_s: float
    ci95_s: tuple[float, float]
    n: int

    def __str__(self) -> str:
        low, high = self.ci95_s
        return f"{self.mean_s:,.0f} s (95% CI {low:,.0f} to {high:,.0f}, n = {self.n:,})"


@dataclass(frozen=True)
class Verdict:
    """What may be concluded (``kind``) and the sentence that says it."""

    kind: str
    """``finding``, ``within-bias``, ``worse``, ``bias-too-large``, ``no-control``, ``pending``."""
    sentence: str


def _finite(e: Estimate | None) -> bool:
    return e is not None and all(math.isfinite(x) for x in (e.mean_s, *e.ci95_s))


def verdict(
    gain: Estimate, bias: Estimate | None, beyond: Estimate | None, *, real_data: bool = False
) -> Verdict:
    """The verdict on ``gain`` (historical minus auction, s), given the method's ``bias`` on the same calls.

    ``beyond`` is the gain beyond the bias, call by call. ``bias`` None: its control has not finished (or, with
    ``real_data``, cannot exist).
    """
    low, high = gain.ci95_s
    lead = (
        f"On {gain.n:,} Category A calls the auction's choice arrives {abs(gain.mean_s):,.0f} s "
        f"{'sooner' if gain.mean_s >= 0 else 'later'} than the vehicle sent (95% CI {low:,.0f} to {high:,.0f} s)"
    )
    if real_data:
        return Verdict(
            "no-control",
            f"{lead}. Real data: no negative control can be built, and the engine's own errors favour the "
            "auction, so this is an upper bound of the real gain, not a finding.",
        )
    if bias is None or not _finite(bias):
        return Verdict("pending", f"{lead}. Its negative control is still running: no verdict yet.")
    said = f"{lead}; the method alone 'gains' {bias} on the same calls"
    if not (bias.ci95_s[0] >= -TOLERANCE_S and bias.ci95_s[1] <= TOLERANCE_S):
        return Verdict(
            "bias-too-large",
            f"{said}. Not a finding: the method's bias here is outside ±{TOLERANCE_S:g} s, larger than the "
            "gains it could show.",
        )
    if beyond is None or not _finite(beyond):
        return Verdict("pending", f"{said}. The gain beyond the bias is not measured yet: no verdict.")
    inside = bias.ci95_s[0] <= gain.mean_s <= bias.ci95_s[1]
    if beyond.ci95_s[0] > 0 and not inside:
        return Verdict("finding", f"{said}. A gain beyond the method's bias: {beyond}.")
    if beyond.ci95_s[1] < 0 and not inside:
        return Verdict(
            "worse", f"{said}. Beyond the bias the auction does worse: {beyond}; no gain is shown."
        )
    return Verdict(
        "within-bias",
        f"{said}. Not distinguishable from the method's bias: beyond it, {beyond}, a CI that includes 0.",
    )
