"""``bluelight experiment``, ``benchmark-engines``, ``negative-control``, ``sensitivity`` and ``closed-loop``."""

from __future__ import annotations

from contextlib import ExitStack
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from bluelight.options import (
    data_option,
    engine_choice,
    estimator_options,
    idle_model_option,
    out_folder,
    output_folder,
    read_data,
    road_engine,
    seeds_option,
    simulated_days,
    stations_option,
    sweep_options,
    sweep_runner,
    weights_of,
)
from core.dispatch.mechanisms import ONE_CALL_MECHANISMS, ONE_CALL_NOTE
from core.study.experiments import CONDITIONS

if TYPE_CHECKING:
    from bluelight.beside import Beside


@click.command()
@click.option(
    "--condition",
    type=click.Choice(list(CONDITIONS)),
    default=None,
    help="Period x place: one month / twelve months / the first week x Haringey / all CCGs.",
)
@click.option(
    "--observed-lfb",
    "observed_lfb",
    is_flag=False,
    flag_value="",
    default=None,
    type=str,
    metavar="[RECORDS]",
    help="Instead of a condition, REAL DATA: was each fire's first pump sent from the station with the fastest "
    "engine ETA? LFB records (default: the bundled dwelling fires of 2009); every station assumed available.",
)
@stations_option
@click.option(
    "--sample",
    type=click.IntRange(min=1),
    default=100,
    show_default=True,
    help="Category A calls sampled (the study: 100).",
)
@click.option("--all", "all_calls", is_flag=True, help="Every Category A call in range instead of a sample.")
@click.option("--engine", type=engine_choice, default="blue-light", show_default=True)
@click.option(
    "--mechanism",
    type=click.Choice(list(ONE_CALL_MECHANISMS)),
    default="ssi",
    show_default=True,
    help="ssi: the auction; closest: the nearest idle vehicle by straight line; historical: the dispatcher's. "
    + ONE_CALL_NOTE,
)
@click.option(
    "--weights",
    default="study",
    show_default=True,
    help="Bid weights: a preset of core/data/auctions/weights.json (study, balanced) or a JSON file.",
)
@click.option(
    "--area-km2",
    type=click.FloatRange(min=0.1),
    default=20.0,
    show_default=True,
    help="Neighbourhood of a call in which idle vehicles bid.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@idle_model_option
@estimator_options
@click.option(
    "--oracle",
    is_flag=True,
    help="SYNTHETIC data only: also time the auction's winner from its true simulated position (the data set is "
    "generated again from its seed); the difference is the estimation bias.",
)
@click.option(
    "--bias/--no-bias",
    default=True,
    show_default=True,
    help="On Bluelight's synthetic data: also run the negative control on the same calls (the method's own bias).",
)
@click.option(
    "--seeds",
    "world_seeds",
    type=click.IntRange(2, 50),
    default=None,
    help="SYNTHETIC: generate N worlds (seeds 1..N) of the condition's span from --start and run the experiment "
    "with its negative control on each: the figures' spread from world to world (instead of --data).",
)
@click.option(
    "--start",
    type=click.DateTime(["%Y-%m-%d"]),
    default=None,
    help="With --seeds: the first day of a 1W condition's worlds (default: the bundled demo week's Monday); a "
    "1M or 12M condition takes January or the year of that day.",
)
@sweep_options
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Results folder (default: out/experiments/<condition>_<engine>_<mechanism>_seed<seed>).",
)
@data_option
def experiment(
    condition: str | None,
    observed_lfb: str | None,
    stations: Path | None,
    sample: int,
    all_calls: bool,
    engine: str,
    mechanism: str,
    weights: str,
    area_km2: float,
    seed: int,
    idle_model: str,
    estimator: str,
    neighbourhood: str,
    oracle: bool,
    bias: bool,
    world_seeds: int | None,
    start: datetime | None,
    url: str | None,
    n_workers: int | None,
    out: Path | None,
    data_dir: Path | None,
) -> None:
    """Run one of the study's conditions: historical vs auction, t-tests, share of different vehicles, figures.

    The corrected estimator by default, the study's method's figure beside it on the same calls. On synthetic data
    the estimator's own bias on the same calls (the negative control) is measured beside it.
    """
    from bluelight.export import write_figure, write_json
    from core.simulation.synth import truth_of
    from core.study.evaluation import CallEvaluator
    from core.study.experiments import CONDITIONS, run_experiment
    from dashboard.figures import experiment_figure

    if (condition is None) == (observed_lfb is None):
        raise click.UsageError("give --condition or --observed-lfb (one of them)")
    if observed_lfb is not None:
        from bluelight.commands.journeys import lfb_experiment

        lfb_experiment(
            Path(observed_lfb) if observed_lfb else None,
            stations,
            engine,
            mechanism,
            weights_of(weights),
            out,
        )
        return
    assert condition is not None
    w = weights_of(weights)
    options: dict[str, Any] = {
        "profile": engine,
        "mechanism": mechanism,
        "weights": w,
        "area_km2": area_km2,
        "idle_model": idle_model,
        "estimator": estimator,
        "neighbourhood": neighbourhood,
    }
    if world_seeds is not None:
        if data_dir is not None or oracle or not bias:
            raise click.UsageError(
                "--seeds generates its own worlds: leave out --data, --oracle and --no-bias"
            )
        _over_seeds(condition, world_seeds, start, options, url, n_workers, out)
        return
    ds = read_data(data_dir)
    if oracle and not ds.meta.synthetic:
        raise click.UsageError(
            f"--oracle needs synthetic data (where the truth is known); {ds.meta.label} is not"
        )
    controls = bias and ds.meta.synthetic
    with ExitStack() as stack:
        twin = _worlds_beside(stack, ds) if controls else None
        road = road_engine(None)
        out = output_folder(
            out or Path("out") / "experiments" / f"{condition}_{engine}_{mechanism}_seed{seed}"
        )
        evaluator = CallEvaluator(ds, road, truth=truth_of(ds, road) if oracle else None, **options)
        result = run_experiment(
            evaluator, CONDITIONS[condition], sample=None if all_calls else sample, seed=seed, engine=engine
        )
        result.calls.to_parquet(out / "calls.parquet", index=False)
        summary = {
            "data": ds.meta.label,
            "synthetic": ds.meta.synthetic,
            "condition": condition,
            "engine": engine,
            **{k: v for k, v in options.items() if k != "profile"},
            "seed": seed,
            **result.figures(),
        }
        study_lines = _study_method(ds, road, result, seed, options, summary)
        real_lines = _expected_real_gain(road, result, engine, seed, summary)
        positive = _positive_control(ds, road, options, summary) if controls else []  # while the twin works
        beside = twin is not None and twin.wait()  # its world kept, the negative control reads it back
        bias_lines = (
            [*_method_bias(ds, road, result, seed, options, summary, beside=beside), *positive]
            if controls
            else []
        )
    write_json(out / "summary.json", summary)
    fig = experiment_figure(
        result.calls,
        title=f"{condition}, {engine}, {mechanism}: historical vs auction",
        synthetic=ds.meta.synthetic,
    )
    files = write_figure(fig, out / "figure")
    click.echo(f"data: {ds.meta.label}")
    click.echo(f"estimator: {estimator}, neighbourhood: {neighbourhood}")
    click.echo(result.summary())
    for line in [*study_lines, *real_lines, *bias_lines]:
        click.echo(line)
    click.echo(f"wrote {out / 'calls.parquet'}, {out / 'summary.json'}, " + ", ".join(str(f) for f in files))


