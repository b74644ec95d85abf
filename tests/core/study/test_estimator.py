"""The corrected estimator on hand-built worlds whose answer is known to the second (docs/method/estimator.md).

Each world holds one of the study's method's errors: it fails the study's way and passes the corrected way. Times
are those of the routing engine itself (one-to-one queries, a path independent of the evaluator's sweeps).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pytest

from core.errors import ConfigError, DataError
from core.io.dataset import read_dataset, write_dataset
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.study.evaluation import CallEvaluator

CALL = (51.5800, -0.1100)
STATIONS = {"hornsey": (51.5904, -0.1097), "bank": (51.5155, -0.0922), "rf": (51.5532, -0.1654)}
ELSEWHERE = (51.5200, -0.0900)
"""Where the jobs that show a crew was on duty take place."""
STAFFED = ("08:00", "14:00")
"""Two jobs of one 07-19 shift: the evidence that a crew was there between them."""


@dataclass
class World:
    """A day's calls, responses and vehicles, written as CSV and read back (so the reader validates them)."""

    vehicles: dict[str, tuple[str, str]] = field(default_factory=dict)
    """id -> (type, home station)."""
    calls: list[tuple[str, str, tuple[float, float], str]] = field(default_factory=list)
    responses: list[dict[str, object]] = field(default_factory=list)
    breaks: list[tuple[str, str, str]] | None = None
    roster: list[tuple[str, str, str, bool]] | None = None
    """The optional shifts table: (vehicle, start, end, a crew logged on)."""

    def call(self, iid: str, at: str, where: tuple[float, float] = CALL, category: str = "red1") -> None:
        self.calls.append((iid, at, where, category))

    def send(
        self,
        iid: str,
        vehicle: str,
        at: str,
        *,
        arrive: str,
        clear: str,
        first: bool = True,
        start: tuple[float, float] | None = None,
    ) -> None:
        where = next(c[2] for c in self.calls if c[0] == iid)
        lat, lon = start or STATIONS[self.vehicles[vehicle][1]]
        self.responses.append(
            {
                "incident_id": iid,
                "vehicle_id": vehicle,
                "vehicle_type": self.vehicles[vehicle][0],
                "dispatch_time": f"2016-01-04T{at}",
                "dispatch_lat": lat,
                "dispatch_lon": lon,
                "arrival_time": f"2016-01-04T{arrive}",
                "clear_time": f"2016-01-04T{clear}",
                "clear_lat": where[0],
                "clear_lon": where[1],
                "conveyed": 0,
                "hospital_id": "",
                "first_responder": int(first),
            }
        )

    def on_duty(self, vehicle: str) -> None:
        """Two jobs elsewhere, at 08:00 and 14:00: the crew was on duty between them."""
        for at in STAFFED:
            iid = f"duty-{vehicle}-{at}"
            self.call(iid, f"{at}:00", ELSEWHERE, "green2")
            h = int(at[:2])
            self.send(iid, vehicle, f"{h:02d}:01:00", arrive=f"{h:02d}:10:00", clear=f"{h:02d}:30:00")

    def read(self, folder: Path) -> Dataset:
        folder.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(
            [
                {"incident_id": i, "call_time": f"2016-01-04T{t}", "lat": w[0], "lon": w[1], "category": c}
                for i, t, w, c in self.calls
            ]
        ).to_csv(folder / "incidents.csv", index=False)
        pd.DataFrame(self.responses).to_csv(folder / "responses.csv", index=False)
        pd.DataFrame(
            [
                {"vehicle_id": v, "vehicle_type": t, "home_station_id": s, "shift": "07-19"}
                for v, (t, s) in self.vehicles.items()
            ]
        ).to_csv(folder / "vehicles.csv", index=False)
        pd.DataFrame(
            [{"station_id": s, "name": s.title(), "lat": p[0], "lon": p[1]} for s, p in STATIONS.items()]
        ).to_csv(folder / "stations.csv", index=False)
        pd.DataFrame(
            [{"hospital_id": "RAL01", "name": "Royal Free Hospital", "lat": 51.5532, "lon": -0.1654}]
        ).to_csv(folder / "hospitals.csv", index=False)
        if self.breaks is not None:
            pd.DataFrame(
                [
                    {"vehicle_id": v, "start_time": f"2016-01-04T{a}", "end_time": f"2016-01-04T{b}"}
                    for v, a, b in self.breaks
                ]
            ).to_csv(folder / "breaks.csv", index=False)
        if self.roster is not None:
            pd.DataFrame(
                [
                    {
                        "vehicle_id": v,
                        "start_time": f"2016-01-04T{a}",
                        "end_time": f"2016-01-04T{b}",
                        "logged_on": int(on),
                    }
                    for v, a, b, on in self.roster
                ]
            ).to_csv(folder / "shifts.csv", index=False)
        return read_dataset(folder)


