"""``bluelight``: one click group; each subcommand is a short function whose docstring is its help.

The commands live in :mod:`bluelight.commands`, one module per topic, and are registered by one table,
:data:`COMMANDS`. A command's module is imported only when that command runs (or shows its own help), so
``bluelight --help`` reads the summaries from the modules' source instead and loads neither NumPy nor the domain.

Domain errors (:class:`core.errors.BluelightError`) become a one-line message and exit code 1 here, at the edge,
and nowhere else. Options fall back to ``BLUELIGHT_*`` environment variables.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import logging
import sys
from functools import cache
from pathlib import Path
from typing import Any

import click

from core.errors import BluelightError

COMMANDS: dict[str, str] = {
    "eta": "bluelight.commands.routing:eta",
    "network": "bluelight.commands.routing:network_info",
    "demo": "bluelight.commands.routing:demo",
    "generate": "bluelight.commands.data:generate",
    "validate": "bluelight.commands.data:validate",
    "calibrate-report": "bluelight.commands.data:calibrate_report",
    "journeys": "bluelight.commands.journeys:journeys",
    "calibrate-profile": "bluelight.commands.journeys:calibrate_profile",
    "rank-check": "bluelight.commands.journeys:rank_check_command",
    "experiment": "bluelight.commands.experiments:experiment",
    "benchmark-engines": "bluelight.commands.experiments:benchmark_engines_command",
    "negative-control": "bluelight.commands.experiments:negative_control_command",
    "positive-control": "bluelight.commands.experiments:positive_control_command",
    "sensitivity": "bluelight.commands.experiments:sensitivity_command",
    "closed-loop": "bluelight.commands.closed_loop:closed_loop_command",
    "closed-loop-compare": "bluelight.commands.closed_loop:closed_loop_compare_command",
    "tune-weights": "bluelight.commands.closed_loop:tune_weights_command",
    "feed": "bluelight.commands.live:feed",
    "token": "bluelight.commands.access:token",
    "user": "bluelight.commands.access:user",
    "worker": "bluelight.commands.workers:worker",
    "replay": "bluelight.commands.workers:replay",
    "serve": "bluelight.commands.workers:serve",
}
"""Every subcommand: its name and where its click command is (``module:attribute``)."""


@cache
def _docstrings(module: str) -> dict[str, str]:
    """Each top-level function's docstring in a module's source, read with :mod:`ast` instead of importing it."""
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None, module
    tree = ast.parse(Path(spec.origin).read_text())
    return {n.name: ast.get_docstring(n) or "" for n in tree.body if isinstance(n, ast.FunctionDef)}


def summary(target: str) -> str:
    """A command's help as click takes it from its function's docstring (cut at a form feed), without the import.

    Listing the commands so costs one parse a module, not the imports of nineteen commands.
    """
    module, attr = target.split(":")
    doc = _docstrings(module).get(attr)
    if doc is None:
        msg = f"{target}: no such command function"
        raise LookupError(msg)
    return doc.split("\f")[0]


class _Commands(click.Group):
    """The :data:`COMMANDS`, imported when used; a :class:`BluelightError` becomes ``Error: <message>``, exit 1."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        target = COMMANDS.get(cmd_name)
        if target is None:
            return None
        module, attr = target.split(":")
        command = getattr(importlib.import_module(module), attr)
        assert isinstance(command, click.Command), target
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """Click's own listing (:meth:`click.Group.format_commands`), from :func:`summary`."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(len(n) for n in names)
        rows = [(n, click.Command(n, help=summary(COMMANDS[n])).get_short_help_str(limit)) for n in names]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except BluelightError as err:
            raise click.ClickException(str(err)) from err


@click.group(
    cls=_Commands, context_settings={"auto_envvar_prefix": "BLUELIGHT", "help_option_names": ["-h", "--help"]}
)
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug) on stderr.")
def main(verbose: int) -> None:
    """Bluelight: market-based ambulance dispatch on the London road network."""
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(
        level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stderr
    )