def _over_seeds(
    condition: str,
    seeds: int,
    start: datetime | None,
    options: dict[str, Any],
    url: str | None,
    n_workers: int | None,
    out: Path | None,
) -> None:
    """``experiment --seeds N``: the condition on N generated worlds, a table of seeds and the mean over them."""
    from bluelight.export import write_json
    from core.io import bundled_demo_start
    from core.study.seeds import over_seeds, seed_summary, world_span

    first, days = world_span(CONDITIONS[condition], start.date() if start else bundled_demo_start())
    out = output_folder(
        out or Path("out") / "experiments" / f"{condition}_{options['profile']}_{seeds}_worlds"
    )
    road = road_engine(None)
    with sweep_runner(url, n_workers, road, seeds, "worlds") as mapper:
        table = over_seeds(road, condition, start=first, seeds=seeds, options=options, mapper=mapper)
    table.to_csv(out / "seeds.csv", index=False, float_format="%.6g")
    summary = seed_summary(table)
    write_json(
        out / "summary.json",
        {
            "synthetic": True,
            "condition": condition,
            "start": first.isoformat(),
            "days": days,
            "seeds": seeds,
            **options,
            "over_seeds": summary,
            "rows": table.to_dict(orient="records"),
        },
    )
    click.echo(
        f"SYNTHETIC: {condition} on {seeds} generated worlds ({days} days from {first}, seeds 1-{seeds}); every "
        f"Category A call; estimator: {options['estimator']}, neighbourhood: {options['neighbourhood']}"
    )
    click.echo(
        f"{'seed':>4s} {'calls':>8s} {'compared':>8s} {'gain':>8s} {'bias':>8s} {'beyond':>8s} {'study':>8s}"
    )
    for r in table.itertuples():
        click.echo(
            f"{r.seed:4d} {r.calls:8,d} {r.n_compared:8,d} {r.gain_s:8.1f} {r.bias_s:8.1f} {r.beyond_bias_s:8.1f} "
            f"{r.study_method_s:8.1f}"
        )
    for key, what in (
        ("gain_s", "gain"),
        ("bias_s", "negative-control bias"),
        ("beyond_bias_s", "gain beyond the bias"),
        ("study_method_s", "the study's method"),
    ):
        f = summary[key]
        low, high = f["ci95_s"]
        click.echo(
            f"{what}: {f['mean_s']:.1f} s over {f['n']} worlds (t 95% CI {low:.1f} to {high:.1f}; SD {f['sd_s']:.1f})"
        )
    click.echo(f"wrote {out / 'seeds.csv'}, {out / 'summary.json'}")


