"""Grid search of the synthetic world's free parameters against published response times (SYNTHETIC world).

Reads the search's inputs (``core/data/synth/calibration_search.json``: grid, weeks, seed, targets), generates
the weeks at every grid point (``--jobs`` processes), prints the table and writes every row and the best point
to ``core/data/synth/calibration_result.json``. ``--apply`` also writes the best values into
``london_2016.json``, so that what was chosen is exactly what was searched. See :mod:`core.simulation.synth.calibrate`.

Run: ``python scripts/calibrate_synthetic.py [--search FILE] [--out FILE] [--jobs 2] [--apply]``
"""

from __future__ import annotations

import argparse
import json
import re
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import date
from importlib import resources
from pathlib import Path
from typing import Any

from core.dispatch.stack import PRIORITY
from core.io import open_engine
from core.records.calibration import AMBSYS_MONTH, published_arp
from core.routing.engine import RoutingEngine
from core.simulation.synth import generate_dataset, read_synth_config
from core.simulation.synth.calibrate import Value, apply_parameters, grid_search, pooled_figures

SYNTH = Path(str(resources.files("core") / "data" / "synth"))
_ENGINE: list[RoutingEngine] = []
_SEARCH: dict[str, Any] = {}


def _start(search: dict[str, Any]) -> None:
    _ENGINE.append(open_engine())
    _SEARCH.update(search)


def evaluate(point: dict[str, Value]) -> dict[str, float]:
    """The pooled figures of the search's weeks generated with ``point``'s parameters.

    Week ``k`` is generated with seed ``seed + k``: with one seed every week would draw the same random day
    effects (the first seven of the stream), and the weeks would be one random week eight times over.
    """
    config = apply_parameters(read_synth_config(), point)
    weeks = [date.fromisoformat(w) for w in _SEARCH["weeks"]]
    seed = int(_SEARCH["seed"])
    return pooled_figures(
        generate_dataset(_ENGINE[0], start=w, days=7, seed=seed + k, config=config)
        for k, w in enumerate(weeks)
    )


def targets_of(search: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The search's targets with every ``published`` reference resolved from the bundled AmbSYS extract."""
    published = published_arp()
    out = {}
    for key, t in search["targets"].items():
        t = dict(t)
        if "published" in t:
            arp, field = t["published"].split()
            t["value"] = published[arp][field]
            t["source"] = f"AmbSYS LAS {AMBSYS_MONTH[0]}-{AMBSYS_MONTH[1]:02d} {arp} (proxy), OGL v3"
        out[key] = t
    return out


def apply_to_config(best: dict[str, Value], path: Path) -> None:
    """Write the chosen values into the calibration file (each field must occur exactly once there).

    A field the file gives as a category (``"divert_from": "green2"``) is a stack rank: it gets the name of the
    category at that rank (:data:`core.dispatch.stack.PRIORITY`).
    """
    text = path.read_text()
    for name, value in best.items():
        field = name.rsplit(".", 1)[-1]
        if not isinstance(value, (int, float)):
            raise SystemExit(f"{path.name}: field {field!r} is one value per level; set it by hand")
        number = re.compile(rf'("{re.escape(field)}": )[-0-9.eE]+')
        category = re.compile(rf'("{re.escape(field)}": )"(?:{"|".join(PRIORITY)})"')
        if len(number.findall(text)) == 1:
            shown = str(int(value)) if float(value).is_integer() else repr(float(value))
            text = number.sub(rf"\g<1>{shown}", text)
        elif len(category.findall(text)) == 1:
            rank = next(c for c, r in PRIORITY.items() if r == round(value))
            text = category.sub(rf'\g<1>"{rank}"', text)
        else:
            raise SystemExit(f"{path.name}: field {field!r} is not there exactly once; set it by hand")
    path.write_text(text)


def main() -> None:
    """Run the search (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--search", type=Path, default=SYNTH / "calibration_search.json")
    parser.add_argument("--out", type=Path, default=SYNTH / "calibration_result.json")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--apply", action="store_true", help="write the best values into london_2016.json")
    args = parser.parse_args()
    search = json.loads(args.search.read_text())
    targets = targets_of(search)
    began = time.perf_counter()
    print(
        f"SYNTHETIC world, weeks from {', '.join(search['weeks'])}, seed {search['seed']}; grid {search['grid']}"
    )
    with ProcessPoolExecutor(args.jobs, initializer=_start, initargs=(search,)) as pool:
        rows, best = grid_search(evaluate, search["grid"], targets, mapper=pool.map)
    keys = list(targets)
    print(
        " ".join(f"{n.rsplit('.', 1)[-1]:>14s}" for n in search["grid"])
        + " "
        + " ".join(f"{k:>17s}" for k in keys)
        + f" {'loss':>8s}"
    )
    for r in rows:
        print(
            " ".join(
                f"{v:14g}" if isinstance(v, (int, float)) else f"{v!s:>14}" for v in r.parameters.values()
            )
            + " "
            + " ".join(f"{r.figures[k]:17.3g}" for k in keys)
            + f" {r.loss:8.3f}"
        )
    print("targets " + " ".join(f"{k} {t['value']:g}" for k, t in targets.items()))
    print(f"best: {best.parameters} (loss {best.loss:.3f}); {time.perf_counter() - began:.0f} s")
    args.out.write_text(
        json.dumps(
            {
                "search": args.search.name,
                "run": date.today().isoformat(),
                "runtime_s": round(time.perf_counter() - began),
                "targets": targets,
                "rows": [r.__dict__ for r in rows],
                "best": best.__dict__,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {args.out}")
    if args.apply:
        config = read_synth_config()
        changed = {k: v for k, v in best.parameters.items() if apply_parameters(config, {k: v}) != config}
        apply_to_config(changed, SYNTH / "london_2016.json")
        print(f"wrote {changed} into london_2016.json (the other best values were there already)")


if __name__ == "__main__":
    main()
