"""``bluelight --help`` lists every command as click would, without importing one of them."""

from __future__ import annotations

import subprocess
import sys

import click
from click.testing import CliRunner

from bluelight.cli import COMMANDS, main, summary
from tests.cli.runner import run


def test_every_registered_command_is_there_under_its_name() -> None:
    ctx = click.Context(main)
    for name in COMMANDS:
        command = main.get_command(ctx, name)
        assert isinstance(command, click.Command) and command.name == name, name
    assert main.get_command(ctx, "no-such-command") is None


def test_the_listing_is_clicks_own_listing_of_the_imported_commands() -> None:
    """The summaries read from source match what click makes of the commands themselves, row for row."""
    plain = click.Group("main", help=main.help, params=main.params, context_settings=main.context_settings)
    for name in COMMANDS:
        command = main.get_command(click.Context(main), name)
        assert command is not None
        plain.add_command(command, name)
    expected = CliRunner().invoke(plain, ["--help"]).stdout
    code, out, _ = run("--help")
    assert code == 0 and out == expected
    assert "generate" in out and "Run the dashboard" in out


def test_a_summary_that_names_no_function_is_an_error() -> None:
    import pytest

    with pytest.raises(LookupError, match="no such command function"):
        summary("bluelight.commands.routing:no_such_function")


def test_help_imports_no_command_and_no_numpy() -> None:
    """What keeps ``bluelight --help`` quick (its time is measured by ``bench/bench_cli.py``)."""
    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from bluelight.cli import main\n"
        "assert CliRunner().invoke(main, ['--help']).exit_code == 0\n"
        "print(' '.join(m for m in ('numpy', 'pandas', 'bluelight.commands.routing', 'core.study') "
        "if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert out.stdout.strip() == ""


def test_simulated_days_start_on_the_demo_weeks_monday_by_default() -> None:
    """The default follows the bundled demo week (chosen by a rule), so a command's figures are that week's."""
    from datetime import datetime

    import click
    from click.testing import CliRunner

    from bluelight.options import simulated_days
    from tests.conftest import DEMO_START

    seen: list[datetime] = []

    @click.command()
    @simulated_days(7)
    def probe(start: datetime, days: int, seed: int) -> None:
        seen.append(start)

    assert CliRunner().invoke(probe, []).exit_code == 0
    assert CliRunner().invoke(probe, ["--start", "2016-02-01"]).exit_code == 0
    assert [s.date().isoformat() for s in seen] == [DEMO_START.isoformat(), "2016-02-01"]