def _worlds_beside(stack: ExitStack, ds: Any) -> Beside | None:
    """The negative control's world made beside the evaluation, on a second core (:mod:`bluelight.ahead`).

    Only for Bluelight's own synthetic data whose control world no run kept yet (else None). The positive
    control's day is made here meanwhile.
    """
    from bluelight.ahead import worlds_beside
    from core.errors import DataError
    from core.simulation.synth import generated_span
    from core.simulation.synth.kept import worlds_folder

    try:
        span = generated_span(ds)
    except DataError:
        return None  # no world to make: the controls say why
    return worlds_beside(stack, span, worlds_folder(), positive=False)[0]


def _study_method(
    ds: Any, road: Any, result: Any, seed: int, options: dict[str, Any], summary: dict[str, Any]
) -> list[str]:
    """The study's method on the same calls, beside a corrected figure: ``summary['study_method']``, its line."""
    from core.study.evaluation import CallEvaluator
    from core.study.experiments import experiment_result

    if options["estimator"] == options["neighbourhood"] == "study":
        return []
    study = {**options, "estimator": "study", "neighbourhood": "study"}
    calls = CallEvaluator(ds, road, **study).evaluate_many(result.calls["incident_id"].tolist())
    c = experiment_result(
        calls, result.condition, engine=result.engine, mechanism=result.mechanism, seed=seed
    ).comparison
    summary["study_method"] = {
        "n": c.n,
        "mean_difference_s": c.mean_difference_s,
        "mean_difference_ci95_s": c.mean_difference_ci95_s,
    }
    low, high = c.mean_difference_ci95_s
    return [
        f"the study's method on the same calls (the vehicle flagged first, the auction at the call time, bidders "
        f"within {options['area_km2']:g} km²): {c.mean_difference_s:,.1f} s (95% CI {low:,.1f} to {high:,.1f}) "
        f"over {c.n:,} calls with a bidder"
    ]


def _expected_real_gain(road: Any, result: Any, engine: str, seed: int, summary: dict[str, Any]) -> list[str]:
    """The engine gain carried through the engine's error on real journeys (:mod:`core.study.rank_check`)."""
    from core.study.rank_check import bundled_relation, expected_real_gain

    relation = bundled_relation(road, profile=engine, seed=seed)
    real = expected_real_gain(result.compared_gain().to_numpy(float), relation, seed=seed)
    summary["expected_real_gain_s"] = real
    low, high = real["ci95_s"]
    return [
        f"expected real gain: {real['mean_s']:,.1f} s (95% CI {low:,.1f} to {high:,.1f}), the engine's gain "
        f"through its error on {relation.n:,} pairs of fire stations (REAL DATA, LFB 2009: fire engines, not "
        "ambulances; `bluelight rank-check`)"
    ]


