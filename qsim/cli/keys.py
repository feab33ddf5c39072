"""``qsim keys [SECTION]``: the vehicle file's keys, readable in a terminal (docs/vehicle-keys.md in print)."""

from __future__ import annotations

import click

from qsim.cli.common import format_option, reports_errors, to_json
from qsim.core.errors import QsimError


@click.command()
@click.argument("section", required=False)
@format_option
@reports_errors()
def keys(section: str | None, fmt: str) -> None:
    """List the vehicle file's keys: unit, default, range, description, example.

    SECTION (chassis, battery, motor, auxiliaries.hvac, …) limits the list to the keys under it.
    The same reference is docs/vehicle-keys.md; `qsim schema` prints the JSON Schema.

    \b
    Examples:
      qsim keys
      qsim keys battery
    """
    from dataclasses import asdict

    from qsim.io import keys as reference

    rows = reference.all_keys()
    if section:
        prefix = section.strip().strip(".").lower()
        rows = [k for k in rows if k.key == prefix or k.key.startswith(prefix + ".")]
        if not rows:
            from difflib import get_close_matches

            names = reference.sections()
            near = get_close_matches(prefix, names, n=1)
            hint = f"did you mean '{near[0]}'?" if near else "sections: " + ", ".join(names)
            raise QsimError(f"no section or key '{section}' in the vehicle file ({hint})")
    if fmt == "json":
        click.echo(to_json([asdict(k) for k in rows]))
        return
    from rich.markup import escape

    from qsim.reports.render import console as make_console

    console = make_console(highlight=False)
    for k in rows:
        head = f"[bold]{escape(k.key)}[/]" + (f"  ({escape(k.variant)})" if k.variant else "")
        console.print(head)
        facts = [f"unit {k.unit}", f"default {k.default}"] + ([f"range {k.range}"] if k.range else [])
        console.print(escape("    " + "; ".join(facts) + f"; type {k.type}"))
        console.print(escape(f"    {k.description}"))
        if k.example:
            console.print(escape(f"    example: {k.key.rsplit('.', 1)[-1]} = {k.example}"))
