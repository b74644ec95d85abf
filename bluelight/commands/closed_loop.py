"""``bluelight closed-loop``, ``closed-loop-compare``, ``tune-weights``: the auction drives the fleet (SYNTHETIC)."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import click

from bluelight.options import (
    out_folder,
    output_folder,
    road_engine,
    simulated_days,
    sweep_options,
    sweep_runner,
    weights_of,
)
from core.dispatch.batch import BATCH_MECHANISMS, ONE_CALL_EQUIVALENT
from core.dispatch.mechanisms import ONE_CALL_MECHANISMS, ONE_CALL_NOTE
from core.dispatch.relocation import RELOCATIONS
from core.errors import ConfigError


@click.command("closed-loop")
@simulated_days(1)
@click.option(
    "--mechanism",
    type=click.Choice(list(BATCH_MECHANISMS)),
    default="ssi",
    show_default=True,
    help="How the auction allocates. With --batch-s 0 every auction sells one call: "
    + ONE_CALL_NOTE
    + " With --batch-s N the waiting calls of each decision epoch are allocated together, and ssi, osi, psi and "
    "rr genuinely differ (core/dispatch/batch.py).",
)
@click.option(
    "--batch-s",
    type=float,
    default=0.0,
    show_default=True,
    help="Decision epochs every N simulated seconds (also when an ambulance frees up, and at once for a "
    "Category A call): all waiting calls auctioned together. 0: each call on its own, as the study.",
)
@click.option("--weights", default="study", show_default=True, help="Bid weights preset or JSON file.")
@click.option(
    "--relocation",
    type=click.Choice(list(RELOCATIONS)),
    default="home",
    show_default=True,
    help="Where the closed loop's idle ambulances wait: home (their station), none (where they cleared), auction "
    "(move-up: they bid to move to posts where coverage dropped) or compliance (a compliance table; "
    "core/dispatch/relocation.py).",
)
@click.option(
    "--posts",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="CSV of post_id,lat,lon for --relocation auction|compliance (default: the stations and hospitals).",
)
@click.option(
    "--move-value-s",
    type=float,
    default=300.0,
    show_default=True,
    help="--relocation auction: seconds of bid per call-per-hour of Category A demand a move newly covers (an "
    "assumption; a move's cost is its drive plus 120 s).",
)
@click.option(
    "--conveyance-auction",
    is_flag=True,
    help="In the closed loop hospitals also bid for each conveyed patient (core/data/auctions/conveyance.json).",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Also write here summary.json (KPIs per category group, epochs, bid factor means, driving), "
    "dispatches.parquet (every dispatch: how decided, epoch, winning bid) and both simulated data sets "
    "(historical/ and closed-loop/).",
)
def closed_loop_command(
    start: datetime,
    days: int,
    seed: int,
    mechanism: str,
    batch_s: float,
    weights: str,
    relocation: str,
    posts: Path | None,
    move_value_s: float,
    conveyance_auction: bool,
    out: Path | None,
) -> None:
    """Historical vs independent auction (the study) vs closed-loop auction on the same synthetic calls."""
    from bluelight.export import write_json
    from core.closed_loop.loop import run_closed_loop
    from core.dispatch.batch import BatchRules
    from core.dispatch.conveyance import read_conveyance_model
    from core.dispatch.relocation import RelocationRules, read_posts
    from core.io.dataset import write_dataset
    from core.io.geography import load_geography

    # checked before any run
    batch = None if batch_s == 0 else BatchRules(every_s=batch_s, mechanism=mechanism)
    if batch is None and mechanism not in ONE_CALL_MECHANISMS:
        msg = f"--mechanism {mechanism} needs --batch-s N: {ONE_CALL_NOTE}"
        raise ConfigError(msg)
    w = weights_of(weights)
    if posts is not None and relocation not in ("auction", "compliance"):
        msg = f"--posts is for --relocation auction or compliance, not {relocation}"
        raise ConfigError(msg)
    moves = RelocationRules(
        relocation, None if posts is None else read_posts(posts, load_geography()), value_s=move_value_s
    )
    conveyance = read_conveyance_model() if conveyance_auction else None
    if out is not None:
        output_folder(out)
    result = run_closed_loop(
        road_engine(None),
        start=start.date(),
        days=days,
        seed=seed,
        weights=w,
        mechanism=ONE_CALL_EQUIVALENT.get(mechanism, mechanism),
        conveyance=conveyance,
        batch=batch,
        relocation=moves,
    )
    epochs = "" if batch is None else f", decision epochs every {batch_s:g} s"
    click.echo(
        f"SYNTHETIC calls: {days} day(s) from {start.date()}, seed {seed}; mechanism {mechanism}{epochs}, "
        f"weights {weights}, relocation {relocation}"
    )
    click.echo(result.table())
    if out is not None:
        run = {
            "synthetic": True,
            "start": str(start.date()),
            "days": days,
            "seed": seed,
            "mechanism": mechanism,
            "batch_s": batch_s,
            "weights": weights,
            "bid_weights": w,
            "relocation": relocation,
            "posts": "stations and hospitals" if posts is None else str(posts),
            "move_value_s": move_value_s,
            "conveyance_auction": conveyance_auction,
        }
        write_json(out / "summary.json", run | result.summary())
        result.dispatches.to_parquet(out / "dispatches.parquet", index=False)
        write_dataset(result.historical_data, out / "historical")
        write_dataset(result.closed_loop_data, out / "closed-loop")
        click.echo(
            f"wrote {out / 'summary.json'}, {out / 'dispatches.parquet'}, {out / 'historical'} and "
            f"{out / 'closed-loop'}"
        )


@click.command("closed-loop-compare")
@click.option(
    "--seeds", type=click.IntRange(2, 50), default=3, show_default=True, help="Seeds 1..N per case."
)
@click.option(
    "--cases",
    default="week,surge,heatwave",
    show_default=True,
    help="Comma-separated: week (4-10 Jan 2016), surge (1 Jan), heatwave (the heat-wave scenario on 6 Jan).",
)
@click.option(
    "--configs",
    default=None,
    help="Comma-separated MECHANISM[/EPOCHs][[FACTOR=WEIGHT,...]][+RELOCATION], e.g. "
    "closest,ssi,ssi[late_risk=300],ssi/60s+auction (default: "
    "nearest-available, the one-call auction, and ssi, psi and osi every 60 s × home, auction and compliance).",
)
@sweep_options
@out_folder("closed-loop-compare")
def closed_loop_compare_command(
    seeds: int, cases: str, configs: str | None, url: str | None, n_workers: int | None, out: Path
) -> None:
    """SYNTHETIC: mechanisms × relocation against the historical model, over seeds (a table and a figure)."""
    from bluelight.export import write_figure, write_json
    from core.closed_loop.comparison import CASES, DEFAULT_CONFIGS, SHOWN, Config, compare, effect_texts
    from dashboard.figures import comparison_figure

    unknown = [c for c in cases.split(",") if c.strip() not in CASES]
    if unknown:
        msg = f"--cases: unknown {', '.join(unknown)} (cases: {', '.join(CASES)})"
        raise ConfigError(msg)
    chosen = [CASES[c.strip()] for c in cases.split(",")]
    ways = DEFAULT_CONFIGS if configs is None else Config.parse_list(configs)
    output_folder(out)
    engine = road_engine(None)
    with sweep_runner(url, n_workers, engine, len(chosen) * seeds, "closed-loop cases × seeds") as mapper:
        table = compare(engine, cases=chosen, configs=ways, seeds=range(1, seeds + 1), mapper=mapper)
    table.to_csv(out / "comparison.csv", index=False, float_format="%.6g")
    summary = {
        "synthetic": True,
        "seeds": seeds,
        "cases": [c.label for c in chosen],
        "configs": [w.name for w in ways],
        "rows": table.to_dict(orient="records"),
    }
    write_json(out / "summary.json", summary)
    files = write_figure(comparison_figure(table), out / "figure")
    click.echo(
        f"SYNTHETIC: configuration minus the historical model on the same calls, mean over {seeds} seeds "
        "(95% CI; n = seeds); study weights"
    )
    for case in chosen:
        click.echo(f"\n{case.label}")
        t = table[table["case"] == case.label]
        click.echo(
            f"{'configuration':24s} " + " ".join(f"{k:>26s}" for k in SHOWN) + f" {'relocations':>11s}"
        )
        base = t.drop_duplicates("kpi").set_index("kpi")["historical"]
        click.echo(f"{'historical (value)':24s} " + " ".join(f"{base[k]:>26.1f}" for k in SHOWN))
        for name, rows in t.groupby("config", sort=False):
            cells = effect_texts(rows)
            moves = float(rows["relocations"].iloc[0])
            click.echo(f"{name!s:24s} " + " ".join(f"{c:>26s}" for c in cells) + f" {moves:>11,.0f}")
    click.echo("\nwrote " + ", ".join(str(f) for f in [out / "comparison.csv", out / "summary.json", *files]))


@click.command("tune-weights")
@click.option("--seeds", type=click.IntRange(2, 50), default=5, show_default=True, help="Seeds 1..N per day.")
@click.option(
    "--batch-s",
    type=click.FloatRange(0, 3600, min_open=False),
    default=0.0,
    show_default=True,
    help="Search the weights of SSI decision epochs every N simulated seconds (0: the one-call auction).",
)
@sweep_options
@out_folder("tune-weights")
def tune_weights_command(
    seeds: int, batch_s: float, url: str | None, n_workers: int | None, out: Path
) -> None:
    """SYNTHETIC: bid weights chosen by a grid search on closed-loop KPIs over training days, tested on others."""
    from bluelight.export import write_json
    from core.closed_loop.comparison import SHOWN, effect_texts
    from core.closed_loop.weight_search import GRID, TEST, TRAIN, search_weights

    output_folder(out)
    engine = road_engine(None)
    items = (len(TRAIN) + len(TEST)) * seeds
    with sweep_runner(url, n_workers, engine, items, "closed-loop cases × seeds") as mapper:
        found = search_weights(
            engine,
            grid=GRID,
            train=TRAIN,
            test=TEST,
            seeds=range(1, seeds + 1),
            batch_s=batch_s,
            mapper=mapper,
        )
    found.training.to_csv(out / "training.csv", index=False, float_format="%.6g")
    found.test.to_csv(out / "test.csv", index=False, float_format="%.6g")
    scores = found.scores()
    summary = {
        "synthetic": True,
        "seeds": seeds,
        "batch_s": batch_s,
        "grid": GRID,
        "objective": found.objective,
        "training_cases": [c.label for c in TRAIN],
        "test_cases": [c.label for c in TEST],
        "training_scores": scores.to_dict(),
        "chosen": found.chosen.bid_weights,
    }
    write_json(out / "summary.json", summary)
    how = f"SSI decision epochs every {batch_s:g} s" if batch_s else "one-call closed-loop auction"
    click.echo(
        f"SYNTHETIC: {how}, {seeds} seeds; effect = configuration minus the historical "
        f"model (95% CI over seeds); objective: {found.objective}, mean over the training days"
    )
    click.echo(f"{'weights':42s} {'objective':>9s}")
    for name, score in scores.items():
        click.echo(f"{name!s:42s} {score:+9.2f}")
    click.echo(f"chosen: {found.chosen.bid_weights}")
    for case, t in found.test.groupby("case", sort=False):
        click.echo(f"\n{case} (not used to choose)")
        click.echo(f"{'weights':42s} " + " ".join(f"{k:>26s}" for k in SHOWN))
        for name, rows in t.groupby("config", sort=False):
            click.echo(f"{name!s:42s} " + " ".join(f"{c:>26s}" for c in effect_texts(rows)))
    click.echo(f"\nwrote {out / 'training.csv'}, {out / 'test.csv'}, {out / 'summary.json'}")
