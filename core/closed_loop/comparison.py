"""The closed-loop comparison: mechanisms × relocation against the historical model, over seeds, on chosen days.

SYNTHETIC. Each *case* is a span of days (a normal week, a surge day, a scenario such as the heat wave); for each
seed the same calls are dispatched by the historical-dispatcher model and by every *configuration* (a mechanism,
one call at a time or by decision epochs, and a relocation policy: :mod:`core.dispatch.batch`,
:mod:`core.dispatch.relocation`). A KPI's effect is the configuration's value minus the historical one on the same seed;
the table gives its mean over seeds with a t-based 95% CI (n = seeds). Lower-category means are over the calls a
vehicle reached, so a configuration that serves more of them before a welfare callback closes them is compared on
more calls (the ``… n`` rows count them). ``bluelight closed-loop-compare`` writes the table and its figure;
``bench/bench_batch.py`` prints it with the time per decision epoch.
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date
from typing import Any

import numpy as np
import pandas as pd

from core.clock import LONDON_TZ
from core.closed_loop.loop import LOWER_GROUPS, demand_surface, group_summaries
from core.dispatch.batch import BATCH_MECHANISMS, ONE_CALL_EQUIVALENT, BatchRules
from core.dispatch.bids import check_weights
from core.dispatch.coverage import DemandSurface
from core.dispatch.mechanisms import ONE_CALL_MECHANISMS, ONE_CALL_NOTE
from core.dispatch.policies import AuctionPolicy
from core.dispatch.relocation import RelocationRules
from core.errors import ConfigError
from core.io.geography import load_geography
from core.records.incidents import Dataset
from core.routing.engine import RoutingEngine
from core.simulation.sweep import Item, Mapper, Result, in_process
from core.simulation.synth import generate_dataset

__all__ = [
    "CASES",
    "DEFAULT_CASES",
    "DEFAULT_CONFIGS",
    "HIGHER_IS_BETTER",
    "KPIS",
    "Case",
    "Config",
    "compare",
    "comparison_items",
    "comparison_table",
    "simulate_unit",
    "unit_item",
]

KPIS = (
    "A within 8 min (pp)",
    "A mean (s)",
    *(f"{g} mean (s)" for g in LOWER_GROUPS),
    *(f"{g} n" for g in LOWER_GROUPS),
)
"""The KPIs compared, Category A's first."""
HIGHER_IS_BETTER = frozenset({KPIS[0]})
"""For the others (waits) lower is better; the counts are neither."""


@dataclass(frozen=True)
class Case:
    """A span of synthetic days to compare on."""

    label: str
    start: date
    days: int = 1
    scenario: str | None = None