def _positive_control(ds: Any, road: Any, options: dict[str, Any], summary: dict[str, Any]) -> list[str]:
    """The cheap positive control: one day of the data set's span, with a known error built in."""
    from core.errors import DataError
    from core.simulation.synth import generated_span
    from core.simulation.synth.kept import worlds_folder
    from core.study.positive_control import (
        CHEAP_DAYS,
        CHEAP_ERROR,
        RECOVERY_RANGE,
        cheap_of,
        run_positive_control,
    )

    try:
        span = generated_span(ds)
    except DataError as err:
        summary["positive_control_recovery"] = None
        return [f"positive control: not run ({err})"]
    control = run_positive_control(
        road,
        **cheap_of(span),
        estimator=options["estimator"],
        neighbourhood=options["neighbourhood"],
        keep=worlds_folder(),
    )
    f = control.figures()
    low, high = f["recovery_ratio"]["ci95"]
    measurable = f["true_loss_s"]["ci95_s"][0] > 0  # a day's knock-on noise can hide the loss built in
    passes = measurable and RECOVERY_RANGE[0] <= f["recovery_ratio"]["ratio"] <= RECOVERY_RANGE[1]
    summary["positive_control_recovery"] = {
        "error": CHEAP_ERROR,
        "start": str(span["start"]),
        "days": CHEAP_DAYS,
        **{k: f[k] for k in ("n", "true_loss_s", "estimated_loss_s", "recovery_ratio")},
        "measurable": measurable,
        "passes": passes,
    }
    target = f"{RECOVERY_RANGE[0]:g}-{RECOVERY_RANGE[1]:g}"
    verdict = (
        f"{'within' if passes else 'OUTSIDE'} {target}"
        if measurable
        else "inconclusive: the true loss's 95% CI reaches 0 on one day (`bluelight positive-control --days 7`)"
    )
    return [
        f"positive control (SYNTHETIC, cheap: {span['start']} only, the second-fastest vehicle for 30% of Category "
        f"A calls, against the truly fastest world): true loss {f['true_loss_s']['mean_s']:,.1f} s, estimated "
        f"{f['estimated_loss_s']['mean_s']:,.1f} s; recovery {f['recovery_ratio']['ratio']:.2f} (95% CI "
        f"{low:.2f} to {high:.2f}), {verdict}"
    ]


def _method_bias(
    ds: Any,
    road: Any,
    result: Any,
    seed: int,
    options: dict[str, Any],
    summary: dict[str, Any],
    *,
    beside: bool = False,
) -> list[str]:
    """Run the negative control on the experiment's calls; add its figures to ``summary``; the lines to print."""
    from core.errors import DataError
    from core.simulation.synth.kept import worlds_folder
    from core.study.negative_control import TOLERANCE_S, beyond_bias, bias_for

    keep = worlds_folder()
    try:
        control = bias_for(ds, road, result.calls["incident_id"].tolist(), seed=seed, keep=keep, **options)
    except DataError as err:
        summary["method_bias_s"] = None
        return [f"method bias: not measured ({err})"]
    c = control.result.comparison
    left = beyond_bias(result, control)
    (b0, b1), (g0, g1) = c.mean_difference_ci95_s, left["ci95_s"]
    passes = b0 >= -TOLERANCE_S and b1 <= TOLERANCE_S
    summary.update(
        method_bias_s=c.mean_difference_s,
        method_bias_ci95_s=c.mean_difference_ci95_s,
        method_bias_n=c.n,
        negative_control_bias_s={
            "mean_s": c.mean_difference_s,
            "ci95_s": c.mean_difference_ci95_s,
            "n": c.n,
            "tolerance_s": TOLERANCE_S,
            "passes": passes,
        },
        gain_beyond_bias=left,
    )
    verdict = (
        f"the negative control passes (its bias's 95% CI lies within ±{TOLERANCE_S:g} s)"
        if passes
        else f"NOT A FINDING: the negative control fails (its bias's 95% CI leaves ±{TOLERANCE_S:g} s), so the "
        "gain above is the method's own error as much as the dispatcher's"
    )
    return [
        f"method bias (SYNTHETIC negative control: the same calls, the truly fastest vehicle sent, evaluated the "
        f"same way): {c.mean_difference_s:,.1f} s (95% CI {b0:,.1f} to {b1:,.1f}, {c.n:,} compared calls)",
        f"gain beyond the bias, call by call over {left['n']:,} calls compared in both: {left['mean_s']:,.1f} s "
        f"(95% CI {g0:,.1f} to {g1:,.1f}); a finding about synthetic data and its dispatcher model, not about LAS",
        verdict,
        _kept_line(keep, control.world_kept, beside),
    ]


