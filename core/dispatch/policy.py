"""What a dispatch policy decides on, and the one interface every policy implements.

The simulation (:mod:`core.simulation.events`) offers a policy a :class:`Request` (one unit wanted for one call)
and its :class:`Candidates` (the nearest idle vehicles, with true and CAD-reported positions); the policy answers
with one of them or none. The historical-dispatcher model, the fastest vehicle and the auction
(:mod:`core.dispatch.policies`) are such policies, so each can drive the same simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

from core.arrays import BoolArray, FloatArray, IntArray
from core.routing.network import Snapped

__all__ = ["Candidates", "DispatchPolicy", "Request", "VehicleType"]


class VehicleType(IntEnum):
    """Vehicle type codes, as they travel in the simulation's arrays and its responses' ``vtype`` column."""

    AEU = 0
    """An ambulance (accident and emergency unit): treats and conveys."""
    FRU = 1
    """A fast response unit (a car): treats, never conveys."""
    ANY = -1
    """In a request only: a vehicle of either type."""


@dataclass(frozen=True)
class Request:
    """One unit wanted for one call: what a policy decides on."""

    call: int
    t_s: float
    hour: int
    """Hour of week (London time) at ``t_s``: the routing band."""
    vtype: VehicleType
    target: Snapped
    ccg_idx: int
    urgent: bool
    category_a: bool = False
    """A Category A call (red1, red2)."""


@dataclass(frozen=True)
class Candidates:
    """The idle vehicles offered for a request, nearest first, with true and CAD-reported positions."""

    vehicle: IntArray
    vtype: IntArray
    true: Snapped
    reported: Snapped
    home_ccg_idx: IntArray
    at_station: BoolArray
    jobs_on_shift: IntArray
    """Jobs each candidate was sent to on its current shift (the workload bid factor)."""
    idle_lat: FloatArray
    """Every idle vehicle of the requested type, wherever it is (the coverage bid factor); the candidates are at
    ``idle_pos`` in it."""
    idle_lon: FloatArray
    idle_pos: IntArray


class DispatchPolicy(Protocol):
    """Chooses which of the candidates to send: the dispatcher model, an auction, a baseline."""

    def choose(self, request: Request, candidates: Candidates) -> int | None:
        """Position in ``candidates`` of the vehicle to send, or None to send none (the request waits)."""
        ...