def seconds(engine: RoutingEngine, station: str, at: str) -> float:
    """The engine's blue-light time from a vehicle at a station (on its nearest road node) to the call, departing
    at ``at`` (2016-01-04, UTC)."""
    source = engine.net.on_road([STATIONS[station][0]], [STATIONS[station][1]])
    target = engine.snap([CALL[0]], [CALL[1]])
    depart = pd.Timestamp(f"2016-01-04T{at}Z").to_pydatetime()
    return engine.router("blue-light").one_to_one(source, target, depart=depart)


def evaluate(ds: Dataset, engine: RoutingEngine, iid: str, estimator: str, neighbourhood: str) -> pd.Series:
    calls = CallEvaluator(ds, engine, estimator=estimator, neighbourhood=neighbourhood).evaluate_many([iid])
    return calls.iloc[0]


def gain(row: pd.Series) -> float:
    return float(row["historical_travel_s"] - row["winner_travel_s"])


def test_the_historical_side_is_the_first_arrival_not_the_flagged_car(
    engine: RoutingEngine, tmp_path: Path
) -> None:
    """A car (flagged first) and an ambulance sent in the same second; the ambulance arrived first."""
    w = World(vehicles={"F1": ("FRU", "bank"), "A1": ("AEU", "hornsey")})
    w.call("C1", "10:00:00")
    w.send("C1", "F1", "10:00:30", arrive="10:15:00", clear="10:45:00", first=True)
    w.send("C1", "A1", "10:00:30", arrive="10:05:00", clear="11:00:00", first=False)
    ds = w.read(tmp_path / "w")
    study = evaluate(ds, engine, "C1", "study", "study")
    assert study["historical_vehicle"] == "F1" and study["winner_vehicle"] == "A1"
    assert study["historical_travel_s"] == pytest.approx(seconds(engine, "bank", "10:00:30"))
    assert (
        gain(study) > 60
    )  # the study's method claims a saving on a call the auction's choice already served
    corrected = evaluate(ds, engine, "C1", "corrected", "study")
    assert corrected["historical_vehicle"] == "A1" == corrected["winner_vehicle"]
    assert corrected["historical_travel_s"] == pytest.approx(seconds(engine, "hornsey", "10:00:30"))
    assert gain(corrected) == 0


def test_no_bidder_without_evidence_of_staffing_nor_on_its_break(
    engine: RoutingEngine, tmp_path: Path
) -> None:
    """Next to the call: A2, on no job all day (never staffed), and A3, on duty but on its meal break. A4, on duty
    at the Royal Free, is the nearest who could have gone."""
    w = World(
        vehicles={
            "A1": ("AEU", "bank"),
            "A2": ("AEU", "hornsey"),
            "A3": ("AEU", "hornsey"),
            "A4": ("AEU", "rf"),
        },
        breaks=[("A3", "11:30:00", "12:30:00")],
    )
    w.call("C2", "12:00:00")
    w.send("C2", "A1", "12:00:30", arrive="12:20:00", clear="13:00:00")
    w.on_duty("A3")
    w.on_duty("A4")
    ds = w.read(tmp_path / "w")
    study = evaluate(ds, engine, "C2", "study", "study")
    assert study["winner_vehicle"] in {"A2", "A3"}
    assert gain(study) == pytest.approx(
        seconds(engine, "bank", "12:00:30") - seconds(engine, "hornsey", "12:00:00")
    )
    corrected = evaluate(ds, engine, "C2", "corrected", "london")
    assert corrected["winner_vehicle"] == "A4" and corrected["n_bidders"] == 2  # A4 and the historical A1
    assert gain(corrected) == pytest.approx(
        seconds(engine, "bank", "12:00:30") - seconds(engine, "rf", "12:00:30")
    )
    # without the breaks table, A3 is a candidate: the data set cannot show its break
    unlogged = evaluate(w_without_breaks(w, tmp_path), engine, "C2", "corrected", "london")
    assert unlogged["winner_vehicle"] == "A3"


def test_a_roster_shows_who_was_staffed_where_jobs_cannot(engine: RoutingEngine, tmp_path: Path) -> None:
    """Next to the call: A2, on no job all day, and A3, also on no job. The roster says a crew logged on to A2's
    shift and none to A3's: A2 bids, A3 does not. Without a roster neither has the evidence of two jobs."""
    w = World(
        vehicles={"A1": ("AEU", "bank"), "A2": ("AEU", "hornsey"), "A3": ("AEU", "hornsey")},
        roster=[
            ("A1", "07:00:00", "19:00:00", True),
            ("A2", "07:00:00", "19:00:00", True),
            ("A3", "07:00:00", "19:00:00", False),
        ],
    )
    w.call("C4", "12:00:00")
    w.send("C4", "A1", "12:00:30", arrive="12:20:00", clear="13:00:00")
    corrected = evaluate(w.read(tmp_path / "w"), engine, "C4", "corrected", "london")
    assert corrected["winner_vehicle"] == "A2" and corrected["n_bidders"] == 2  # A2 and the historical A1
    w.roster = [(v, a, b, on) for v, a, b, on in w.roster if v != "A2"] + [
        ("A2", "13:00:00", "19:00:00", True)
    ]
    late = evaluate(w.read(tmp_path / "late"), engine, "C4", "corrected", "london")
    assert late["winner_vehicle"] == "A1"  # A2's crew logged on only after the call
    w.roster = None
    assert evaluate(w.read(tmp_path / "none"), engine, "C4", "corrected", "london")["winner_vehicle"] == "A1"


