"""What a benchmark measured, written as JSON for the docs' performance page (``docs/performance.md``).

Each benchmark calls :func:`write_result` once with its rows: what was measured, the number and its unit, the
target and whether it was met, and n. The file ``bench/results/NAME.json`` also says when, on which commit and
how fast the machine was (a benchmark that probes it passes ``probe_s``). The docs build reads every such file;
no timing is typed by hand.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

__all__ = ["RESULTS", "commit", "write_result"]

RESULTS = Path(__file__).parent / "results"
"""Where the results go (``BLUELIGHT_BENCH_RESULTS`` overrides it, e.g. for a trial run)."""


def commit() -> str:
    """The checked-out commit, marked when the tracked files (other benchmarks' results aside) differ from it."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!bench/results"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")


def write_result(
    name: str, title: str, rows: list[dict[str, Any]], *, probe_s: float | None = None, data: str = ""
) -> Path:
    """Write ``NAME.json``; each row has ``what, measured, unit`` and optionally ``target, met, n``."""
    folder = Path(os.environ.get("BLUELIGHT_BENCH_RESULTS", RESULTS))
    folder.mkdir(parents=True, exist_ok=True)
    doc = {
        "benchmark": name,
        "title": title,
        "when": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": commit(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "probe_s": probe_s,
        "data": data,
        "rows": rows,
    }
    path = folder / f"{name}.json"
    path.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {path}")
    return path
