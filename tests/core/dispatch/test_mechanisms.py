from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.dispatch import MECHANISMS, Mechanism, TaskCosts, allocate

RNG = np.random.default_rng(5)
RANDOM = TaskCosts(
    start=RNG.uniform(60, 900, (6, 4)),
    leg=RNG.uniform(60, 600, (4, 4)),
    crow_m=RNG.uniform(500, 9000, (6, 4)),
    historical=[2, 0, 5, 1],
)


@pytest.mark.parametrize("mechanism", list(Mechanism))
@pytest.mark.parametrize("capacity", [1, None])
def test_every_mechanism_keeps_the_contract(mechanism: Mechanism, capacity: int | None) -> None:
    alloc = allocate(mechanism, RANDOM, capacity=capacity)
    assert len(alloc.winner) == RANDOM.n_tasks and len(alloc.agendas) == RANDOM.n_vehicles
    for t, v in enumerate(alloc.winner):
        if v is not None:
            assert t in alloc.agendas[v] and alloc.winning_bid[t] is not None
    assert sorted(t for a in alloc.agendas for t in a) == sorted(
        t for t, v in enumerate(alloc.winner) if v is not None
    )
    if capacity == 1 and mechanism is not Mechanism.PSI:  # PSI ignores agendas by definition
        assert all(len(a) <= 1 for a in alloc.agendas)
    if mechanism is not Mechanism.HISTORICAL:
        assert None not in alloc.winner  # 6 vehicles, 4 tasks: everything is allocated


@pytest.mark.parametrize("mechanism", ["ssi", "osi", "psi"])
def test_one_call_goes_to_the_lowest_bid(mechanism: str) -> None:
    costs = TaskCosts(start=np.array([[420.0], [180.0], [300.0]]))
    alloc = allocate(mechanism, costs)
    assert alloc.winner == [1] and alloc.winning_bid == [180.0]


def test_ssi_and_psi_differ_where_they_should() -> None:
    """Vehicle 0 is nearest to both calls, but going on from one to the other is expensive."""
    costs = TaskCosts(start=np.array([[1.0, 2.0], [10.0, 10.0]]), leg=np.array([[0.0, 20.0], [20.0, 0.0]]))
    assert allocate("psi", costs, capacity=None).winner == [
        0,
        0,
    ]  # each to its lowest direct bidder: total 21
    ssi = allocate("ssi", costs, capacity=None)
    assert ssi.winner == [0, 1] and ssi.winning_bid == [1.0, 10.0]  # the optimum, total 11
    cheap_leg = TaskCosts(start=costs.start, leg=np.array([[0.0, 1.0], [1.0, 0.0]]))
    assert allocate("ssi", cheap_leg, capacity=None).winner == [0, 0]  # now one tour is best: 1 + 1


def test_osi_depends_on_the_order_and_ssi_does_not() -> None:
    costs = TaskCosts(start=np.array([[2.0, 1.0], [3.0, 5.0]]))
    osi = allocate("osi", costs)  # call 0 first: vehicle 0 (2), then call 1 to vehicle 1 (5): total 7
    assert osi.winner == [0, 1]
    ssi = allocate(
        "ssi", costs
    )  # lowest pair first (vehicle 0, call 1), then vehicle 1 takes call 0: total 4
    assert ssi.winner == [1, 0] and sum(ssi.winning_bid) == 4.0  # type: ignore[arg-type]


def test_agenda_tours_are_nearest_neighbour() -> None:
    start = np.array([[5.0, 1.0, 9.0]])
    leg = np.array([[0.0, 4.0, 2.0], [4.0, 0.0, 3.0], [2.0, 3.0, 0.0]])
    alloc = allocate("osi", TaskCosts(start=start, leg=leg), capacity=None)
    # call 0: 5; call 1: tour(0) = 5 ends at 0, leg 0->1 = 4 -> 9; call 2: tour from start: 1 (call 1), 3 (to 2)...
    assert alloc.winner == [0, 0, 0]
    assert alloc.winning_bid[:2] == [5.0, 9.0]
    assert alloc.winning_bid[2] == pytest.approx(1.0 + 4.0 + 2.0)  # tour 1 -> 0 (nearest from 1), then 0 -> 2


def test_round_robin_cycles_and_respects_capacity() -> None:
    costs = TaskCosts(start=np.ones((3, 4)))
    assert allocate("rr", costs, capacity=None).winner == [0, 1, 2, 0]
    assert allocate("rr", costs, capacity=1).winner == [0, 1, 2, None]


def test_baselines() -> None:
    crow = np.array([[100.0, 50.0], [200.0, 10.0], [5.0, 300.0]])
    closest = TaskCosts(start=np.zeros((3, 2)), crow_m=crow)
    assert allocate("closest", closest).winner == [2, 1]
    # with one call each, the nearest vehicle may already be taken
    taken = TaskCosts(start=np.zeros((2, 2)), crow_m=np.array([[1.0, 2.0], [5.0, 9.0]]))
    assert allocate("closest", taken, capacity=1).winner == [0, 1]
    assert allocate("closest", taken, capacity=None).winner == [0, 0]
    assert allocate("historical", RANDOM).winner == [2, 0, 5, 1]
    with pytest.raises(ValueError, match="needs straight-line distances"):
        allocate("closest", TaskCosts(start=np.ones((2, 1))))
    with pytest.raises(ValueError, match="unknown mechanism 'vickrey'"):
        allocate("vickrey", RANDOM)


def test_unreachable_bidders_never_win() -> None:
    costs = TaskCosts(start=np.array([[np.inf], [300.0]]))
    for mech in ("ssi", "osi", "psi"):
        assert allocate(mech, costs).winner == [1]
    assert allocate("ssi", TaskCosts(start=np.array([[np.inf]]))).winner == [None]


@given(
    bids=st.lists(
        st.one_of(st.sampled_from([60.0, 120.0, np.inf, np.nan]), st.floats(0, 2000, allow_nan=False)),
        min_size=0,
        max_size=8,
    ),
    capacity=st.sampled_from([None, 1, 2]),
)
@pytest.mark.parametrize("mechanism", [Mechanism.SSI, Mechanism.OSI, Mechanism.PSI])
def test_one_call_takes_the_short_cut_to_what_the_rounds_award(
    mechanism: Mechanism, bids: list[float], capacity: int | None
) -> None:
    """The one-task short cut (a year's 440,000 auctions) awards what the mechanism's own rounds do, ties included."""
    costs = TaskCosts(start=np.array(bids, dtype=float).reshape(-1, 1))
    rounds = MECHANISMS[mechanism](costs, capacity)
    assert allocate(mechanism, costs, capacity=capacity) == rounds


@given(
    st.lists(
        st.lists(st.sampled_from([0.0, 1.5, 2.0, 2.0, 7.25, np.inf, -np.inf, np.nan]), max_size=6), max_size=8
    )
)
def test_the_lowest_bids_of_a_batch_are_each_calls_lowest_bid(calls: list[list[float]]) -> None:
    """Ties (the first), NaN and infinite bids (none), calls without bids: call by call as lowest_bid has it."""
    from core.dispatch import lowest_bid, lowest_bids

    bids = np.array([b for c in calls for b in c], dtype=float)
    ptr = np.r_[0, np.cumsum([len(c) for c in calls])].astype(np.int64)
    want = [lowest_bid(np.array(c, dtype=float)) for c in calls]
    assert lowest_bids(bids, ptr).tolist() == [-1 if w is None else w for w in want]
