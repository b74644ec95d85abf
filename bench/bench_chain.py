"""The whole chain in one run: generate a synthetic span, evaluate its Category A calls in one process, then through
real workers; one table, dated and with the commit, also written to bench/results/chain.json for the docs.

    python bench/bench_chain.py [--days 366] [--seed 2016] [--workers 2] [--out DIR | --data DIR] [--quick]

Each stage runs in its own process, so its peak memory is its own. ``--data`` evaluates a span generated earlier
(by ``--out``) without generating it again, so that the evaluation's runs can be repeated in minutes. Targets
(issue 16, this 2-core machine, the whole year): generation <= 600 s; the evaluation <= 120 s in one process
(>= 3,700 calls/s) with peak memory <= 2.5 GB; through 2 workers <= 75 s including their start-up. The machine's
speed is printed beside them (:mod:`speed_probe`: a fixed workload's time before and after, and the share of CPU time
the hypervisor took during each stage), since it alone has changed these times by up to 3x.

The one process evaluates what the workers do (the corrected estimator, London-wide bidders), and every call's
result is checked to be the same both ways. The year through 2 workers, start-up included, is set beside the one
process with its own imports, read and set-up included too (target: 1.6x), with the best speed-up the workers'
start-up leaves: their first result's time plus half the one process's evaluation, and the most the machine's two
cores give at all, before and after (:func:`speed_probe.two_cores`: two probes at once against one). The same
calls go through a pool too (``bluelight worker --processes N``: one read and set-up, then N forked workers), with
the memory of each way's workers at the end (proportional set size: pages shared by the pool's workers counted
once).

Then (issue 36), unless ``--quick``: the controls' cost, ``experiment --condition 1M-nC --all`` on a generated
January with its controls (the first run on a data set whose control worlds no run kept, the first after a
``generate`` that made them beside the data set, a later run that reads them back) and with ``--no-bias`` (target:
at most 2x), with what making them beside costs ``generate``; and a sweep, ``closed-loop-compare --seeds 4`` (a
week, closest and ssi) through 1 and through 2 workers (:mod:`bench_sweeps`; target: 2 workers at least 1.8x
faster, identical results).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import sys
import tempfile
import time
from datetime import date, datetime, timedelta
from pathlib import Path
from typing import Any

from results import commit, write_result
from speed_probe import Steal, probe_s, two_cores

START = date(2016, 1, 1)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def generate(out: Path, days: int, seed: int) -> dict[str, Any]:
    """Stage 1: the synthetic span, written as Parquet."""
    from core.io import open_engine
    from core.io.dataset import write_dataset
    from core.simulation.synth import generate_dataset

    engine = open_engine()
    t0 = time.perf_counter()
    ds = generate_dataset(engine, start=START, days=days, seed=seed)
    seconds = time.perf_counter() - t0
    write_dataset(ds, out)
    return {"seconds": seconds, "n": len(ds.incidents), "peak_mb": _peak_mb()}


WORKERS_ESTIMATOR = {"estimator": "corrected", "neighbourhood": "london"}
"""What :func:`workers.queue.submit_calls` evaluates by default: the one process evaluates the same, so that the two
are compared on the same work and their results checked equal."""


def evaluate(data: Path) -> dict[str, Any]:
    """Stage 2: every Category A call in this process, from its imports and reading the data to the calls table."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    assert "core" not in sys.modules, (
        "the one process's clock starts before its imports: none may be loaded yet"
    )
    from core.io import open_engine, read_dataset
    from core.study.calls import calls_fingerprint
    from core.study.evaluation import CallEvaluator

    ds = read_dataset(data)
    evaluator = CallEvaluator(ds, open_engine(), **WORKERS_ESTIMATOR)
    ids = _category_a(ds)
    t1 = time.perf_counter()
    calls = evaluator.evaluate_many(ids)
    t2 = time.perf_counter()
    return {
        "seconds": t2 - t1,
        "setup_s": t1 - t0,
        "cpu_s": time.process_time() - cpu0,
        "n": len(calls),
        "peak_mb": _peak_mb(),
        "fingerprint": calls_fingerprint(calls),
        "digest": _results_digest(calls),
        "label": ds.meta.label,
        "days": ds.incidents["call_time"].dt.normalize().nunique(),
    }


