from __future__ import annotations

import pandas as pd
import pytest

from core.closed_loop.comparison import DEFAULT_CONFIGS, KPIS, Config
from core.errors import ConfigError
from dashboard.figures import AUCTION_COLOUR, comparison_figure


def test_configurations_are_named_and_parsed_back() -> None:
    for config in DEFAULT_CONFIGS:
        assert Config.parse(config.name) == config
    assert Config.parse("psi/120s+compliance") == Config("psi", 120.0, "compliance")
    for text, message in (
        ("greedy", "unknown mechanism 'greedy'"),
        ("psi", "psi needs decision epochs"),
        ("ssi/0s", "epochs every 0 s"),
        ("ssi/-60s", "batch window -60 s"),
        ("ssi/soon", "write MECHANISM"),
        ("ssi/60s+teleport", "unknown relocation 'teleport'"),
        ("", "write MECHANISM"),
        ("ssi[late_risk]", "weights are"),
        ("ssi[late_risk=300", "weights are"),
        ("ssi[wings=3]", "unknown bid factor"),
    ):
        with pytest.raises(ConfigError, match=message):
            Config.parse(text)


def test_weights_beyond_travel_time_are_named_and_parsed_back() -> None:
    mixed = Config("ssi", 60.0, "auction", (("late_risk", 120.0), ("workload", 5.0)))
    assert mixed.name == "ssi/60s[late_risk=120,workload=5]+auction"
    assert Config.parse(mixed.name) == mixed
    listed = Config.parse_list(f"closest,ssi[late_risk=300],{mixed.name}")
    assert [c.name for c in listed] == ["closest", "ssi[late_risk=300]", mixed.name]
    assert listed[1].bid_weights == {"travel_time": 1.0, "late_risk": 300.0}


def test_the_comparison_figure_colours_what_the_ci_settles() -> None:
    rows = []
    for case in ("a day", "a week"):
        for config, (lo, hi) in {
            "better": (-30.0, -10.0),
            "worse": (10.0, 30.0),
            "unclear": (-5.0, 5.0),
        }.items():
            for k in KPIS:
                sign = -1.0 if k == KPIS[0] else 1.0  # a higher share within 8 minutes is better
                low, high = sorted((sign * lo, sign * hi))
                rows.append(
                    {
                        "case": case,
                        "config": config,
                        "kpi": k,
                        "historical": 100.0,
                        "effect": (low + high) / 2,
                        "ci_low": low,
                        "ci_high": high,
                        "n_seeds": 3,
                    }
                )
    fig = comparison_figure(pd.DataFrame(rows))
    assert len(fig.data) == 4 * 2  # four KPIs by two cases
    for trace in fig.data:
        assert list(trace.x) == ["better", "worse", "unclear"]
        assert list(trace.marker.color) == [AUCTION_COLOUR, "#d62728", "#999999"]
    assert "SYNTHETIC" in fig.layout.title.text