def _kept_line(keep: Path | None, kept: bool, beside: bool) -> str:
    if beside and kept:  # kept by the process beside (one that could not keep it leaves it to this one)
        return f"control world: simulated beside the evaluation, on a second core, and kept in {keep}"
    if keep is None:
        return "control world: simulated for this run, not kept (BLUELIGHT_WORLDS=off)"
    if kept:
        return (
            f"control world: read back from {keep}, where generate or an earlier run on this data set kept it"
        )
    return f"control world: simulated and kept in {keep}; later experiments on this data set read it back"


@click.command("benchmark-engines")
@click.option(
    "--observed",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Observed journeys CSV (real data, e.g. from `bluelight journeys lfb`): cross-validated accuracy of "
    "each profile. Without it: the study's benchmark on the data set's own (synthetic) journeys.",
)
@click.option(
    "--profile",
    "profiles",
    multiple=True,
    help="Profile to score (repeatable; name or JSON). Default with --observed: blue-light, "
    "blue-light-literature, civilian, straight-line; without: blue-light, civilian.",
)
@click.option(
    "--folds", type=click.IntRange(min=2), default=5, show_default=True, help="Date-block folds (--observed)."
)
@click.option(
    "--delay",
    type=click.Choice(["band", "constant"]),
    default="band",
    show_default=True,
    help="--observed: the fixed delay (call handling + turnout) fitted per time-of-day band, or one for all hours.",
)
@click.option("--journeys", type=click.IntRange(min=2), default=2000, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=Path("out") / "benchmark-engines",
    show_default=True,
)
@data_option
def benchmark_engines_command(
    observed: Path | None,
    profiles: tuple[str, ...],
    folds: int,
    delay: str,
    journeys: int,
    seed: int,
    out: Path,
    data_dir: Path | None,
) -> None:
    """Observed travel times vs each engine's estimate: real journeys (--observed) or the data set's own."""
    if observed is not None:
        from bluelight.commands.journeys import observed_benchmark

        observed_benchmark(observed, profiles or OBSERVED_PROFILES, folds, out, delay=delay)
        return
    from bluelight.export import write_figure
    from core.study.experiments import benchmark_engines
    from dashboard.figures import engine_benchmark_figure

    ds = read_data(data_dir)
    output_folder(out)
    bench = benchmark_engines(
        ds, road_engine(None), n=journeys, seed=seed, profiles=profiles or ("blue-light", "civilian")
    )
    bench.journeys.to_parquet(out / "journeys.parquet", index=False)
    click.echo(f"data: {ds.meta.label}; {len(bench.journeys):,} random Category A journeys (seed {seed})")
    click.echo(f"{'':24s} {'mean (s)':>9s} {'Wasserstein (s)':>16s}")
    for name, mean, dist in bench.rows():
        click.echo(f"{name:24s} {mean:9.0f} {dist:16.1f}")
    click.echo(
        "study (LAS 2016): observed 426 s; emergency engine 441 s (40.9); civilian engine 768 s (336.4)"
    )
    files = write_figure(
        engine_benchmark_figure(
            bench.journeys, title="Observed vs estimated travel times", synthetic=ds.meta.synthetic
        ),
        out / "figure",
    )
    click.echo(f"wrote {out / 'journeys.parquet'}, " + ", ".join(str(f) for f in files))