def w_without_breaks(w: World, tmp_path: Path) -> Dataset:
    w.breaks = None
    return w.read(tmp_path / "unlogged")


def test_the_auction_is_held_when_the_historical_vehicle_was_sent(
    engine: RoutingEngine, tmp_path: Path
) -> None:
    """The call waited 30 minutes on the stack; A2, idle next to it at the call time, was sent elsewhere at 10:10."""
    w = World(vehicles={"A1": ("AEU", "bank"), "A2": ("AEU", "hornsey")})
    w.call("C3", "10:00:00", category="red2")
    w.send("C3", "A1", "10:30:00", arrive="10:45:00", clear="11:30:00")
    w.on_duty("A2")
    w.call("other", "10:09:00", ELSEWHERE, "red2")
    w.send("other", "A2", "10:10:00", arrive="10:25:00", clear="11:00:00")
    ds = w.read(tmp_path / "w")
    study = evaluate(ds, engine, "C3", "study", "study")
    assert study["winner_vehicle"] == "A2"
    assert gain(study) == pytest.approx(
        seconds(engine, "bank", "10:30:00") - seconds(engine, "hornsey", "10:00:00")
    )
    for neighbourhood in ("study", "london"):
        corrected = evaluate(ds, engine, "C3", "corrected", neighbourhood)
        assert corrected["winner_vehicle"] == "A1" and gain(corrected) == 0, neighbourhood


def test_no_call_is_dropped_for_want_of_a_bidder_nearby(engine: RoutingEngine, tmp_path: Path) -> None:
    """Nobody within the study's 2.52 km: the study drops the call; London-wide, A4 beats the historical A1."""
    w = World(vehicles={"A1": ("AEU", "bank"), "A4": ("AEU", "rf")})
    w.call("C4", "10:00:00")
    w.send("C4", "A1", "10:00:30", arrive="10:20:00", clear="11:00:00")
    w.on_duty("A4")
    ds = w.read(tmp_path / "w")
    assert evaluate(ds, engine, "C4", "study", "study")["n_bidders"] == 0
    corrected = evaluate(ds, engine, "C4", "corrected", "london")
    assert corrected["n_bidders"] == 2 and corrected["winner_vehicle"] == "A4"
    assert gain(corrected) == pytest.approx(
        seconds(engine, "bank", "10:00:30") - seconds(engine, "rf", "10:00:30")
    )


def test_what_an_estimator_needs_is_named_with_the_option_that_works_without_it(
    engine: RoutingEngine, tmp_path: Path
) -> None:
    w = World(vehicles={"A1": ("AEU", "bank")})
    w.call("C5", "10:00:00")
    w.send("C5", "A1", "10:00:30", arrive="10:20:00", clear="11:00:00")
    ds = w.read(tmp_path / "w")
    no_arrivals = ds.responses.assign(arrival_time=pd.NaT)
    with pytest.raises(DataError, match=r"'arrival_time'.*--estimator study"):
        CallEvaluator(Dataset(**{**ds.__dict__, "responses": no_arrivals}), engine, estimator="corrected")
    no_shifts = ds.vehicles.assign(shift=None)
    with pytest.raises(DataError, match=r"'shift'.*--neighbourhood study"):
        CallEvaluator(Dataset(**{**ds.__dict__, "vehicles": no_shifts}), engine, neighbourhood="london")
    with pytest.raises(ConfigError, match="estimator 'best' is not one of corrected, study"):
        CallEvaluator(ds, engine, estimator="best")


def test_the_breaks_table_is_optional_read_checked_and_written_back(tmp_path: Path) -> None:
    w = World(vehicles={"A1": ("AEU", "bank")}, breaks=[("A1", "11:30:00", "12:00:00")])
    w.call("C6", "10:00:00")
    w.send("C6", "A1", "10:00:30", arrive="10:20:00", clear="11:00:00")
    ds = w.read(tmp_path / "w")
    assert ds.breaks is not None and ds.breaks["vehicle_id"].tolist() == ["A1"]
    write_dataset(ds, tmp_path / "again")
    again = read_dataset(tmp_path / "again")
    assert again.breaks is not None and again.fingerprint() == ds.fingerprint()
    assert (
        read_dataset(tmp_path / "w").fingerprint()
        != World(**{**w.__dict__, "breaks": None}).read(tmp_path / "none").fingerprint()
    )  # the breaks are part of the content
    w.breaks = [("A1", "11:30:00", "11:00:00"), ("Z9", "11:30:00", "12:00:00")]
    with pytest.raises(DataError) as err:
        w.read(tmp_path / "bad")
    message = str(err.value)
    assert "breaks.csv" in message and "row 1" in message and "end_time" in message
    assert "'Z9' is not in vehicles.csv" in message
