"""Worlds simulated once and kept on disk: a control world is the same every time it is asked for.

A data set's negative-control world (its calls, the truly fastest vehicle sent) and the positive control's pair of
worlds depend only on how they are generated (span, seed, scenario, policy) and on Bluelight's own code and data.
Simulating one costs more than evaluating it (a generated month: about 20 s against 4 s), so an experiment would
spend most of its time making the same world again on every run. :func:`kept_world` makes it once per *key* and
reads it back afterwards.

The key names everything the world depends on, and :func:`code_digest` stands for the code: every file of the
``core`` package, so any change of the simulation, the calibration or the network makes new worlds, never stale ones.
A kept world is read through :func:`core.io.dataset.read_dataset`, so it is validated like any data set; one that
cannot be read is made again. Writes go to a temporary folder renamed into place, so two processes asking at once
never see half a world.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import pandas as pd

from core.errors import BluelightError
from core.io.dataset import read_dataset, write_dataset
from core.io.folders import user_folder
from core.records.incidents import Dataset
from core.simulation.synth.generate import SyntheticWorld
from core.simulation.true_positions import TruePositions

__all__ = [
    "KEPT_FORMAT",
    "RecordedWorld",
    "code_digest",
    "is_kept",
    "kept_world",
    "world_key",
    "worlds_folder",
]

KEPT_FORMAT = 1
"""The layout of a kept world's folder; a new one makes every world again."""


@dataclass(frozen=True)
class RecordedWorld:
    """A world's record and its truth: what the controls read of a world (not the simulation's own tables)."""

    data: Dataset
    truth: TruePositions
    kept: bool = False
    """Whether it was read back from a kept copy rather than simulated just now."""


def worlds_folder() -> Path | None:
    """Where worlds are kept: ``BLUELIGHT_WORLDS`` (``off``: nowhere), or by default the user's cache folder's."""
    return user_folder("BLUELIGHT_WORLDS", "worlds")


@lru_cache(maxsize=4)
def code_digest(root: Path = Path(__file__).parents[2]) -> str:
    """A digest of every file under ``root`` (by default the ``core`` package: code, calibration, network).

    What a world is made by: any change of it makes new worlds.
    """
    digest = hashlib.sha1()
    for path in sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def world_key(**parts: Any) -> str:
    """The folder name of the world made from ``parts`` by this code (:func:`code_digest`)."""
    text = json.dumps({**parts, "format": KEPT_FORMAT, "code": code_digest()}, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:20]


def is_kept(folder: Path | None, key: Mapping[str, Any]) -> bool:
    """Whether the world of ``key`` is kept in ``folder`` (made by this code), so that reading it costs no run."""
    return folder is not None and (folder / world_key(**key) / "truth.json").is_file()


def kept_world(
    folder: Path | None, key: Mapping[str, Any], make: Callable[[], SyntheticWorld]
) -> RecordedWorld:
    """The world of ``key``: read from ``folder`` if kept there, else ``make()`` it and keep it there.

    ``folder`` None: make it, keep nothing. A kept copy that cannot be read (cut short, edited) is made again.
    Writing fails quietly: a full disk costs the next run the simulation again, never this run its result.
    """
    where = None if folder is None else folder / world_key(**key)
    if where is not None and is_kept(folder, key):
        try:
            return _read(where)
        except (BluelightError, OSError, ValueError, KeyError):
            shutil.rmtree(where, ignore_errors=True)
    world = make()
    if where is not None:
        _keep(world, where, key)
    return RecordedWorld(world.data, world.truth)


def _keep(world: SyntheticWorld, where: Path, key: Mapping[str, Any]) -> None:
    """Write the world beside the others, then drop those other code made (they can never be read again by it)."""
    temporary = where.with_name(f".{where.name}.{os.getpid()}")
    code = code_digest()
    try:
        shutil.rmtree(temporary, ignore_errors=True)
        write_dataset(world.data, temporary)
        fleet, moves = world.truth.tables()
        fleet.to_parquet(temporary / "truth_fleet.parquet", index=False)
        moves.to_parquet(temporary / "truth_moves.parquet", index=False)
        about = {"epoch": world.truth.epoch.isoformat(), "code": code, "key": dict(key)}
        (temporary / "truth.json").write_text(json.dumps(about, default=str))
        os.rename(temporary, where)  # atomic; fails if another process kept the same world first
    except OSError:
        shutil.rmtree(temporary, ignore_errors=True)
    for other in where.parent.glob("*/truth.json"):
        try:
            stale = json.loads(other.read_text()).get("code") != code
        except (OSError, ValueError):
            continue  # being written or removed by another process
        if stale:
            shutil.rmtree(other.parent, ignore_errors=True)


def _read(where: Path) -> RecordedWorld:
    data = read_dataset(where)
    fleet = pd.read_parquet(where / "truth_fleet.parquet")
    moves = pd.read_parquet(where / "truth_moves.parquet")
    epoch = pd.Timestamp(json.loads((where / "truth.json").read_text())["epoch"])
    truth = TruePositions(
        fleet["vehicle_id"].astype(str).tolist(),
        fleet["station_lat"].to_numpy(float),
        fleet["station_lon"].to_numpy(float),
        moves,
        epoch,
    )
    return RecordedWorld(data, truth, kept=True)
