"""Helpers for CLI tests of the visualisation commands (compare, plot, report)."""

from __future__ import annotations

import click
from click.testing import CliRunner

from qsim.cli.app import QsimGroup
from qsim.cli.viz import compare, plot, report


def viz_cli() -> click.Group:
    """A stand-in for the ``qsim`` group with the three commands attached."""

    @click.group(cls=QsimGroup)
    def group() -> None:
        pass

    for command in (compare, plot, report):
        group.add_command(command)
    return group


def invoke(*args: str):
    return CliRunner().invoke(viz_cli(), list(args))


def error_line(result) -> str:
    """The single ``Error: …`` line of a failed command (asserts there is exactly one line)."""
    assert result.exit_code == 1, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    assert lines[0].startswith("Error: ")
    return lines[0]