OBSERVED_PROFILES = ("blue-light", "blue-light-literature", "civilian", "straight-line")
"""The profiles ``benchmark-engines --observed`` scores by default."""


@click.command("negative-control")
@simulated_days(1, 366)
@out_folder("negative-control")
@click.option(
    "--plan-types",
    is_flag=True,
    help="Hold the dispatcher to the vehicle types of each call's plan (default: the fastest of either type first "
    "for a Category A call).",
)
@idle_model_option
@estimator_options
@seeds_option
@sweep_options
def negative_control_command(
    start: datetime,
    days: int,
    seed: int,
    out: Path,
    plan_types: bool,
    idle_model: str,
    estimator: str,
    neighbourhood: str,
    seeds: int,
    url: str | None,
    n_workers: int | None,
) -> None:
    """SYNTHETIC: the gain an estimator reports when the dispatcher already sent the truly fastest vehicle."""
    from bluelight.export import write_json
    from core.simulation.synth.kept import worlds_folder
    from core.study.negative_control import run_negative_control

    output_folder(out)
    if seeds > 1 or url is not None or n_workers is not None:
        settings = {
            "plan_types": plan_types,
            "idle_model": idle_model,
            "estimator": estimator,
            "neighbourhood": neighbourhood,
        }
        _control_over_seeds("negative-control", start, days, seed, seeds, settings, url, n_workers, out)
        return
    control = run_negative_control(
        road_engine(None),
        start=start.date(),
        days=days,
        seed=seed,
        plan_types=plan_types,
        idle_model=idle_model,
        estimator=estimator,
        neighbourhood=neighbourhood,
        keep=worlds_folder(),
    )
    f = control.figures()
    control.result.calls.to_parquet(out / "calls.parquet", index=False)
    write_json(
        out / "summary.json",
        {
            "data": control.data.meta.label,
            "synthetic": True,
            "start": str(start.date()),
            "days": days,
            "seed": seed,
            "estimator": estimator,
            "neighbourhood": neighbourhood,
            **f,
        },
    )
    click.echo(f"data: {control.data.meta.label}")
    click.echo(f"estimator: {estimator}, neighbourhood: {neighbourhood}")
    click.echo(control.result.summary())
    low, high = f["method_bias_ci95_s"]
    click.echo(
        f"method bias: {f['method_bias_s']:,.1f} s (bootstrap 95% CI {low:,.1f} to {high:,.1f}) over "
        f"{f['n_with_bidders']:,} compared calls: the gain the {estimator} estimator ({idle_model} idle positions) "
        f"reports against a dispatcher that sent the truly fastest vehicle "
        + ("of the type its plan asked for" if plan_types else "of either type")
    )
    click.echo("idle positions, estimated vs true, every idle vehicle at sampled call times (m):")
    for model, e in f["idle_position_error_m"].items():
        click.echo(
            f"  {model:15s} n {e['n']:,}: median {e['p50']:,.0f}, mean {e['mean']:,.0f}, "
            f"p90 {e['p90']:,.0f}, p99 {e['p99']:,.0f}"
        )
    click.echo(f"  closer to the truth: {f['closer_idle_model']}")
    click.echo(f"wrote {out / 'calls.parquet'}, {out / 'summary.json'}")


