from __future__ import annotations

import io
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from core.routing.eta import ETA_COLUMNS
from tests.cli.runner import run

SOURCES = "id,lat,lon\nwaterloo,51.5033,-0.1131\nbank,51.5133,-0.0890\nwestminster,51.4995,-0.1248\n"
TARGETS = "id,lat,lon\ntrafalgar,51.5080,-0.1281\nshoreditch,51.5265,-0.0780\n"


@pytest.fixture
def files(tmp_path: Path) -> Path:
    (tmp_path / "sources.csv").write_text(SOURCES)
    (tmp_path / "targets.csv").write_text(TARGETS)
    return tmp_path


def test_all_pairs_round_trip(files: Path) -> None:
    code, out, _ = run(
        "eta", "--from", files / "sources.csv", "--to", files / "targets.csv", "--at", "2016-01-04T08:30"
    )
    assert code == 0
    df = pd.read_csv(io.StringIO(out))
    assert list(df.columns) == ETA_COLUMNS
    assert len(df) == 6
    assert df["target_id"].tolist() == ["trafalgar"] * 3 + ["shoreditch"] * 3
    assert df["source_id"].tolist() == ["waterloo", "bank", "westminster"] * 2
    assert (df["eta_s"] > 0).all() and (df["distance_m"] > df["snap_m"]).all()
    # Westminster is the nearest to Trafalgar Square, Bank to Shoreditch
    fastest = df.loc[df.groupby("target_id")["eta_s"].idxmin()].set_index("target_id")["source_id"]
    assert fastest.to_dict() == {"trafalgar": "westminster", "shoreditch": "bank"}


def test_nearest_profiles_and_out_file(files: Path) -> None:
    results = {}
    for profile in ("blue-light", "civilian", "straight-line"):
        out = files / f"{profile}.csv"
        code, _, err = run(
            "eta",
            "--from",
            files / "sources.csv",
            "--to",
            files / "targets.csv",
            "--nearest",
            "--profile",
            profile,
            "--at",
            "2016-01-04T08:30",
            "--out",
            out,
        )
        assert code == 0 and "wrote 2 rows" in err
        results[profile] = pd.read_csv(out).set_index("target_id")
    assert (results["blue-light"]["eta_s"] < results["civilian"]["eta_s"]).all()
    assert (results["straight-line"]["snap_m"] == 0).all()


def test_british_national_grid_input(files: Path) -> None:
    """Easting/northing on the 100 m grid, as ambulance data comes, gives the same answer as lat/lon nearby."""
    (files / "bng.csv").write_text("id,easting,northing\ntrafalgar,530000,180500\n")
    (files / "wgs.csv").write_text("id,lat,lon\ntrafalgar,51.50766,-0.12797\n")
    rows = {}
    for name in ("bng", "wgs"):
        code, out, _ = run(
            "eta",
            "--from",
            files / "sources.csv",
            "--to",
            files / f"{name}.csv",
            "--nearest",
            "--at",
            "2016-01-04T08:30",
        )
        assert code == 0
        rows[name] = pd.read_csv(io.StringIO(out)).iloc[0]
    assert rows["bng"]["source_id"] == rows["wgs"]["source_id"] == "westminster"
    assert rows["bng"]["eta_s"] == pytest.approx(rows["wgs"]["eta_s"], abs=30)
    (files / "bad.csv").write_text("id,easting,northing\nx,530000,north\n")
    code, _, err = run("eta", "--from", files / "sources.csv", "--to", files / "bad.csv")
    assert code == 1 and "bad.csv row 1 (line 2), field 'northing': 'north' is not a number" in err


def test_time_column_overrides_at(files: Path) -> None:
    (files / "timed.csv").write_text(
        "id,lat,lon,time\npeak,51.5265,-0.0780,2016-01-04T08:30\nnight,51.5265,-0.0780,2016-01-04T03:00\n"
    )
    code, out, _ = run(
        "eta",
        "--from",
        files / "sources.csv",
        "--to",
        files / "timed.csv",
        "--nearest",
        "--profile",
        "civilian",
        "--at",
        "2016-01-04T03:00",
    )
    assert code == 0
    df = pd.read_csv(io.StringIO(out)).set_index("target_id")
    assert df.loc["peak", "eta_s"] > 1.1 * df.loc["night", "eta_s"]


