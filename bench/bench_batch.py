"""Decision epochs in the closed loop: KPIs against the historical model over seeds, and the cost of an epoch.

    python bench/bench_batch.py [--days 2016-01-01,2016-01-06] [--seeds 5] [--batch-s 60]
                                [--configs one-call:ssi,batch:ssi,batch:osi,batch:psi,batch:rr]
    python bench/bench_batch.py --configs batch:ssi,batch:ssi:auction,batch:ssi:compliance,one-call:closest

SYNTHETIC. For each day and seed the same calls are dispatched by the historical-dispatcher model and by each
configuration (``one-call:M``: the closed loop's auction one call at a time; ``batch:M``: decision epochs every
``--batch-s`` seconds allocated by M; study weights; a third part ``:R`` relocates the idle ambulances by
:mod:`core.relocation` policy R, with the demand of the week before). Each KPI is the configuration's minus the
historical value on the same seed; the table gives their mean over seeds with a t-based 95% CI (n = seeds).
Lower-category means are over calls that a vehicle reached, so a configuration that serves more of them before a
welfare callback closes them is compared on more calls (their counts are printed).

Target (issue 14): a closed-loop day with ``--batch-s 60`` in <= 2 minutes; the time per decision epoch is printed.
"""

from __future__ import annotations

import argparse
import time
from datetime import date

import numpy as np
from scipy import stats

from core.auctions import read_weights
from core.batch_dispatch import ONE_CALL_EQUIVALENT, BatchRules
from core.categories import CATEGORY_A
from core.closed_loop import LOWER_GROUPS, demand_surface
from core.dispatchers import AuctionPolicy
from core.incidents import Dataset
from core.io.geography import load_geography
from core.io.network import load_london
from core.kpis import response_times
from core.relocation import RelocationRules
from core.routing import RoutingEngine
from core.synth import generate_dataset

KPIS = (
    "A within 8 min",
    "A mean s",
    *(f"{g} mean s" for g in LOWER_GROUPS),
    *(f"{g} n" for g in LOWER_GROUPS),
)


def kpis(ds: Dataset) -> dict[str, float]:
    t = response_times(ds)
    a = t.loc[t["category"].isin([c.value for c in CATEGORY_A]), "response_s"].dropna()
    out = {"A within 8 min": float((a <= 480).mean() * 100), "A mean s": float(a.mean())}
    for g, cats in LOWER_GROUPS.items():
        s = t.loc[t["category"].isin(cats), "response_s"].dropna()
        out[f"{g} mean s"], out[f"{g} n"] = float(s.mean()), float(len(s))
    return out


def ci(x: list[float]) -> tuple[float, float, float]:
    m = float(np.mean(x))
    if len(x) < 2:
        return m, float("nan"), float("nan")
    half = float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x)))
    return m, m - half, m + half


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", default="2016-01-01,2016-01-06")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--batch-s", type=float, default=60.0)
    ap.add_argument("--configs", default="one-call:ssi,batch:ssi,batch:osi,batch:psi,batch:rr")
    args = ap.parse_args()
    engine = RoutingEngine(load_london())
    ccgs = load_geography().ccg_codes
    configs = [[*c.split(":"), "home"][:3] for c in args.configs.split(",")]
    names = [":".join(c) if c[2] != "home" else ":".join(c[:2]) for c in configs]
    for day in (date.fromisoformat(d) for d in args.days.split(",")):
        diffs: dict[str, dict[str, list[float]]] = {n: {x: [] for x in KPIS} for n in names}
        hist_kpis: dict[str, list[float]] = {x: [] for x in KPIS}
        times: dict[str, list[float]] = {n: [] for n in names}
        epochs: dict[str, list[int]] = {n: [] for n in names}
        moves: dict[str, list[int]] = {n: [] for n in names}
        for seed in range(1, args.seeds + 1):
            historical = generate_dataset(engine, start=day, days=1, seed=seed)
            hist = kpis(historical)
            for x in KPIS:
                hist_kpis[x].append(hist[x])
            for name, (kind, mech, where) in zip(names, configs, strict=True):
                batch = BatchRules(every_s=args.batch_s, mechanism=mech) if kind == "batch" else None
                policy = AuctionPolicy(engine, read_weights("study"), ccg_codes=ccgs,
                                       mechanism=ONE_CALL_EQUIVALENT.get(mech, mech))  # fmt: skip
                t0 = time.perf_counter()
                rules = RelocationRules(where)
                demand = demand_surface(engine, historical, start=day, seed=seed) if rules.moves else None
                ds = generate_dataset(engine, start=day, days=1, seed=seed, policy=policy, batch=batch,
                                      relocation=rules, demand=demand)  # fmt: skip
                times[name].append(time.perf_counter() - t0)
                epochs[name].append(int(ds.meta.extra.get("batches", 0)))
                moves[name].append(int(ds.meta.extra.get("relocations", 0)))
                got = kpis(ds)
                for x in KPIS:
                    diffs[name][x].append(got[x] - hist[x])
        print(
            f"\n{day} (SYNTHETIC), {args.seeds} seeds; configuration minus historical, mean (95% CI over seeds)"
        )
        print(f"{'KPI':18s} {'historical':>11s} " + " ".join(f"{n:>27s}" for n in names))
        for x in KPIS:
            cells = []
            for n in diffs:
                m, lo, hi = ci(diffs[n][x])
                cells.append(f"{m:+9.1f} ({lo:+8.1f}, {hi:+8.1f})")
            print(f"{x:18s} {np.mean(hist_kpis[x]):11.1f} " + " ".join(f"{c:>27s}" for c in cells))
        base = times.get("one-call:ssi")
        for n in diffs:
            per_epoch = "no one-call:ssi run to compare with"
            if base is not None:
                ms = (
                    (np.mean(times[n]) - np.mean(base)) / max(np.mean(epochs[n]), 1) * 1e3
                    if epochs[n][0]
                    else 0
                )
                per_epoch = f"{ms:.2f} ms per epoch beyond the one-call run"
            print(f"  {n:20s} simulated day {np.mean(times[n]):6.1f} s (target <= 120 s: "
                  f"{'met' if max(times[n]) <= 120 else 'MISSED'}); {np.mean(epochs[n]):,.0f} epochs, "
                  f"{per_epoch}; {np.mean(moves[n]):,.0f} relocations")  # fmt: skip


if __name__ == "__main__":
    main()