@click.command("positive-control")
@simulated_days(1, 366)
@out_folder("positive-control")
@click.option(
    "--error",
    "error_text",
    required=True,
    metavar="KIND",
    help="The known error: kth:K:SHARE (the K-th fastest vehicle for SHARE of Category A calls, e.g. kth:2:0.3) "
    "or delay:S (every dispatch S seconds late, e.g. delay:60).",
)
@estimator_options
@click.option(
    "--engine-error",
    is_flag=True,
    help="Both worlds' blue-light drives drawn from the real journeys' spread around the engine's time "
    "(as generate --engine-error): the true loss is driven, the estimate timed by the engine.",
)
@seeds_option
@sweep_options
def positive_control_command(
    start: datetime,
    days: int,
    seed: int,
    out: Path,
    error_text: str,
    estimator: str,
    neighbourhood: str,
    engine_error: bool,
    seeds: int,
    url: str | None,
    n_workers: int | None,
) -> None:
    """SYNTHETIC: whether an estimator recovers a dispatcher's known error, against the truly fastest world."""
    from bluelight.export import write_json
    from core.simulation.synth.kept import worlds_folder
    from core.study.positive_control import parse_error, run_positive_control

    error = parse_error(error_text)
    output_folder(out)
    if seeds > 1 or url is not None or n_workers is not None:
        settings = {
            "error": error.text,
            "estimator": estimator,
            "neighbourhood": neighbourhood,
            "travel_error": "blue-light" if engine_error else None,
        }
        _control_over_seeds("positive-control", start, days, seed, seeds, settings, url, n_workers, out)
        return
    control = run_positive_control(
        road_engine(None),
        start=start.date(),
        days=days,
        seed=seed,
        error=error,
        estimator=estimator,
        neighbourhood=neighbourhood,
        travel_error="blue-light" if engine_error else None,
        keep=worlds_folder(),
    )
    f = control.figures()
    control.calls.to_parquet(out / "calls.parquet", index=False)
    write_json(
        out / "summary.json",
        {
            "synthetic": True,
            "start": str(start.date()),
            "days": days,
            "seed": seed,
            "engine_error": engine_error,
            **f,
        },
    )
    click.echo(
        f"SYNTHETIC: {days} day(s) from {start.date()}, seed {seed}; {f['calls']:,} Category A calls, simulated "
        f"twice: a dispatcher with the error {error.text} ({f['erring_calls']:,} calls erred) and the truly fastest"
        + (
            "; drives drawn from the real journeys' spread around the engine (LFB fire engines of 2009)"
            if engine_error
            else ""
        )
    )
    click.echo(f"estimator: {estimator}, neighbourhood: {neighbourhood}; {f['n']:,} calls compared")
    for key, what in (
        ("true_loss_s", "true loss (the two worlds' response times, call by call)"),
        ("estimated_loss_s", "estimated loss (the estimator on the erring record alone)"),
        ("estimated_loss_beyond_bias_s", "estimated loss minus its gain on the fastest world's record"),
    ):
        low, high = f[key]["ci95_s"]
        click.echo(f"{what}: {f[key]['mean_s']:,.1f} s (95% CI {low:,.1f} to {high:,.1f})")
    for key, what in (
        ("recovery_ratio", "recovery"),
        ("recovery_ratio_beyond_bias", "recovery beyond the bias"),
    ):
        low, high = f[key]["ci95"]
        click.echo(f"{what}: {f[key]['ratio']:.2f} (95% CI {low:.2f} to {high:.2f}; 1 is a full recovery)")
    if error.delay_s:
        click.echo(
            "a late dispatch is not a wrong choice: an estimator held at the dispatch moment cannot see it "
            "(core.study.positive_control)"
        )
    click.echo(f"wrote {out / 'calls.parquet'}, {out / 'summary.json'}")


