"""A data set's own days dispatched another way, for the replay to show beside the record: the closed-loop world.

SYNTHETIC only. The record's calls are generated again from its seed
(:func:`core.simulation.synth.generate.regenerate`, which refuses a data set Bluelight did not generate, or one whose
seed now gives other calls) and dispatched by a configuration of :mod:`core.closed_loop.comparison` (an
auction one call at a time or by decision epochs, with a relocation policy). The calls are the record's, call
for call; the fleet, the dispatches and the waits are the configuration's. What the replay needs of it is
plain tables (the workers store them, the web process reads them):

- :func:`world_tables`: the closed loop's responses (the record's columns) with how each dispatch was decided, and
  the log of its idle vehicles' moves;
- :class:`ClosedLoopWorld`: those tables read back beside the record: the world as a
  :class:`core.records.incidents.Dataset`,
  its fleet at any moment (busy ones at their jobs, idle ones where the simulation truly had them, not an estimate)
  and each call's outcome in both worlds.
"""

from __future__ import annotations

import dataclasses
from datetime import datetime

import numpy as np
import pandas as pd

from core.clock import LONDON_TZ
from core.closed_loop.comparison import Config
from core.closed_loop.fleet_status import FleetStatus
from core.closed_loop.loop import LOWER_GROUPS, demand_surface, dispatches_table
from core.coords import haversine_m
from core.dispatch.policies import AuctionPolicy
from core.io.geography import load_geography
from core.records.categories import CATEGORY_A, CATEGORY_A_TARGET_S, TARGET_S, Category
from core.records.incidents import Dataset
from core.records.kpis import ResponseSummary, response_times
from core.routing.engine import RoutingEngine
from core.simulation.synth import generated_span, regenerate
from core.simulation.true_positions import TruePositions
from core.study.idle import LONDON_CENTRE, IdlePositions, shift_hours

__all__ = ["MOVE_COLUMNS", "ClosedLoopWorld", "TrueIdleFleet", "world_tables"]

MOVE_COLUMNS = ("vehicle_id", "start_s", "end_s", "from_lat", "from_lon", "to_lat", "to_lon")
"""The moves log as stored: each idle drive (home or to a post) of a vehicle, seconds from the world's start."""


