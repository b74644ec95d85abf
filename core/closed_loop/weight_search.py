"""Bid weights chosen by a documented search: a grid scored on closed-loop KPIs over training days, then tested.

SYNTHETIC. Every combination of :data:`GRID` (travel time always weighs 1; the closed loop's one-call auction, as
the study's; live coverage from the week before, :func:`core.closed_loop.loop.demand_surface`) is compared with the
historical model on the training cases over seeds (:func:`core.closed_loop.comparison.compare`). The chosen
combination has the best mean effect on the objective over the training cases (by default Category A within 8
minutes); ties go to the smaller weights. It is then compared again, beside the study's travel-time-only bid,
on the test cases: days it was not chosen on, with their own CIs. A choice that does not hold on the test days
is reported as such.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import date

import pandas as pd

from core.closed_loop.comparison import HIGHER_IS_BETTER, KPIS, Case, Config, compare
from core.routing.engine import RoutingEngine
from core.simulation.sweep import Mapper

__all__ = ["GRID", "TEST", "TRAIN", "WeightSearch", "search_weights"]

GRID: dict[str, tuple[float, ...]] = {"coverage_loss": (0.0, 150.0, 300.0, 600.0), "workload": (0.0, 30.0)}
"""Seconds per call-per-hour of coverage loss and seconds per job on shift: from none to twice the assumption."""
TRAIN = (Case("training: Tue 5 Jan", date(2016, 1, 5)), Case("training: Thu 7 Jan", date(2016, 1, 7)))
TEST = (Case("test: Wed 6 Jan", date(2016, 1, 6)), Case("test: Fri 8 Jan", date(2016, 1, 8)))


@dataclass(frozen=True)
class WeightSearch:
    """The grid's scores on the training cases, the chosen weights and both on the test cases."""

    training: pd.DataFrame
    test: pd.DataFrame
    chosen: Config
    objective: str

    def scores(self) -> pd.Series:
        """Each configuration's mean effect on the objective over the training cases, best first."""
        return _scores(self.training, self.objective).sort_values(
            ascending=self.objective not in HIGHER_IS_BETTER
        )


def _scores(training: pd.DataFrame, objective: str) -> pd.Series:
    """Each configuration's mean effect on ``objective`` over the cases of :func:`compare`'s table."""
    return training[training["kpi"] == objective].groupby("config", sort=False)["effect"].mean()


def search_weights(
    engine: RoutingEngine,
    *,
    grid: Mapping[str, Sequence[float]] = GRID,
    train: Sequence[Case] = TRAIN,
    test: Sequence[Case] = TEST,
    seeds: Sequence[int] = (1, 2, 3, 4, 5),
    objective: str = KPIS[0],
    batch_s: float = 0.0,
    mapper: Mapper | None = None,
) -> WeightSearch:
    """Score every combination of ``grid`` on ``train``, choose the best on ``objective``, test it on ``test``.

    ``batch_s`` > 0 searches the weights of SSI decision epochs every ``batch_s`` seconds instead of the one-call
    auction's (the epochs bid with the same weights, :mod:`core.dispatch.batch`). ``mapper`` runs the
    simulations (:func:`core.closed_loop.comparison.compare`'s).
    """
    names = sorted(grid)
    configs = [
        Config(
            "ssi", batch_s, weights=tuple((n, float(w)) for n, w in zip(names, combo, strict=True) if w > 0)
        )
        for combo in itertools.product(*(grid[n] for n in names))
    ]
    training = compare(engine, cases=train, configs=configs, seeds=seeds, mapper=mapper)
    per = _scores(training, objective)
    sign = -1.0 if objective in HIGHER_IS_BETTER else 1.0
    ranked = sorted(configs, key=lambda c: (sign * float(per[c.name]), sum(w for _, w in c.weights)))
    chosen = ranked[0]
    study = Config("ssi", batch_s)
    tested = compare(
        engine,
        cases=test,
        configs=[study] if chosen == study else [study, chosen],
        seeds=seeds,
        mapper=mapper,
    )
    return WeightSearch(training, tested, chosen, objective)
