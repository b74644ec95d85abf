"""Bad input through the real command line, in a subprocess: one clear line, the right exit code, no traceback.

Each case is one a demanding user ran into (issue 12). Nothing here needs the routing engine to do real work: a
case that reaches the work has already failed, because arguments and output paths are checked first.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from core.io import bundled_demo_path, read_dataset, write_dataset
from tests.conftest import DATA, demo_day


def bluelight(*args: str | Path, cwd: Path) -> tuple[int, str]:
    """Exit code and stderr of ``bluelight ARGS`` run as its own process."""
    done = subprocess.run(
        [sys.executable, "-m", "bluelight", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )
    return done.returncode, done.stderr


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("bad")
    (d / "s.csv").write_text("id,lat,lon\ns1,51.5,-0.1\n")
    (d / "t.csv").write_text("id,lat,lon\nt1,51.52,-0.12\n")
    (d / "shifted.csv").write_text("id,lat,lon\nt1,51.52,-0.12\nt2,51.53,-0.13,9\n")
    (d / "nan.json").write_text('{"travel_time": NaN}')
    (d / "posts-paris.csv").write_text("post_id,lat,lon\nwaterloo,51.5033,-0.1134\nparis,48.8566,2.3522\n")
    (d / "negative.json").write_text('{"study": {"travel_time": 1, "workload": -5}}')
    (d / "a-file").write_text("")
    (d / "garbage.npz").write_bytes(bytes(range(256)) * 4)
    shutil.copytree(DATA / "datasets" / "tiny", d / "empty-incidents")
    header = (d / "empty-incidents" / "incidents.csv").read_text().splitlines()[0]
    (d / "empty-incidents" / "incidents.csv").write_text(header + "\n")
    for name, text in (("meta-list", "[1, 2]"), ("meta-string", '{"synthetic": "maybe"}')):
        shutil.copytree(DATA / "datasets" / "tiny", d / name)
        (d / name / "dataset.json").write_text(text)
    shutil.copytree(DATA / "datasets" / "tiny", d / "two-files")
    (d / "two-files" / "vehicles.parquet").write_bytes(b"")
    demo = read_dataset(bundled_demo_path())
    write_dataset(
        type(demo)(
            demo.incidents, demo.responses.iloc[0:0], demo.vehicles, demo.stations, demo.hospitals, demo.meta
        ),
        d / "no-responses",
    )
    return d


ETA = ("eta", "--from", "s.csv", "--to", "t.csv", "--at", "2016-01-04T08:00")

CASES = [
    (("experiment", "--condition", "1W-1C", "--weights", "nan.json", "--no-bias"), 1, "'travel_time' is nan"),
    (("experiment", "--condition", "1W-1C", "--weights", "negative.json"), 1, "'workload' is -5"),
    (
        ("benchmark-engines", "--data", "no-responses", "--out", "b"),
        1,
        "no Category A response with an arrival",
    ),
    (
        ("eta", "--from", "s.csv", "--to", "shifted.csv", "--at", "2016-01-04T08:00"),
        1,
        "shifted.csv row 2 (line 3): 4 fields, but the header has 3",
    ),
    (("validate", "empty-incidents"), 1, "incidents.csv: has a header but no rows"),
    (("validate", "two-files"), 1, "vehicles.parquet, vehicles.csv are all in"),
    ((*ETA, "--out", "a-file/x.csv"), 1, "a file is in the way"),
    (("generate", "--year", "0", "--out", "g"), 2, "0 is not in the range 1970<=x<=2100"),
    (("generate", "--year", "9999", "--out", "g"), 2, "9999 is not in the range 1970<=x<=2100"),
    (
        ("generate", "--start", "2016-01-01", "--days", "10000000", "--out", "g"),
        2,
        "10000000 is not in the range",
    ),
    (("closed-loop", "--start", "0001-01-01"), 2, "0001-01-01 is outside the years 1970-2100"),
    (("closed-loop", "--batch-s", "-60"), 1, "batch window -60 s: a decision epoch lasts more than 0 s"),
    (("closed-loop", "--batch-s", "3601"), 1, "and at most 3600 s (0 switches batching off)"),
    (("closed-loop", "--mechanism", "psi"), 1, "--mechanism psi needs --batch-s N"),
    (("closed-loop", "--mechanism", "greedy", "--batch-s", "60"), 2, "'greedy' is not one of"),
    (("closed-loop", "--relocation", "teleport"), 2, "'teleport' is not one of"),
    (
        ("closed-loop", "--relocation", "auction", "--posts", "posts-paris.csv"),
        1,
        "posts-paris.csv, row 3, fields 'lat', 'lon': (48.8566, 2.3522) is outside London",
    ),
    (("closed-loop", "--posts", "posts-paris.csv"), 1, "--posts is for --relocation auction or compliance"),
    (("closed-loop", "--relocation", "auction", "--move-value-s", "-1"), 1, "must be non-negative"),
    (
        ("generate", "--start", "2016-01-04", "--days", "1", "--out", "a-file/sub"),
        1,
        "cannot create the folder",
    ),
    (
        ("generate", "--start", "2016-01-04", "--days", "1", "--out", "two-files"),
        1,
        "holds a data set already; give --force",
    ),
    (("validate", "meta-list"), 1, "dataset.json: must be a JSON object"),
    (("validate", "meta-string"), 1, "'synthetic' is 'maybe'; it must be true or false"),
    (
        ("replay", "--date", str(demo_day(1)), "--ccg", "atlantis"),
        1,
        "CCG 'atlantis' is not in this data set",
    ),
    (("network", "--network", "garbage.npz"), 1, "garbage.npz: not a Bluelight network file (a .npz archive"),
    (("worker", "--url", "notaurl"), 1, "'notaurl' is not a Redis URL"),
    (("replay", "--date", str(demo_day(1)), "--url", "http://127.0.0.1:6379"), 1, "is not a Redis URL"),
    (("serve", "--url", "redis://host:notaport"), 1, "Port could not be cast to integer value as 'notaport'"),
]


def test_a_redis_database_out_of_range_is_named() -> None:
    from workers.embedded import private_redis

    with private_redis() as url:
        code, stderr = bluelight(
            "replay", "--date", str(demo_day(1)), "--url", url.rsplit("/", 1)[0] + "/99", cwd=Path.cwd()
        )
    assert code == 1 and "DB index is out of range" in stderr and "Traceback" not in stderr


@pytest.mark.parametrize(("args", "code", "message"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_gets_one_clear_line(files: Path, args: tuple[str, ...], code: int, message: str) -> None:
    got, stderr = bluelight(*args, cwd=files)
    assert "Traceback" not in stderr, stderr
    assert got == code and message in " ".join(stderr.split()), stderr
    assert (files / "two-files" / "vehicles.csv").exists()  # nothing already stored was lost


def test_validate_lists_as_many_problems_as_asked(tmp_path: Path) -> None:
    demo = read_dataset(bundled_demo_path())
    moved = type(demo)(
        demo.incidents.assign(lat=demo.incidents["lat"] + 5),
        demo.responses,
        demo.vehicles,
        demo.stations,
        demo.hospitals,
        demo.meta,
    )
    write_dataset(moved, tmp_path / "outside")  # every incident 550 km north of London
    code, stderr = bluelight("validate", "outside", "--max-problems", "300", cwd=tmp_path)
    lines = stderr.strip().splitlines()
    assert code == 1 and f"{len(demo.incidents):,} problem(s)" in lines[0]
    assert len(lines) == 1 + 300 + 1 and "--max-problems N` lists N" in lines[-1]
    assert sum("is outside London" in line for line in lines) == 300
