"""Decision epochs: the allocation of several waiting calls at once, on hand-built cases with brute-force optima."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.dispatch import TaskCosts, allocate
from core.dispatch.batch import BatchRules, assign
from core.errors import ConfigError

INF = np.inf


def _total(bids: np.ndarray, pairs: list[tuple[int, int]]) -> float:
    return float(sum(bids[v, t] for v, t in pairs))


def _brute_force(bids: np.ndarray) -> float:
    """The least total bid over every way of giving each call a different vehicle (as many calls as can be)."""
    n_v, n_t = bids.shape
    if n_v >= n_t:  # every call gets one of the vehicles
        totals = (sum(bids[vs[t], t] for t in range(n_t)) for vs in itertools.permutations(range(n_v), n_t))
    else:  # every vehicle gets one of the calls
        totals = (sum(bids[v, ts[v]] for v in range(n_v)) for ts in itertools.permutations(range(n_t), n_v))
    return float(min(totals))


# The greedy trap: vehicle 0 is nearest to both calls; the least total sends it to call 1 and vehicle 1 to call 0.
TRAP = np.array([[100.0, 110.0], [300.0, 900.0]])


def test_the_mechanisms_differ_on_two_calls_as_defined() -> None:
    rules = {
        m: BatchRules(every_s=60, mechanism=m, priority_s=0) for m in ("ssi", "osi", "psi", "rr", "closest")
    }
    crow = np.array([[1000.0, 900.0], [3000.0, 8000.0]])

    def run(m: str) -> list[tuple[int, int]]:
        return assign(TRAP, np.zeros(2, dtype=np.int64), crow, rules[m])

    assert run("ssi") == [(0, 0), (1, 1)]  # lowest pair first (100), then what is left (900): total 1,000
    assert run("osi") == [(0, 0), (1, 1)]  # call 0 first to its lowest bidder, then call 1
    assert run("psi") == [(0, 0)]  # both calls to vehicle 0 at once; it keeps the lower bid, call 1 waits
    assert run("rr") == [(0, 0), (1, 1)]  # no bids: vehicles in turn
    assert run("closest") == [(0, 0), (1, 1)]  # call 0's nearest is vehicle 0 by straight line
    assert (
        _brute_force(TRAP) == 410.0
    )  # the optimum (vehicle 0 -> call 1, vehicle 1 -> call 0): greedy missed it
    assert _total(TRAP, run("ssi")) == 1000.0
    # call order matters to OSI: with call 1 first in stack order it takes vehicle 0, reaching the optimum
    assert assign(TRAP[:, ::-1], np.zeros(2, dtype=np.int64), crow[:, ::-1], rules["osi"]) == [(0, 0), (1, 1)]


def test_urgency_enters_through_the_bid() -> None:
    # one ambulance, a red1 call 8 minutes away and a red2 call 2 minutes away
    travel = np.array([[480.0, 120.0]])
    priority = np.array([0, 1])
    crow = np.array([[6000.0, 1500.0]])
    assert assign(travel, priority, crow, BatchRules(every_s=60, priority_s=900)) == [(0, 0)]  # red1 first
    assert assign(travel, priority, crow, BatchRules(every_s=60, priority_s=0)) == [
        (0, 1)
    ]  # time alone: red2


def test_no_vehicle_twice_and_no_call_twice_on_a_busy_epoch() -> None:
    rng = np.random.default_rng(3)
    travel = rng.uniform(60, 1500, (12, 30))
    travel[rng.random(travel.shape) < 0.6] = INF  # most vehicles routed to few calls
    priority = rng.integers(0, 6, 30)
    crow = travel * 8.0
    for m in ("ssi", "osi", "psi", "rr", "closest"):
        pairs = assign(travel, priority, crow, BatchRules(every_s=60, mechanism=m))
        vehicles, calls = [v for v, _ in pairs], [t for _, t in pairs]
        assert len(set(vehicles)) == len(vehicles) and len(set(calls)) == len(calls), m
        if m in ("ssi", "osi", "psi"):  # a bidding mechanism never sends a vehicle that bid infinity
            assert all(np.isfinite(travel[v, t]) for v, t in pairs), m


@settings(max_examples=150, deadline=None)
@given(
    st.integers(1, 5).flatmap(
        lambda n_v: st.integers(1, 5).flatmap(
            lambda n_t: st.lists(
                st.one_of(st.integers(0, 6).map(float), st.just(INF)), min_size=n_v * n_t, max_size=n_v * n_t
            ).map(lambda xs: np.array(xs).reshape(n_v, n_t))
        )
    )
)
def test_vectorised_ssi_awards_what_the_general_ssi_does(bids: np.ndarray) -> None:
    """The capacity-1 fast path against MRTeAm's SSI, ties (small integers) and infinities included."""
    pairs = assign(bids, np.zeros(bids.shape[1], dtype=np.int64), bids, BatchRules(every_s=60, priority_s=0))
    general = allocate("ssi", TaskCosts(start=bids), capacity=1)
    assert pairs == sorted((v, t) for t, v in enumerate(general.winner) if v is not None)
    # and greedy is never better than the optimum when every call can be served
    if np.isfinite(bids).all():
        assert _total(bids, pairs) >= _brute_force(bids) - 1e-9


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"every_s": 0}, "batch window 0 s"),
        ({"every_s": -5}, "batch window -5 s"),
        ({"every_s": 3601}, "at most 3600 s"),
        ({"every_s": 60, "mechanism": "historical"}, "batch mechanism 'historical' is not one of"),
        ({"every_s": 60, "candidates": 0}, "candidates >= 1"),
    ],
)
def test_bad_batch_rules_are_refused(kwargs: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ConfigError, match=message):
        BatchRules(**kwargs)
