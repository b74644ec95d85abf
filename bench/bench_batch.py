"""Decision epochs and move-up in the closed loop: KPIs against the historical model over seeds, and their cost.

    python bench/bench_batch.py [--days 2016-01-01,2016-01-06] [--seeds 5]
                                [--configs ssi,ssi/60s,osi/60s,psi/60s,rr/60s]
    python bench/bench_batch.py --configs closest,ssi/60s,ssi/60s+none,ssi/60s+auction,ssi/60s+compliance

SYNTHETIC. :func:`core.closed_loop.comparison.compare` on one-day cases (its docstring says how the effects
and their CIs are made; n = seeds). Configurations are ``MECHANISM[/EPOCHs][+RELOCATION]``: ``ssi`` one call
at a time (the study), ``closest`` nearest-available, ``ssi/60s`` decision epochs every 60 s, ``+auction`` move-up.

Targets (issue 14): a closed-loop day with epochs every 60 s and move-up in <= 2 minutes (each configuration's
simulated day is timed; an epoch's cost is the time beyond the one-call ``ssi`` run per epoch).
"""

from __future__ import annotations

import argparse
import sys
from datetime import date

import numpy as np

from core.closed_loop.comparison import KPIS, Case, Config, compare
from core.io import open_engine
from core.simulation.sweep import in_process


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", default="2016-01-01,2016-01-06")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--configs", default="ssi,ssi/60s,osi/60s,psi/60s,rr/60s")
    args = ap.parse_args()
    configs = [Config.parse(c) for c in args.configs.split(",")]
    cases = [Case(d, date.fromisoformat(d)) for d in args.days.split(",")]
    engine = open_engine()
    shown = in_process(
        engine, progress=lambda item: print(item["case"]["label"], "seed", item["seed"], file=sys.stderr)
    )
    table = compare(engine, cases=cases, configs=configs, seeds=range(1, args.seeds + 1), mapper=shown)
    names = [c.name for c in configs]
    for case in cases:
        t = table[table["case"] == case.label]
        print(
            f"\n{case.label} (SYNTHETIC), {args.seeds} seeds; configuration minus historical, mean (95% CI over seeds)"
        )
        print(f"{'KPI':20s} {'historical':>11s} " + " ".join(f"{n:>27s}" for n in names))
        for k in KPIS:
            rows = t[t["kpi"] == k].set_index("config").loc[names]
            cells = [f"{r.effect:+9.1f} ({r.ci_low:+8.1f}, {r.ci_high:+8.1f})" for r in rows.itertuples()]
            print(f"{k:20s} {rows['historical'].iloc[0]:11.1f} " + " ".join(f"{c:>27s}" for c in cells))
        per = t.drop_duplicates("config").set_index("config").loc[names]
        base = float(per.at["ssi", "simulate_s"]) if "ssi" in per.index else float("nan")
        for name, r in per.iterrows():
            epoch = (
                f"{(r['simulate_s'] - base) / r['epochs'] * 1e3:.2f} ms per epoch beyond the one-call ssi run"
                if r["epochs"] and np.isfinite(base)
                else "no epochs, or no one-call ssi run to compare with"
            )
            print(
                f"  {name!s:22s} simulated day {r['simulate_s']:6.1f} s (target <= 120 s: "
                f"{'met' if r['simulate_s'] <= 120 else 'MISSED'}); {r['epochs']:,.0f} epochs, {epoch}; "
                f"{r['relocations']:,.0f} relocations"
            )


if __name__ == "__main__":
    main()
