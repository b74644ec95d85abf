"""The conveyance auction, the study's proposed next step: after a response, hospitals bid for the patient.

A hospital's bid is ``w_travel × travel time + w_handover × expected handover delay + w_specialty × mismatch``:
the blue-light time from the scene, the delay expected before the crew can hand over (a default, or a service's
live figures by ODS site code), and 1 when the complaint needs a specialty the hospital lacks (a stroke patient
and no hyper-acute stroke unit), where the nearest hospital is then not the best. The lowest bid wins. Parameters:
``core/data/auctions/conveyance.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from core.bundled import bundled_path
from core.config import read_config
from core.errors import ConfigError
from core.routing.engine import Router
from core.routing.network import Snapped

__all__ = ["ConveyanceBids", "ConveyanceModel", "conveyance_auction", "read_conveyance_model"]

FACTORS = ("travel_time", "handover_delay", "specialty_mismatch")


@dataclass(frozen=True)
class ConveyanceModel:
    """Weights, expected handover delays and which hospitals have which specialty."""

    weights: dict[str, float]
    expected_handover_s: dict[str, float]
    specialties: dict[str, frozenset[str]]
    complaint_needs: dict[str, str]

    def handover_s(self, hospital_id: str) -> float:
        """Expected handover delay at a hospital (its own figure, or the default)."""
        return float(self.expected_handover_s.get(hospital_id, self.expected_handover_s["default"]))


def read_conveyance_model(path: Path | None = None) -> ConveyanceModel:
    """The conveyance-auction parameters (default: the bundled ``conveyance.json``)."""
    path = path or bundled_path("auctions", "conveyance.json")

    def build(doc: dict[str, Any]) -> ConveyanceModel:
        weights = {k: float(doc["weights"][k]) for k in FACTORS}
        handover = {str(k): float(v) for k, v in doc["expected_handover_s"].items()}
        if "default" not in handover:
            msg = f"{path.name}, field 'expected_handover_s': needs a 'default'"
            raise ConfigError(msg)
        return ConveyanceModel(
            weights=weights,
            expected_handover_s=handover,
            specialties={str(k): frozenset(map(str, v)) for k, v in doc["specialties"].items()},
            complaint_needs={str(k).lower(): str(v) for k, v in doc.get("complaint_needs", {}).items()},
        )

    return read_config(path, "conveyance model", build)


@dataclass(frozen=True)
class ConveyanceBids:
    """Every hospital's bid with its factor values and weighted contributions."""

    hospital_id: list[str]
    factors: tuple[str, ...]
    values: npt.NDArray[np.float64]
    weights: npt.NDArray[np.float64]
    needs: str | None
    """The specialty the complaint needs, if any."""

    @property
    def bids(self) -> npt.NDArray[np.float64]:
        """Each hospital's bid (s-equivalent)."""
        return np.asarray((self.values * self.weights[None, :]).sum(axis=1), dtype=float)

    @property
    def winner(self) -> str:
        """The hospital with the lowest bid."""
        return self.hospital_id[int(np.argmin(self.bids))]

    @property
    def nearest(self) -> str:
        """The hospital with the shortest travel time (what a plain dispatch would choose)."""
        return self.hospital_id[int(np.argmin(self.values[:, 0]))]


def conveyance_auction(
    router: Router,
    scene: Snapped,
    when: datetime | int,
    complaint: str | None,
    hospital_ids: list[str],
    hospital_points: Snapped,
    model: ConveyanceModel,
) -> ConveyanceBids:
    """Let every hospital bid for the patient at ``scene`` (module docstring)."""
    travel = router.one_to_many(scene, hospital_points, depart=when)
    needs = model.complaint_needs.get((complaint or "").lower())
    have = model.specialties.get(needs, frozenset()) if needs else frozenset()
    mismatch = np.array([float(needs is not None and h not in have) for h in hospital_ids])
    handover = np.array([model.handover_s(h) for h in hospital_ids])
    values = np.column_stack([travel, handover, mismatch])
    weights = np.array([model.weights[f] for f in FACTORS])
    return ConveyanceBids(list(hospital_ids), FACTORS, values, weights, needs)
