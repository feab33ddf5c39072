"""``qsim import``: vehicles of other tools as qsim vehicle files (``qsim import fastsim``)."""

from __future__ import annotations

import click

from qsim.cli.common import reports_errors


@click.group("import")
def import_group() -> None:
    """Import a vehicle of another tool as a qsim vehicle file."""


@import_group.command("fastsim")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False),
              help="the qsim vehicle file to write (its curves go beside it)")
@click.option("--row", default=None, help="a vehicle of a FASTSim 2 vehicle database CSV, by its Scenario name")
@reports_errors()
def fastsim(file: str, output: str, row: str | None) -> None:
    """Import a FASTSim 3 vehicle file (YAML) or a FASTSim 2 vehicle database row (--row NAME).

    \b
    Example:
      qsim import fastsim 2022_Renault_Zoe_ZE50_R135.yaml -o zoe.toml
      qsim run zoe.toml udds
    """
    from qsim.io import fastsim as importer

    written = importer.import_file(file, output, row=row)
    for path in written:
        click.echo(f"wrote {path}")
