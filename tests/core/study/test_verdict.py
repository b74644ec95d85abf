"""The verdict's wording: a gain inside the bias's CI never reads as a finding (pure functions)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from core.study.verdict import Estimate, verdict


def _e(mean: float, low: float, high: float, n: int = 500) -> Estimate:
    return Estimate(mean, (low, high), n)


def test_each_kind_of_verdict_says_what_may_be_concluded() -> None:
    small_bias = _e(4.0, -3.0, 11.0)
    found = verdict(_e(40.0, 30.0, 50.0), small_bias, _e(36.0, 25.0, 47.0))
    assert (
        found.kind == "finding" and "A gain beyond the method's bias: 36 s (95% CI 25 to 47" in found.sentence
    )
    assert found.sentence.startswith("On 500 Category A calls the auction's choice arrives 40 s sooner")
    within = verdict(_e(9.0, 2.0, 16.0), small_bias, _e(5.0, -4.0, 14.0))
    assert within.kind == "within-bias" and "Not distinguishable from the method's bias" in within.sentence
    worse = verdict(_e(-30.0, -40.0, -20.0), small_bias, _e(-34.0, -45.0, -23.0))
    assert worse.kind == "worse" and "arrives 30 s later" in worse.sentence
    big = verdict(_e(326.0, 228.0, 429.0), _e(371.0, 262.0, 488.0), _e(-45.0, -90.0, 0.0))
    assert big.kind == "bias-too-large" and "Not a finding" in big.sentence  # the review's own example
    assert verdict(_e(20.0, 10.0, 30.0), None, None).kind == "pending"
    real = verdict(_e(20.0, 18.8, 21.2), None, None, real_data=True)
    assert real.kind == "no-control" and "upper bound" in real.sentence


finite = st.floats(-500, 500, allow_nan=False)


@given(
    gain=finite,
    spread=st.floats(0, 100),
    bias_low=st.floats(-20, 20),
    bias_width=st.floats(0, 40),
    beyond=finite,
)
def test_a_gain_inside_the_bias_ci_never_reads_as_a_finding(
    gain: float, spread: float, bias_low: float, bias_width: float, beyond: float
) -> None:
    bias = _e(bias_low + bias_width / 2, bias_low, bias_low + bias_width)
    v = verdict(_e(gain, gain - spread, gain + spread), bias, _e(beyond, beyond - 1, beyond + 1))
    if bias.ci95_s[0] <= gain <= bias.ci95_s[1]:
        assert v.kind != "finding" and "A gain beyond" not in v.sentence
    if v.kind == "finding":
        assert beyond - 1 > 0
