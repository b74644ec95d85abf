"""The experiments page: the study's conditions and the engine benchmark, run in the workers."""

from __future__ import annotations

from dash import dcc, html

from core.closed_loop.comparison import CASES, DEFAULT_CONFIGS
from core.dispatch.mechanisms import ONE_CALL_NOTE
from core.study.experiments import CONDITIONS, LFB_CONDITION
from dashboard import ids
from dashboard.services import Services

__all__ = ["experiments_page"]


def experiments_page(services: Services) -> html.Div:
    """Choices, progress, the results table, the figures and the CSV download."""
    mechanisms = [
        {"label": "ssi (the auction; OSI and PSI award the same for one call)", "value": "ssi"},
        {"label": "closest (nearest by straight line; RR awards the same)", "value": "closest"},
    ]
    return html.Div(
        [
            dcc.Store(id=ids.EXP_RUNS),
            dcc.Interval(id=ids.EXP_POLL, interval=services.settings.poll_ms),
            dcc.Download(id=ids.EXP_DOWNLOAD),
            html.H2("Experiments"),
            html.P(
                "The study's conditions: a period (1M January, 12M the year, 1W the data set's first week) × a place "
                "(1C Haringey CCG, nC all London). Category A calls, historical vehicle vs auction winner, both timed "
                "by the same engine. LFB-2009 asks the study's question of REAL dispatches: was each of 6,708 London "
                "Fire Brigade dwelling fires of 2009 served by the station with the fastest engine time (every station "
                "assumed available)?",
                className="muted",
            ),
            html.Div(
                [
                    html.Div(
                        [
                            html.Label("Conditions"),
                            dcc.Checklist(
                                id=ids.EXP_CONDITIONS,
                                options=[
                                    *CONDITIONS,
                                    {
                                        "label": f"{LFB_CONDITION} (REAL DATA: LFB fires, fastest station)",
                                        "value": LFB_CONDITION,
                                    },
                                ],
                                value=["1W-1C", "1W-nC"],
                                inline=True,
                            ),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Engines"),
                            dcc.Checklist(
                                id=ids.EXP_ENGINES,
                                options=["blue-light", "blue-light-literature", "civilian"],
                                value=["blue-light"],
                            ),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Mechanism"),
                            dcc.Dropdown(
                                id=ids.EXP_MECHANISM, options=mechanisms, value="ssi", clearable=False
                            ),
                            html.P(ONE_CALL_NOTE, className="muted"),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Calls per condition (0 = all)"),
                            dcc.Input(id=ids.EXP_SAMPLE, type="number", min=0, step=1, value=100),
                        ]
                    ),
                ],
                className="exp-controls",
            ),
            html.Div(
                [
                    html.Button("Run experiments", id=ids.EXP_RUN_BUTTON, n_clicks=0, className="button"),
                    html.Button(
                        "Run engine benchmark", id=ids.EXP_BENCH_BUTTON, n_clicks=0, className="button"
                    ),
                    html.Button("Download CSV", id=ids.EXP_DOWNLOAD_BUTTON, n_clicks=0, className="button"),
                ],
                className="buttons",
            ),
            html.Progress(id=ids.EXP_PROGRESS, value="0", max="1", className="progress"),
            html.Div(id=ids.EXP_MESSAGE, className="message", role="alert"),
            html.Div(id=ids.EXP_TABLE),
            html.Div(id=ids.EXP_FIGURES),
            comparison_section(),
        ],
        className="experiments",
    )


def comparison_section() -> html.Div:
    """The closed-loop comparison: cases × configurations × seeds, run in a worker, shown as a figure and table."""
    return html.Div(
        [
            dcc.Store(id=ids.CMP_RUN),
            html.H2("Closed-loop comparison (SYNTHETIC)"),
            html.P(
                "Mechanisms × relocation in the fleet simulation against the historical-dispatcher model, on the "
                "same generated calls: each effect is a configuration minus the historical model, the mean over "
                "seeds with a t-based 95% CI (n = seeds). MECHANISM/60s allocates all waiting calls every 60 s; "
                "+auction is move-up by auction, +compliance a compliance table. A week with every configuration "
                "takes about half an hour in one worker; a surge day with four, a few minutes.",
                className="muted",
            ),
            html.Div(
                [
                    html.Div(
                        [
                            html.Label("Cases"),
                            dcc.Checklist(
                                id=ids.CMP_CASES,
                                options=[{"label": c.label, "value": k} for k, c in CASES.items()],
                                value=["surge"],
                            ),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Configurations"),
                            dcc.Checklist(
                                id=ids.CMP_CONFIGS,
                                options=[c.name for c in DEFAULT_CONFIGS],
                                value=["closest", "ssi/60s", "ssi/60s+auction", "ssi/60s+compliance"],
                                inline=True,
                            ),
                        ]
                    ),
                    html.Div(
                        [
                            html.Label("Seeds"),
                            dcc.Input(id=ids.CMP_SEEDS, type="number", min=2, max=20, step=1, value=3),
                        ]
                    ),
                ],
                className="exp-controls",
            ),
            html.Button("Run comparison", id=ids.CMP_BUTTON, n_clicks=0, className="button"),
            html.Div(id=ids.CMP_MESSAGE, className="message", role="alert"),
            html.Div(id=ids.CMP_RESULT),
        ],
        className="comparison",
    )