@dataclass(frozen=True)
class Config:
    """One way of dispatching: mechanism, decision epochs (``batch_s``; 0: one call at a time), relocation, weights.

    ``weights`` are (factor, weight) pairs beyond travel time, which always weighs 1 (none: the study's bid).
    """

    mechanism: str
    batch_s: float = 0.0
    relocation: str = "home"
    weights: tuple[tuple[str, float], ...] = ()

    @property
    def name(self) -> str:
        """``closest``, ``ssi``, ``ssi/60s``, ``ssi/60s+auction``, ``ssi[coverage_loss=300]``: a table's column."""
        how = self.mechanism + (f"/{self.batch_s:g}s" if self.batch_s else "")
        extra = ",".join(f"{k}={w:g}" for k, w in self.weights)
        return (
            how
            + (f"[{extra}]" if extra else "")
            + ("" if self.relocation == "home" else f"+{self.relocation}")
        )

    @property
    def bid_weights(self) -> dict[str, float]:
        """Travel time at 1 and the configuration's other weights."""
        return {"travel_time": 1.0, **dict(self.weights)}

    @classmethod
    def parse(cls, text: str) -> Config:
        """The configuration a :attr:`name` names (``ssi/60s+auction``, ``ssi[late_risk=300]``).

        A ConfigError says why a text names none.
        """
        how, _, relocation = text.strip().partition("+")
        how, weights = _bracketed_weights(how, text)
        mechanism, _, every = how.partition("/")
        try:
            batch_s = float(every.removesuffix("s")) if every else 0.0
        except ValueError:
            batch_s = float("nan")
        if not np.isfinite(batch_s) or not mechanism:
            msg = f"configuration {text!r}: write MECHANISM[/EPOCHs][+RELOCATION], e.g. ssi/60s+auction"
            raise ConfigError(msg)
        if every and batch_s == 0:
            msg = f"configuration {text!r}: decision epochs every 0 s; leave out /0s for one call at a time"
            raise ConfigError(msg)
        config = cls(mechanism, batch_s, relocation or "home", weights)
        config.rules()
        return config

    @classmethod
    def parse_list(cls, text: str) -> tuple[Config, ...]:
        """Comma-separated configurations; commas inside a ``[...]`` of weights belong to it."""
        parts, depth, start = [], 0, 0
        for i, ch in enumerate(text):
            depth += {"[": 1, "]": -1}.get(ch, 0)
            if ch == "," and depth == 0:
                parts.append(text[start:i])
                start = i + 1
        parts.append(text[start:])
        return tuple(cls.parse(p) for p in parts if p.strip())

    def rules(self) -> tuple[BatchRules | None, RelocationRules]:
        """Its decision epochs and relocation rules, checked (a ConfigError names what is wrong)."""
        if self.mechanism not in BATCH_MECHANISMS:
            msg = f"unknown mechanism {self.mechanism!r} (mechanisms: {', '.join(BATCH_MECHANISMS)})"
            raise ConfigError(msg)
        batch = (
            BatchRules(
                every_s=self.batch_s, mechanism=self.mechanism, weights=tuple(self.bid_weights.items())
            )
            if self.batch_s
            else None
        )
        if batch is None and self.mechanism not in ONE_CALL_MECHANISMS:
            msg = f"{self.mechanism} needs decision epochs ({self.mechanism}/60s, say): {ONE_CALL_NOTE}"
            raise ConfigError(msg)
        check_weights(self.bid_weights, f"configuration {self.name}")
        return batch, RelocationRules(self.relocation)

    @property
    def needs_demand(self) -> bool:
        """Whether it weighs coverage or moves ambulances up, and so needs the demand of the days before."""
        return RelocationRules(self.relocation).moves or dict(self.weights).get("coverage_loss", 0.0) > 0

    def dispatching(
        self,
        engine: RoutingEngine,
        *,
        start: date,
        demand: DemandSurface | None,
        ccg_codes: tuple[str, ...],
    ) -> dict[str, Any]:
        """The arguments of :func:`~core.simulation.synth.generate.generate_world` for days dispatched this way.

        ``demand`` (needed when :attr:`needs_demand`) is what the days before ``start`` taught; the bid weighs it only
        with a coverage weight, move-up only when it moves ambulances.
        """
        batch, relocation = self.rules()
        weights = self.bid_weights
        epoch = pd.Timestamp(start.isoformat(), tz=LONDON_TZ).tz_convert("UTC")
        covers = demand if weights.get("coverage_loss", 0.0) > 0 else None
        policy = AuctionPolicy(
            engine,
            weights,
            ccg_codes=ccg_codes,
            demand=covers,
            epoch=epoch,
            mechanism=ONE_CALL_EQUIVALENT.get(self.mechanism, self.mechanism),
        )
        return {
            "policy": policy,
            "batch": batch,
            "relocation": relocation,
            "demand": demand if self.needs_demand else None,
        }


_BRACKETED = re.compile(r"(?P<how>[^\[\]]*)\[(?P<weights>[^\[\]]*)\]")


def _bracketed_weights(how: str, text: str) -> tuple[str, tuple[tuple[str, float], ...]]:
    """``ssi/60s[late_risk=300,workload=20]`` -> (``ssi/60s``, the weights beyond travel time)."""
    if "[" not in how:
        return how, ()
    found = _BRACKETED.fullmatch(how)
    weights = [] if found is None else [_factor_weight(item) for item in found["weights"].split(",")]
    if found is None or None in weights:
        msg = f"configuration {text!r}: weights are [FACTOR=SECONDS,...], e.g. ssi[late_risk=300]"
        raise ConfigError(msg)
    return found["how"], tuple(w for w in weights if w is not None)