def world_tables(engine: RoutingEngine, ds: Dataset, config: Config) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``ds``'s days dispatched by ``config``: (responses with ``decided_by`` and ``bid_s``, moves).

    Raises
    ------
    DataError
        If ``ds`` is not Bluelight's synthetic data, or its seed no longer gives its calls.
    ConfigError
        For a configuration that is none.
    """
    config.rules()
    span = generated_span(ds)  # refuses a data set Bluelight did not generate before any simulation
    start = span["start"]
    demand = demand_surface(engine, ds, start=start, seed=span["seed"]) if config.needs_demand else None
    dispatching = config.dispatching(engine, start=start, demand=demand, ccg_codes=load_geography().ccg_codes)
    world = regenerate(ds, engine, **dispatching)
    policy = dispatching["policy"]
    assert isinstance(policy, AuctionPolicy)
    epoch = pd.Timestamp(start.isoformat(), tz=LONDON_TZ).tz_convert("UTC")
    how = dispatches_table(world, epoch, policy)[
        ["incident_id", "vehicle_id", "dispatch_time", "decided_by", "bid_s"]
    ]
    responses = world.data.responses.merge(
        how, on=["incident_id", "vehicle_id", "dispatch_time"], how="left", validate="one_to_one"
    )
    moves = world.simulation.moves
    vehicle_ids = world.data.vehicles["vehicle_id"].astype(str).to_numpy(object)
    log = pd.DataFrame(
        {
            "vehicle_id": vehicle_ids[moves["vehicle"].to_numpy(np.int64)],
            **{c: moves[c].to_numpy(float) for c in MOVE_COLUMNS[1:]},
        }
    )
    return responses, log


class TrueIdleFleet:
    """The idle fleet of a simulated world as it truly was: who was on shift and free, and where (no estimate).

    Answers :meth:`everywhere` like :class:`core.study.idle.IdleFleet`, so a
    :class:`core.closed_loop.fleet_status.FleetStatus`
    draws it; the busy ones it lists too are taken out there, by the world's own jobs.
    """

    def __init__(self, vehicles: pd.DataFrame, truth: TruePositions) -> None:
        self.truth = truth
        self.vehicle_id = vehicles["vehicle_id"].astype(str).tolist()
        self.vehicle_type = vehicles["vehicle_type"].astype(str).tolist()
        self._shift = shift_hours(vehicles.reset_index(drop=True))

    def everywhere(self, when: datetime | pd.Timestamp) -> IdlePositions:
        """Every vehicle on shift at ``when`` at its true idle position, nearest Charing Cross first."""
        t = pd.Timestamp(when)
        on = np.arange(len(self.vehicle_id))
        if self._shift is not None:
            on = on[self._shift[:, t.tz_convert(LONDON_TZ).hour]]
        ids = [self.vehicle_id[k] for k in on]
        lat, lon = self.truth.at(ids, t) if ids else (np.zeros(0), np.zeros(0))
        dist = haversine_m(*LONDON_CENTRE, lat, lon)
        order = np.argsort(dist, kind="stable")
        return IdlePositions(
            vehicle_id=[ids[k] for k in order],
            vehicle_type=[self.vehicle_type[on[k]] for k in order],
            lat=lat[order],
            lon=lon[order],
            distance_m=dist[order],
        )


@dataclasses.dataclass(frozen=True)
class ClosedLoopWorld:
    """The closed loop's tables read back beside the record they were simulated from."""

    config: str
    data: Dataset
    """The record with the closed loop's responses (and ``decided_by``, ``bid_s``): same calls, fleet, stations."""
    fleet: FleetStatus
    outcome: pd.DataFrame
    """Per call of the record, indexed by incident id: ``vehicle_id`` (first to arrive), ``response_s``,
    ``decided_by`` in the closed loop, and ``record_vehicle_id``, ``record_response_s`` in the record."""

    @classmethod
    def read(
        cls, record: Dataset, config: str, responses: pd.DataFrame, moves: pd.DataFrame
    ) -> ClosedLoopWorld:
        """The world from :func:`world_tables`' tables (times as text or as times) and the record they belong to."""
        responses = responses.assign(
            **{
                c: pd.to_datetime(responses[c], utc=True, format="ISO8601")
                for c in ("dispatch_time", "arrival_time", "clear_time")
            }
        )
        data = dataclasses.replace(record, responses=responses)
        vehicles = record.vehicles.reset_index(drop=True)
        stations = record.stations.set_index("station_id")
        index = {v: k for k, v in enumerate(vehicles["vehicle_id"].astype(str))}
        log = pd.DataFrame(
            {
                "vehicle": moves["vehicle_id"].astype(str).map(index).to_numpy(np.int64),
                **{c: moves[c].to_numpy(float) for c in MOVE_COLUMNS[1:]},
            }
        )
        start = str(record.meta.extra.get("start", "1970-01-01"))
        truth = TruePositions(
            list(index),
            vehicles["home_station_id"].map(stations["lat"]).to_numpy(float),
            vehicles["home_station_id"].map(stations["lon"]).to_numpy(float),
            log,
            pd.Timestamp(start, tz=LONDON_TZ).tz_convert("UTC"),
        )
        fleet = FleetStatus(data, TrueIdleFleet(vehicles, truth))
        return cls(config, data, fleet, _outcome(record, data))

    def jobs_of(self, incident_id: str) -> pd.DataFrame:
        """The closed loop's responses to one call, first dispatched first."""
        r = self.data.responses
        return r[r["incident_id"] == incident_id].sort_values("dispatch_time", kind="stable")

    def kpis(self, calls: pd.DataFrame) -> dict[str, tuple[ResponseSummary, ResponseSummary]]:
        """(record, closed loop) response summaries of these calls (``incident_id``, ``category``) by group.

        The groups are Category A and the lower categories as the calibration groups them
        (:data:`core.closed_loop.loop.LOWER_GROUPS`), each against its own target; a call no vehicle reached counts in
        neither mean.
        """
        o = self.outcome.reindex(calls["incident_id"].astype(str))
        category = calls["category"].astype(str).to_numpy()
        groups = {
            "Category A": (sorted(c.value for c in CATEGORY_A), CATEGORY_A_TARGET_S),
            **{g: (list(cats), TARGET_S[Category(cats[0])]) for g, cats in LOWER_GROUPS.items()},
        }
        out = {}
        for name, (cats, target) in groups.items():
            rows = np.isin(category, cats)
            out[name] = (
                ResponseSummary.of(o["record_response_s"].to_numpy(float)[rows], target),
                ResponseSummary.of(o["response_s"].to_numpy(float)[rows], target),
            )
        return out


def _outcome(record: Dataset, world: Dataset) -> pd.DataFrame:
    """Each call's first vehicle to arrive and its response time in the world and in the record."""

    def firsts(ds: Dataset) -> pd.DataFrame:
        r = ds.responses.dropna(subset=["arrival_time"]).sort_values(
            ["arrival_time", "vehicle_id"], kind="stable"
        )
        first = r.drop_duplicates("incident_id").set_index("incident_id")
        times = response_times(ds).set_index("incident_id")["response_s"]
        out = pd.DataFrame({"vehicle_id": first["vehicle_id"]}).join(times, how="outer")
        if "decided_by" in first:
            out["decided_by"] = first["decided_by"]
        return out

    mine, theirs = firsts(world), firsts(record)
    out = mine.join(theirs.add_prefix("record_"), how="outer")
    return out.reindex(record.incidents["incident_id"].astype(str))