def _control_over_seeds(
    kind: str,
    start: datetime,
    days: int,
    seed: int,
    seeds: int,
    settings: dict[str, Any],
    url: str | None,
    n_workers: int | None,
    out: Path,
) -> None:
    """A control on ``seeds`` worlds (:mod:`core.study.seeds`): a row per world and the mean over them."""
    import pandas as pd

    from bluelight.export import write_json
    from core.study.seeds import control_items, positive_summary, seed_summary

    items = control_items(
        kind, start=start.date(), days=days, seeds=list(range(seed, seed + seeds)), **settings
    )
    road = road_engine(None)
    with sweep_runner(url, n_workers, road, len(items), "worlds") as mapper:
        results = mapper(kind, items)
    keys: tuple[str, ...]
    if kind == "positive-control":
        keys = ("true_loss_s", "estimated_loss_s", "estimated_loss_beyond_bias_s")
        table = pd.DataFrame(
            [
                {
                    "seed": r["seed"],
                    "n": r["n"],
                    "erring_calls": r["erring_calls"],
                    **{k: r[k]["mean_s"] for k in keys},
                }
                for r in results
            ]
        )
        summary = positive_summary(table)
    else:
        keys = ("method_bias_s",)
        table = pd.DataFrame(
            [
                {"seed": r["seed"], "n": r["n_with_bidders"], "method_bias_s": r["method_bias_s"]}
                for r in results
            ]
        )
        summary = seed_summary(table, keys)
    table.to_csv(out / "seeds.csv", index=False, float_format="%.6g")
    write_json(
        out / "summary.json",
        {
            "synthetic": True,
            "start": str(start.date()),
            "days": days,
            "seeds": list(range(seed, seed + seeds)),
            **settings,
            "worlds": results,
            "over_seeds": summary,
        },
    )
    click.echo(
        f"SYNTHETIC: {kind} on {seeds} world(s), {days} day(s) from {start.date()}, seeds {seed}-{seed + seeds - 1}; "
        + ", ".join(f"{k} {v}" for k, v in settings.items())
    )
    click.echo(table.to_string(index=False, float_format=lambda x: f"{x:.1f}"))
    for key in keys:
        f = summary[key]
        low, high = f["ci95_s"]
        click.echo(f"{key}: {f['mean_s']:.1f} s over {f['n']} world(s) (t 95% CI {low:.1f} to {high:.1f})")
    for key, what in (
        ("recovery_ratio", "recovery"),
        ("recovery_ratio_beyond_bias", "recovery beyond the bias"),
    ):
        if key in summary:
            r = summary[key]
            click.echo(
                f"{what}: {r['ratio']:.2f} (95% CI {r['ci95'][0]:.2f} to {r['ci95'][1]:.2f}, bootstrap over the "
                "worlds; 1 is a full recovery)"
            )
    click.echo(f"wrote {out / 'seeds.csv'}, {out / 'summary.json'}")


@click.command("sensitivity")
@simulated_days(7, 31)
@out_folder("sensitivity")
@sweep_options
def sensitivity_command(
    start: datetime, days: int, seed: int, out: Path, url: str | None, n_workers: int | None
) -> None:
    """SYNTHETIC: the gain with its CI as each assumption of the dispatcher model and the method is changed."""
    from bluelight.export import write_figure, write_json
    from core.study.experiments import share_text
    from core.study.sensitivity import run_sensitivity, sensitivity_items, settings
    from dashboard.figures import sensitivity_figure

    output_folder(out)
    sweep = settings()
    records = len(sensitivity_items(start=start.date(), days=days, seed=seed, sweep=sweep))
    engine = road_engine(None)
    with sweep_runner(url, n_workers, engine, records, "records (a dispatcher each)") as mapper:
        table = run_sensitivity(engine, start=start.date(), days=days, seed=seed, sweep=sweep, mapper=mapper)
    table.to_csv(out / "sensitivity.csv", index=False, float_format="%.4g")
    write_json(
        out / "summary.json",
        {
            "synthetic": True,
            "start": str(start.date()),
            "days": days,
            "seed": seed,
            "rows": table.to_dict(orient="records"),
        },
    )
    files = write_figure(
        sensitivity_figure(table, title=f"Gain by assumption, {start.date()} + {days} days"), out / "figure"
    )
    click.echo(
        f"SYNTHETIC: {days} days from {start.date()}, seed {seed}; every Category A call; gain = mean "
        f"historical - auction simulated travel time over the calls with a bidder (95% CI)"
    )
    click.echo(
        f"{'assumption':26s} {'value':60s} {'compared':>8s} {'hist (s)':>8s} {'gain (s)':>8s} {'95% CI':>16s} "
        f"{'other type':>10s}"
    )
    for row in table.to_dict(orient="records"):
        ci = f"{row['gain_ci95_low_s']:.0f} to {row['gain_ci95_high_s']:.0f}"
        click.echo(
            f"{row['assumption']:26s} {row['value']:60s} {row['n_with_bidders']:8,d} "
            f"{row['historical_mean_s']:8.0f} {row['gain_s']:8.1f} {ci:>16s} "
            f"{share_text(row['other_type_share_of_gain']):>10s}"
        )
    click.echo(
        "the synthetic gain is a function of these assumptions; the negative-control row is the method's own "
        "bias; 'other type': the share of the gain where the winner's type differs from the historical "
        "vehicle's"
    )
    click.echo(
        f"wrote {out / 'sensitivity.csv'}, {out / 'summary.json'}, " + ", ".join(str(f) for f in files)
    )