def _factor_weight(item: str) -> tuple[str, float] | None:
    """``late_risk=300`` -> (``late_risk``, 300.0); None for anything else."""
    name, eq, value = item.partition("=")
    try:
        weight = float(value)
    except ValueError:
        return None
    return (name.strip(), weight) if eq and name.strip() and np.isfinite(weight) else None


CASES = {
    "week": Case("normal week (4-10 Jan)", date(2016, 1, 4), 7),
    "surge": Case("surge (1 Jan)", date(2016, 1, 1)),
    "heatwave": Case("heat wave (6 Jan)", date(2016, 1, 6), 1, "heatwave"),
}
"""The cases by name: a normal week, New Year's Day, and the heat-wave scenario on a normal Wednesday."""
DEFAULT_CASES = tuple(CASES.values())

DEFAULT_CONFIGS = (
    Config("closest"),
    Config("ssi"),
    *(Config(m, 60.0, r) for m in ("ssi", "psi", "osi") for r in ("home", "auction", "compliance")),
)
"""Nearest-available and the study's one-call auction, then three epoch mechanisms × three relocation policies."""


def _kpis(ds: Dataset) -> dict[str, float]:
    s = group_summaries(ds)
    out = {KPIS[0]: s["category_a"].within_target * 100, KPIS[1]: s["category_a"].mean_s}
    for g in LOWER_GROUPS:
        out[f"{g} mean (s)"], out[f"{g} n"] = s[g].mean_s, float(s[g].n)
    return out


def _ci(x: Sequence[float]) -> tuple[float, float, float]:
    m = float(np.mean(x))
    if len(x) < 2:
        return m, float("nan"), float("nan")
    # here, not at the top: every worker imports this module, and scipy.stats would add 0.4 s to its start
    from scipy import stats

    half = float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x)))
    return m, m - half, m + half


def unit_item(case: Case, configs: Sequence[Config], seed: int) -> Item:
    """One case and seed of a comparison, every configuration, as plain data: an item of a sweep."""
    return {
        "label": f"{case.label}, seed {seed}",
        "case": {
            "label": case.label,
            "start": case.start.isoformat(),
            "days": case.days,
            "scenario": case.scenario,
        },
        "configs": [
            {
                "mechanism": c.mechanism,
                "batch_s": c.batch_s,
                "relocation": c.relocation,
                "weights": [list(w) for w in c.weights],
            }
            for c in configs
        ],
        "seed": seed,
    }


def comparison_items(cases: Sequence[str], configs: Sequence[str], seeds: int) -> list[Item]:
    """The sweep's items of a comparison chosen by name: cases of :data:`CASES`, configurations, seeds 1..N.

    Raises
    ------
    ConfigError
        For an unknown case, a configuration that is none, or fewer than 2 seeds (or more than 20).
    """
    unknown = [c for c in cases if c not in CASES]
    if unknown or not cases:
        msg = f"closed-loop comparison: unknown or no cases {unknown} (cases: {', '.join(CASES)})"
        raise ConfigError(msg)
    if not configs:
        msg = "closed-loop comparison: no configurations"
        raise ConfigError(msg)
    ways = [Config.parse(c) for c in configs]
    if not 2 <= seeds <= 20:
        msg = f"closed-loop comparison: {seeds} seeds; a CI needs 2 at least (and 20 are plenty)"
        raise ConfigError(msg)
    return [unit_item(CASES[c], ways, seed) for c in cases for seed in range(1, seeds + 1)]


def _config_of(d: dict[str, Any]) -> Config:
    """The configuration :func:`unit_item` wrote as data."""
    weights = tuple((str(k), float(w)) for k, w in d["weights"])
    return Config(str(d["mechanism"]), float(d["batch_s"]), str(d["relocation"]), weights)