def _results_digest(calls: Any) -> str:
    """A digest of what each call's result says (vehicles, bidders, times to the microsecond), in incident order:
    the same for the one process's calls table and the rows the workers stored (each value hashed as its text)."""
    import hashlib

    import pandas as pd

    frame = calls.sort_values("incident_id", kind="stable")
    text = frame[["incident_id", "historical_vehicle", "winner_vehicle", "n_bidders"]].astype(str)
    times = frame[["historical_travel_s", "winner_travel_s"]].astype(float).round(6).astype(str)
    hashed = pd.util.hash_pandas_object(pd.concat([text, times], axis=1), index=False)
    return hashlib.sha1(hashed.to_numpy().tobytes()).hexdigest()[:16]


def _pss_mb(pids: list[int]) -> float:
    """The memory of processes ``pids`` and their children, shared pages split between their sharers (Linux's
    proportional set size, MB); NaN where /proc cannot tell."""
    seen, todo, total = set(), list(pids), 0.0
    while todo:
        pid = todo.pop()
        if pid in seen:
            continue
        seen.add(pid)
        try:
            rollup = Path(f"/proc/{pid}/smaps_rollup").read_text()
            todo += [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        except OSError:
            return float("nan")
        total += next(int(line.split()[1]) for line in rollup.splitlines() if line.startswith("Pss:")) / 1024
    return total


def through_workers(data: Path, n_workers: int, pool: bool = False) -> dict[str, Any]:
    """Stage 3: the same calls through ``n_workers`` real rq workers on a private Redis, start-up included.

    ``pool``: one ``bluelight worker --processes n_workers``, whose workers are forked after its one read."""
    from core.io import read_dataset
    from core.study.span import known
    from workers.embedded import private_redis, spawn_workers
    from workers.queue import connect, submit_calls, wait
    from workers.results import Progress, read_progress, read_results

    ds = read_dataset(data)
    ids = _category_a(ds)
    fingerprint = known(data, ds)[0].fingerprint  # and stamped: a worker then reads only its spans
    call_times = ds.incidents.set_index("incident_id")["call_time"].loc[ids].tolist()
    first: list[float] = []

    def note_first(progress: Progress) -> None:
        if progress.done and not first:
            first.append(time.perf_counter() - t0)

    with private_redis() as url:
        conn = connect(url)
        t0, cpu0, redis0 = time.perf_counter(), _cpu_s(resource.RUSAGE_CHILDREN), _redis_cpu_s(conn)
        own0 = time.process_time()
        with spawn_workers(url, n_workers, data_dir=data, pool=pool) as procs:
            run = submit_calls(
                conn,
                dataset=fingerprint,
                incident_ids=ids,
                label="chain",
                call_times=call_times,
                **WORKERS_ESTIMATOR,
            )
            assert wait(conn, run.run_id, timeout_s=7200, poll_s=0.2, on_progress=note_first), read_progress(
                conn, run.run_id
            )
            seconds = time.perf_counter() - t0
            own, redis_s = time.process_time() - own0, _redis_cpu_s(conn) - redis0
            memory = _pss_mb([p.pid for p in procs])
        # the workers' CPU time, now that they have been waited for
        workers_s = _cpu_s(resource.RUSAGE_CHILDREN) - cpu0
        digest = _results_digest(read_results(conn, run.run_id))
    return {
        "seconds": seconds,
        "n": len(ids),
        "peak_mb": float("nan"),
        "pss_mb": memory,
        "first_s": first[0] if first else seconds,
        "jobs": len(run.job_ids),
        "digest": digest,
        "cpu_s": workers_s + redis_s + own,
    }


def _cpu_s(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def _redis_cpu_s(conn: Any) -> float:
    """CPU seconds the Redis server has used since it started (its INFO's)."""
    info = conn.info("cpu")
    return float(info["used_cpu_user"]) + float(info["used_cpu_sys"])


def controls(month: Path) -> dict[str, Any]:
    """Stage 4: a generated January, then the experiment on it with its controls (the default) and without.

    The month is generated twice through ``bluelight generate``, with ``--no-controls`` and with its control worlds
    made beside it (:mod:`bluelight.ahead`), each with a worlds folder of its own. The experiment runs with its
    controls on the first, whose worlds no run kept (made beside the evaluation), on the second (made by
    ``generate``), on the first again (kept by its first run), and with ``--no-bias``.
    """
    import os
    import subprocess
    import sys

    def bluelight(worlds: str, *args: str | Path) -> float:
        env = {**os.environ, "BLUELIGHT_WORLDS": str(month / worlds)}
        t0 = time.perf_counter()
        cmd = [sys.executable, "-m", "bluelight", *map(str, args)]
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        return time.perf_counter() - t0

    january = ("--start", "2016-01-01", "--days", "31")
    only, beside = month / "data", month / "data-beside"
    seconds = {
        "generate": bluelight("none", "generate", *january, "--out", only, "--no-controls"),
        "generate, beside": bluelight("by-generate", "generate", *january, "--out", beside),
    }
    experiment = ("experiment", "--condition", "1M-nC", "--all")
    for name, worlds, data, extra in (
        ("first", "by-experiment", only, []),
        ("after generate", "by-generate", beside, []),
        ("kept", "by-experiment", only, []),
        ("without", "none", only, ["--no-bias"]),
    ):
        out = month / "out" / name.replace(" ", "-")
        seconds[name] = bluelight(worlds, *experiment, "--data", data, *extra, "--out", out)
    return seconds


def sweep() -> dict[str, Any]:
    """Stage 5: ``closed-loop-compare --seeds 4`` through 1 and through 2 workers (start-up included)."""
    from bench_sweeps import through, timeless

    from core.closed_loop.comparison import comparison_items

    items = comparison_items(["week"], ["closest", "ssi"], 4)
    one_s, one, _ = through(1, items)
    two_s, two, peak = through(2, items)
    return {"one_s": one_s, "two_s": two_s, "same": timeless(one) == timeless(two), "peak_mb": peak}


def _category_a(ds: Any) -> list[str]:
    from core.records.categories import CATEGORY_A

    inc = ds.incidents.sort_values("call_time", kind="stable")
    return inc.loc[inc["category"].isin([c.value for c in CATEGORY_A]), "incident_id"].astype(str).tolist()


def _in_child(fn: Any, *args: Any) -> dict[str, Any]:
    """``fn(*args)`` in a process of its own, with the share of CPU time the hypervisor took meanwhile."""
    steal = Steal()
    with mp.get_context("spawn").Pool(1) as pool:
        result: dict[str, Any] = pool.apply(fn, args)
    return {**result, "steal": steal.share()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, default=366)
    ap.add_argument("--seed", type=int, default=2016)
    ap.add_argument("--workers", type=int, default=2)
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--out", type=Path, help="where the generated data set goes (default: a temp dir)")
    where.add_argument(
        "--data", type=Path, help="a data set generated earlier: evaluate it, generate nothing"
    )
    ap.add_argument("--quick", action="store_true", help="leave out the controls' and the sweep's stages")
    args = ap.parse_args()
    probe_before, cores_before = probe_s(), two_cores()
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or args.out or Path(tmp) / "data"
        gen = None if args.data else _in_child(generate, data, args.days, args.seed)
        one = _in_child(evaluate, data)
        many = _in_child(through_workers, data, args.workers)
        pooled = _in_child(through_workers, data, args.workers, True)
        ctl = None if args.quick else _in_child(controls, Path(tmp) / "month")
        swept = None if args.quick else _in_child(sweep)
    probe_after, cores_after = probe_s(), two_cores()
    year = one["days"] >= 365
    span = (
        f"{args.data}: {one['label']}"
        if args.data
        else (f"SYNTHETIC {START} to {START + timedelta(days=args.days - 1)} (seed {args.seed})")
    )
    print(
        f"bench_chain, {datetime.now().astimezone():%Y-%m-%d %H:%M %Z}, commit {commit()}, this machine; {span}"
    )
    print(
        f"machine speed (bench/speed_probe.py, lower is faster): {probe_before:.2f} s before, "
        f"{probe_after:.2f} s after; two cores at once did x{cores_before:.2f} and x{cores_after:.2f} the work of one"
    )
    rows = (
        [
            ("generate (simulate)", gen, "incidents", "<= 600 s" if year else "", gen["seconds"] <= 600),
        ]
        if gen
        else []
    )
    rows += [
        (
            "evaluate, one process",
            one,
            "calls",
            "<= 120 s, >= 3,700/s" if year else "",
            one["seconds"] <= 120,
        ),
        (
            f"evaluate, {args.workers} workers (start-up included)",
            many,
            "calls",
            "<= 75 s" if year else "",
            many["seconds"] <= 75,
        ),
        (
            f"evaluate, a pool of {args.workers} workers (worker --processes {args.workers}, start-up included)",
            pooled,
            "calls",
            "<= 75 s" if year else "",
            pooled["seconds"] <= 75,
        ),
    ]
    same = one["digest"] == many["digest"] == pooled["digest"]
    speedup = one["seconds"] / many["seconds"]
    one_s = one["seconds"] + one["setup_s"]
    with_setup = one_s / many["seconds"]
    extra: list[dict[str, Any]] = [
        {
            "what": "the one process's CPU time, from its imports to the calls table",
            "measured": one["cpu_s"],
            "unit": "s",
        }
    ]
    for what, m in ((f"{args.workers} workers'", many), (f"a pool of {args.workers} workers'", pooled)):
        extra += [
            {
                "what": f"{what} CPU time over the one process's (workers, Redis, submitting and waiting)",
                "measured": m["cpu_s"] / one["cpu_s"],
                "unit": "x",
            },
            {
                "what": f"{what} use of the {args.workers} cores (that CPU time over {args.workers} x their seconds)",
                "measured": m["cpu_s"] / (args.workers * m["seconds"]),
                "unit": "",
            },
            {
                "what": f"{what} speed-up over one process, both with their start-up",
                "measured": one_s / m["seconds"],
                "unit": "x",
                "target": ">= 1.6" if year else "",
                "met": one_s / m["seconds"] >= 1.6 if year else None,
            },
            {
                "what": f"{what} first result, after they were started",
                "measured": m["first_s"],
                "unit": "s",
            },
            {
                "what": f"{what} memory at the end (proportional set size, summed)",
                "measured": m["pss_mb"],
                "unit": "MB",
            },
        ]
    extra += [
        {
            "what": "the most two cores gave at all: two speed probes at once over one (the mean of before and after)",
            "measured": (cores_before + cores_after) / 2,
            "unit": "x",
        },
        {
            "what": "best speed-up the workers' start-up leaves (first result + half the evaluation)",
            "measured": one_s / (many["first_s"] + one["seconds"] / 2),
            "unit": "x",
        },
        {
            "what": "the same result for every call in one process, through the workers and through the pool",
            "measured": same,
            "unit": "",
            "met": same,
        },
    ]
    if ctl:
        without = ctl["without"]
        extra += [
            {
                "what": "generate a month, the data set only (--no-controls)",
                "measured": ctl["generate"],
                "unit": "s",
            },
            {
                "what": "generate a month with its control worlds beside it (the default)",
                "measured": ctl["generate, beside"],
                "unit": "s",
            },
            {
                "what": "generate: with the control worlds over without",
                "measured": ctl["generate, beside"] / ctl["generate"],
                "unit": "x",
            },
            {
                "what": "experiment 1M-nC --all with its controls, no world kept (made beside the evaluation)",
                "measured": ctl["first"],
                "unit": "s",
            },
            {
                "what": "experiment 1M-nC --all with its controls, the first run after generate made its worlds",
                "measured": ctl["after generate"],
                "unit": "s",
            },
            {
                "what": "experiment 1M-nC --all with its controls, the control worlds kept by a run before",
                "measured": ctl["kept"],
                "unit": "s",
            },
            {"what": "experiment 1M-nC --all --no-bias", "measured": without, "unit": "s"},
        ]
        for name, when in (
            ("first", "the first run on a data set whose control worlds no run kept"),
            ("after generate", "the first run on a data set generated with them"),
            ("kept", "a later run, the control worlds read back"),
        ):
            ratio = ctl[name] / without
            extra.append(
                {
                    "what": f"controls' cost: with over without ({when})",
                    "measured": ratio,
                    "unit": "x",
                    "target": "<= 2",
                    "met": ratio <= 2,
                }
            )
    if swept:
        fold = swept["one_s"] / swept["two_s"]
        extra += [
            {
                "what": "closed-loop-compare --seeds 4 through 1 worker",
                "measured": swept["one_s"],
                "unit": "s",
            },
            {
                "what": "closed-loop-compare --seeds 4 through 2 workers",
                "measured": swept["two_s"],
                "unit": "s",
            },
            {
                "what": "sweep: 2 workers over 1",
                "measured": fold,
                "unit": "x",
                "target": ">= 1.8",
                "met": fold >= 1.8,
            },
            {
                "what": "sweep: identical results through 1 and 2 workers",
                "measured": swept["same"],
                "unit": "",
                "met": swept["same"],
            },
            {"what": "a sweep worker's peak memory", "measured": swept["peak_mb"], "unit": "MB"},
        ]
    print(
        f"| stage | items | seconds | per second | peak memory | CPU stolen | target | {'met' if year else ''} |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for label, m, unit, target, met in rows:
        peak = "" if m["peak_mb"] != m["peak_mb"] else f"{m['peak_mb']:,.0f} MB"
        verdict = ("met" if met else "MISSED") if target else ""
        print(
            f"| {label} | {m['n']:,} {unit} | {m['seconds']:,.1f} | {m['n'] / m['seconds']:,.0f} | {peak} | "
            f"{m['steal']:.0%} | {target} | {verdict} |"
        )
    write_result(
        "chain",
        "The chain: generate, then evaluate every Category A call in one process and through the workers",
        [
            {
                "what": label,
                "measured": m["seconds"],
                "unit": "s",
                "items": m["n"],
                "target": target,
                "met": bool(met) if target else None,
                "n": 1,
            }
            for label, m, _unit, target, met in rows
        ]
        + extra,
        probe_s=probe_after,
        data=span,
    )
    print(
        f"\nread + set-up before the one-process evaluation: {one['setup_s']:.1f} s; memory target <= 2,500 MB: "
        f"{'met' if one['peak_mb'] <= 2500 else 'MISSED'}; calls table {one['fingerprint']}; "
        f"workers' speed-up over one process: x{speedup:.2f} (x{with_setup:.2f} with the one process's set-up); "
        "their first result "
        f"{many['first_s']:.1f} s after they were started (start-up and a job's first batch), in "
        f"{many['jobs']} jobs"
    )
    for row in extra:
        value = row["measured"]
        shown = f"{value:.2f}" if isinstance(value, float) else str(value)
        target = (
            f" (target {row['target']}: {'met' if row.get('met') else 'MISSED'})" if row.get("target") else ""
        )
        print(f"{row['what']}: {shown} {row['unit']}{target}")


if __name__ == "__main__":
    main()