@pytest.mark.parametrize(
    ("which", "text", "message"),
    [
        ("targets", "id,latitude,lon\nx,51.5,-0.1\n", r"targets.csv: missing column\(s\) 'lat'"),
        (
            "sources",
            "id,lat,lon\na,51.5,-0.1\nb,north,-0.1\n",
            r"sources.csv row 2 \(line 3\), field 'lat': 'north' is not a number",
        ),
        (
            "targets",
            "id,lat,lon,time\nx,51.5,-0.1,yesterday\n",
            r"targets.csv row 1 \(line 2\), field 'time': 'yesterday' is not an ISO date-time",
        ),
        (
            "targets",
            "id,lat,lon\nx,51.5,-0.1\ny,52.2053,0.1218\n",
            r"targets.csv row 2 \(line 3\), field 'lat/lon': point 1 \(52.205300, 0.121800\) "
            r"is \d+\.\d km from the nearest road",
        ),
        (
            "sources",
            "id,lat,lon\na,51.5,-0.1\na,51.51,-0.1\n",
            r"sources.csv row 2 \(line 3\), field 'id': 'a' already appears in row 1",
        ),
        (
            "sources",
            "id,lat,lon\na,95,-0.1\n",
            r"sources.csv row 1 \(line 2\), field 'lat': '95' is outside -90..90 degrees",
        ),
        ("targets", "id,lat,lon\n", r"targets.csv: has a header but no rows"),
    ],
)
def test_bad_input_names_file_row_and_field(files: Path, which: str, text: str, message: str) -> None:
    (files / f"{which}.csv").write_text(text)
    code, out, err = run(
        "eta", "--from", files / "sources.csv", "--to", files / "targets.csv", "--at", "2016-01-04T08:30"
    )
    assert code == 1 and out == ""
    assert err.startswith("Error: ") and len(err.strip().splitlines()) == 1

    assert re.search(message, err), err


def test_bad_options(files: Path) -> None:
    code, _, err = run("eta", "--from", files / "sources.csv", "--to", files / "targets.csv", "--at", "soon")
    assert code == 2 and "'soon' is not an ISO date-time" in err
    code, _, err = run("eta", "--from", files / "missing.csv", "--to", files / "targets.csv")
    assert code == 1 and "missing.csv: file not found" in err
    code, _, err = run(
        "eta", "--from", files / "sources.csv", "--to", files / "targets.csv", "--profile", "teleport"
    )
    assert code == 1 and "no such profile" in err


def test_console_script_runs_for_real(files: Path) -> None:
    exe = shutil.which("bluelight")
    assert exe, "the package must be installed (pip install -e .) so that `bluelight` is on PATH"
    proc = subprocess.run(
        [
            exe,
            "eta",
            "--from",
            files / "sources.csv",
            "--to",
            files / "targets.csv",
            "--nearest",
            "--at",
            "2016-01-04T08:30",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == ",".join(ETA_COLUMNS)
    proc = subprocess.run(
        [exe, "eta", "--from", files / "nope.csv", "--to", files / "targets.csv"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert (
        proc.returncode == 1 and "Traceback" not in proc.stderr and "nope.csv: file not found" in proc.stderr
    )


def test_network_and_demo_commands() -> None:
    code, out, _ = run("network")
    assert code == 0 and "63,948 nodes" in out and "dropped 5,369 self-loops" in out
    code, out, _ = run("demo")
    assert code == 0 and "Oxford Circus" in out and "OpenStreetMap contributors" in out


def eta_between(files: Path, *options: str) -> tuple[int, str, str]:
    """``eta`` from the sources to the targets at 08:30 on a Monday, with ``options``."""
    pairs = ("--from", files / "sources.csv", "--to", files / "targets.csv", "--at", "2016-01-04T08:30")
    return run("eta", *pairs, *options)


def test_quantiles_and_the_chance_of_arriving_in_time(files: Path) -> None:
    code, out, _ = eta_between(files, "--quantiles", "0.1,0.5,0.9", "--within", "480")
    assert code == 0
    df = pd.read_csv(io.StringIO(out))
    assert list(df.columns) == [*ETA_COLUMNS, "eta_p10_s", "eta_p50_s", "eta_p90_s", "p_within_s"]
    assert (df["eta_p10_s"] < df["eta_p50_s"]).all() and (df["eta_p50_s"] < df["eta_p90_s"]).all()
    assert ((df["eta_p10_s"] < df["eta_s"]) & (df["eta_s"] < df["eta_p90_s"])).all()
    assert df["p_within_s"].between(0, 1).all()
    # the longer the drive, the smaller its chance of arriving within 8 minutes
    order = df.sort_values("eta_s")["p_within_s"].to_numpy()
    assert (np.diff(order) <= 1e-12).all() and order[0] > order[-1]


def test_a_profile_without_a_spread_answers_points_and_says_so(files: Path) -> None:
    code, out, err = eta_between(files, "--profile", "civilian", "--quantiles", "0.5")
    assert code == 0 and "civilian has no spread" in err and "points only" in err
    assert list(pd.read_csv(io.StringIO(out)).columns) == ETA_COLUMNS


@pytest.mark.parametrize(
    ("option", "value", "words"),
    [
        ("--quantiles", "0.9,0.1", "--quantiles 0.9,0.1: the levels must be sorted"),
        ("--quantiles", "0,0.5", "--quantiles 0,0.5: each level lies strictly between 0 and 1"),
        ("--quantiles", "half", "--quantiles half: not a list of numbers"),
        ("--within", "-5", "--within"),
    ],
)
def test_bad_spread_options_are_named(files: Path, option: str, value: str, words: str) -> None:
    code, _, err = eta_between(files, option, value)
    assert code != 0 and words in err