def simulate_unit(engine: RoutingEngine, item: Item) -> Result:
    """The historical model's KPIs and each configuration's on one case and seed (:func:`unit_item`'s item).

    ``configs`` holds, per configuration (in the item's order), its ``kpis`` and the run's ``relocations``,
    ``epochs`` and ``simulate_s`` (seconds its simulation took: the one figure that depends on the machine).
    """
    c = item["case"]
    case = Case(c["label"], date.fromisoformat(c["start"]), int(c["days"]), c["scenario"])
    configs = [_config_of(d) for d in item["configs"]]
    seed = int(item["seed"])
    span = {"start": case.start, "days": case.days, "seed": seed, "scenario": case.scenario}
    historical = generate_dataset(engine, **span)
    ccgs = load_geography().ccg_codes
    demand = None
    out = []
    for config in configs:
        if config.needs_demand and demand is None:
            demand = demand_surface(engine, historical, start=case.start, seed=seed)
        t0 = time.perf_counter()
        ds = generate_dataset(
            engine, **span, **config.dispatching(engine, start=case.start, demand=demand, ccg_codes=ccgs)
        )
        out.append(
            {
                "kpis": _kpis(ds),
                "simulate_s": time.perf_counter() - t0,
                "epochs": float(str(ds.meta.extra.get("batches", 0))),
                "relocations": float(str(ds.meta.extra.get("relocations", 0))),
            }
        )
    return {"historical": _kpis(historical), "configs": out}


def compare(
    engine: RoutingEngine,
    *,
    cases: Sequence[Case] = DEFAULT_CASES,
    configs: Sequence[Config] = DEFAULT_CONFIGS,
    seeds: Sequence[int] = (1, 2, 3),
    mapper: Mapper | None = None,
) -> pd.DataFrame:
    """The comparison's long table: one row per case, configuration and KPI (module docstring).

    Columns: ``case, config, kpi, historical, effect, ci_low, ci_high, n_seeds``, and per configuration and case
    ``relocations``, ``epochs`` (means per run) and ``simulate_s`` (seconds a run took to simulate).
    Each case and seed is one item of a ``"closed-loop"`` sweep, run by ``mapper`` (default: here, in turn).

    Raises
    ------
    ConfigError
        Before anything runs, for a configuration that is none (an unknown mechanism or relocation, a
        several-call mechanism without epochs, an epoch outside (0, 3600] s).
    """
    for c in configs:  # every configuration checked first
        c.rules()
    items = [unit_item(case, configs, seed) for case in cases for seed in seeds]
    return comparison_table(items, (mapper or in_process(engine))("closed-loop", items))


def comparison_table(items: Sequence[Item], results: Sequence[Result]) -> pd.DataFrame:
    """:func:`compare`'s table of a ``"closed-loop"`` sweep's items and their results, in the items' order.

    Pure: what the comparison says follows from the items alone, whoever ran them.
    """
    rows = []
    by_case: dict[str, list[tuple[Item, Result]]] = {}
    for item, result in zip(items, results, strict=True):
        by_case.setdefault(item["case"]["label"], []).append((item, result))
    for label, units in by_case.items():
        history = {k: [u["historical"][k] for _, u in units] for k in KPIS}
        for j, config in enumerate(units[0][0]["configs"]):
            name = _config_of(config).name
            runs = [u["configs"][j] for _, u in units]
            means = {
                key: float(np.mean([r[key] for r in runs])) for key in ("relocations", "epochs", "simulate_s")
            }
            for k in KPIS:
                m, lo, hi = _ci([r["kpis"][k] - h for r, h in zip(runs, history[k], strict=True)])
                rows.append(
                    {
                        "case": label,
                        "config": name,
                        "kpi": k,
                        "historical": float(np.mean(history[k])),
                        "effect": m,
                        "ci_low": lo,
                        "ci_high": hi,
                        "n_seeds": len(units),
                        **means,
                    }
                )
    return pd.DataFrame(rows)


SHOWN = (KPIS[0], *KPIS[2:5])
"""The KPIs a summary shows: Category A within 8 minutes and the lower categories' mean waits."""


def effect_texts(rows: pd.DataFrame, kpis: Sequence[str] = SHOWN) -> list[str]:
    """``+1.4 (+0.1, +2.8)`` for each KPI of one case and configuration's rows of :func:`compare`'s table."""
    values = rows.set_index("kpi").loc[list(kpis), ["effect", "ci_low", "ci_high"]].to_numpy(float)
    return [f"{m:+.1f} ({lo:+.1f}, {hi:+.1f})" for m, lo, hi in values]
