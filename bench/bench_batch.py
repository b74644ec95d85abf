"""Decision epochs in the closed loop: KPIs against the historical model over seeds, and the cost of an epoch.

    python bench/bench_batch.py [--days 2016-01-01,2016-01-06] [--seeds 5] [--batch-s 60]
                                [--configs one-call:ssi,batch:ssi,batch:osi,batch:psi,batch:rr]

SYNTHETIC. For each day and seed the same calls are dispatched by the historical-dispatcher model and by each
configuration (``one-call:M``: the closed loop's auction one call at a time; ``batch:M``: decision epochs every
``--batch-s`` seconds allocated by M; study weights). Each KPI is the configuration's minus the historical value on
the same seed; the table gives their mean over seeds with a t-based 95% CI (n = seeds). Lower-category means are
over calls that a vehicle reached, so a configuration that serves more of them before a welfare callback closes
them is compared on more calls (their counts are printed).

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
from core.closed_loop import LOWER_GROUPS
from core.dispatchers import AuctionPolicy
from core.incidents import Dataset
from core.io.geography import load_geography
from core.io.network import load_london
from core.kpis import response_times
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
    configs = [tuple(c.split(":")) for c in args.configs.split(",")]
    for day in (date.fromisoformat(d) for d in args.days.split(",")):
        diffs: dict[str, dict[str, list[float]]] = {f"{k}:{m}": {x: [] for x in KPIS} for k, m in configs}
        hist_kpis: dict[str, list[float]] = {x: [] for x in KPIS}
        times: dict[str, list[float]] = {f"{k}:{m}": [] for k, m in configs}
        epochs: dict[str, list[int]] = {f"{k}:{m}": [] for k, m in configs}
        for seed in range(1, args.seeds + 1):
            hist = kpis(generate_dataset(engine, start=day, days=1, seed=seed))
            for x in KPIS:
                hist_kpis[x].append(hist[x])
            for kind, mech in configs:
                name = f"{kind}:{mech}"
                batch = BatchRules(every_s=args.batch_s, mechanism=mech) if kind == "batch" else None
                policy = AuctionPolicy(engine, read_weights("study"), ccg_codes=ccgs,
                                       mechanism=ONE_CALL_EQUIVALENT.get(mech, mech))  # fmt: skip
                t0 = time.perf_counter()
                ds = generate_dataset(engine, start=day, days=1, seed=seed, policy=policy, batch=batch)
                times[name].append(time.perf_counter() - t0)
                epochs[name].append(int(ds.meta.extra.get("batches", 0)))
                got = kpis(ds)
                for x in KPIS:
                    diffs[name][x].append(got[x] - hist[x])
        print(
            f"\n{day} (SYNTHETIC), {args.seeds} seeds; configuration minus historical, mean (95% CI over seeds)"
        )
        print(f"{'KPI':18s} {'historical':>11s} " + " ".join(f"{n:>27s}" for n in diffs))
        for x in KPIS:
            cells = []
            for n in diffs:
                m, lo, hi = ci(diffs[n][x])
                cells.append(f"{m:+9.1f} ({lo:+8.1f}, {hi:+8.1f})")
            print(f"{x:18s} {np.mean(hist_kpis[x]):11.1f} " + " ".join(f"{c:>27s}" for c in cells))
        base = np.mean(times.get("one-call:ssi", [float("nan")]))
        for n in diffs:
            per_epoch = (np.mean(times[n]) - base) / max(np.mean(epochs[n]), 1) * 1e3 if epochs[n][0] else 0.0
            print(f"  {n:14s} simulated day {np.mean(times[n]):6.1f} s (target <= 120 s: "
                  f"{'met' if max(times[n]) <= 120 else 'MISSED'}); {np.mean(epochs[n]):,.0f} epochs, "
                  f"{per_epoch:.2f} ms per epoch beyond the one-call run")  # fmt: skip


if __name__ == "__main__":
    main()
