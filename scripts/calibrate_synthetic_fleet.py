"""Grid search of the synthetic fleet size against the published Category A performance (SYNTHETIC world).

The synthetic year is calibrated to LAS 2016's published "about 65% of Category A reached within 8 minutes". Its
driving times come from the bundled ``blue-light`` profile, so when that profile changes (as when it was fitted to
real LFB journeys) the other free parameters must be searched again. The fleet size (``fleet.aeu_units`` and
``fleet.fru_units`` in ``core/data/synth/london_2016.json``, both assumptions) is the one searched here: every
candidate scales both by the same factor, generates the same weeks (seed 2016; by default the first full week of
each quarter, so that winter and summer demand both count: one busy winter week alone calibrates the year too
slow) and reports the pooled figures. The factor whose share within 8 minutes is nearest 65% is printed; writing
it into the file is left to the person running this, with the table in its ``fleet.source``.

Run: ``python scripts/calibrate_synthetic_fleet.py [--factors 0.6,0.7,0.8] [--weeks 2016-01-04,2016-07-04]``
"""

from __future__ import annotations

import argparse
import dataclasses
from datetime import date

import pandas as pd

from core.io import load_london
from core.kpis import response_times, summarise
from core.routing import RoutingEngine
from core.synth import generate_dataset, read_synth_config

TARGET_WITHIN_8 = 0.65


def main() -> None:
    """Print the grid (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--factors", default="0.6,0.7,0.8,0.9,1.0")
    parser.add_argument("--weeks", default="2016-01-04,2016-04-04,2016-07-04,2016-10-03", help="first days")
    parser.add_argument("--seed", type=int, default=2016)
    args = parser.parse_args()
    engine = RoutingEngine(load_london())
    config = read_synth_config()
    rows = []
    weeks = [date.fromisoformat(d) for d in args.weeks.split(",")]
    print(f"SYNTHETIC: the weeks from {', '.join(map(str, weeks))}, seed {args.seed}; fleet {config.fleet.aeu_units} "
          f"AEU + {config.fleet.fru_units} FRU x factor")  # fmt: skip
    columns = ("AEU", "FRU", "A within 8", "A mean", "A p90", "green1 mean")
    print(f"{'factor':>6s} " + " ".join(f"{c:>{max(len(c), 5)}s}" for c in columns))
    for factor in (float(f) for f in args.factors.split(",")):
        fleet = dataclasses.replace(
            config.fleet,
            aeu_units=round(config.fleet.aeu_units * factor),
            fru_units=round(config.fleet.fru_units * factor),
        )
        times = pd.concat([
            response_times(generate_dataset(engine, start=w, days=7, seed=args.seed,
                                            config=dataclasses.replace(config, fleet=fleet)))
            for w in weeks
        ])  # fmt: skip
        s = summarise(times)
        a, g1 = s["A"], s.get("green1")
        rows.append((abs(a.within_target - TARGET_WITHIN_8), factor))
        print(f"{factor:6.2f} {fleet.aeu_units:5d} {fleet.fru_units:5d} {a.within_target:10.1%} {a.mean_s:7.0f} "
              f"{a.p90_s:6.0f} {g1.mean_s if g1 else float('nan'):11.0f}")  # fmt: skip
    best = min(rows)[1]
    print(f"nearest to {TARGET_WITHIN_8:.0%} within 8 minutes: factor {best:.2f}")


if __name__ == "__main__":
    main()
