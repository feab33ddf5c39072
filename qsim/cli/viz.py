"""``qsim compare``, ``qsim plot`` and ``qsim report``: thin commands over qsim.studies.compare, qsim.reports.plots, qsim.reports.html.

The commands raise :class:`qsim.core.errors.QsimError`; the ``qsim`` group (:class:`qsim.cli.app.QsimGroup`)
turns it into one ``Error: …`` line and exit code 1. Attach them with ``cli.add_command(compare)``
etc.
"""

from __future__ import annotations

import click

from qsim.cli.common import format_option, progress_bar, to_json
from qsim.core.errors import OptionError

_soc = click.option("--soc-init", type=float, help="Initial state of charge (fraction) for the runs made here.")
_miss = click.option("--trace-miss", type=click.Choice(["flag", "follow"]), default="flag", show_default=True,
                     help="Trace-miss mode for the runs made here (saved results keep theirs).")


@click.command()
@click.argument("items", nargs=-1, required=True, metavar="A B [C…]")
@format_option
@_soc
@_miss
def compare(items: tuple[str, ...], fmt: str, soc_init: float | None, trace_miss: str) -> None:
    """Compare runs side by side: totals, grouped losses, differences against the first (A).

    Each item is a saved result (.parquet from 'qsim run -o') or a run spec
    VEHICLE:CYCLE[:STRATEGY] (STRATEGY is for hybrids).

    \b
    Examples:
      qsim compare compact_bev:udds bolt_ev_coastdown:udds
      qsim compare base.parquet compact_bev:us06 --format json
    """
    from qsim.studies.compare import compare as compare_runs
    from qsim.studies.compare import load_item

    if len(items) < 2:
        raise OptionError("compare needs at least two items", fix="give A B [C…]")
    comparison = compare_runs([load_item(x, soc_init=soc_init, trace_miss=trace_miss) for x in items])
    if fmt == "json":
        click.echo(to_json(comparison.to_dict()))
        return
    from qsim.reports.render import console as Console

    Console().print(comparison_table(comparison))


def comparison_table(comparison):
    """A rich table: one column per run, and for each run after the first its difference (Δ)."""
    from rich.markup import escape
    from rich.table import Table

    from qsim.studies.compare import display

    runs = comparison.runs
    t = Table(title=f"qsim compare — Δ against {runs[0].label}", title_justify="left")
    t.add_column("quantity", no_wrap=True)
    for i, r in enumerate(runs):
        t.add_column(escape(r.label), justify="right", no_wrap=True, min_width=10)
        if i:
            t.add_column("Δ", justify="right", style="cyan", no_wrap=True)
    t.add_row("vehicle", *_with_blanks([escape(r.summary["vehicle"]) for r in runs]))
    t.add_row("cycle", *_with_blanks([escape(r.summary["cycle"]) for r in runs]), end_section=True)
    for row in comparison.rows:
        # round-off shows as 0, except in the residual row, whose size is the point
        noise = 0.0 if row.key == "balance_residual_j" else display(row.noise, row.unit)[0] or 0.0
        shown = [display(v, row.unit) for v in row.values]
        unit = next((u for v, u in shown if v is not None), row.unit)
        diffs = [display(d, row.unit)[0] for d in row.diffs]
        out = []
        for i, (v, _) in enumerate(shown):
            out.append(_num(v, noise))
            if i:
                pct = row.diffs_pct[i]
                text = "" if diffs[i] is None else _num(diffs[i], noise, signed=True)
                if pct is not None and abs(diffs[i] or 0.0) > noise:
                    text += f" ({pct:+.0f} %)" if abs(pct) >= 10 else f" ({pct:+.1f} %)"
                out.append(text)
        name = escape(f"{row.label} [{unit}]")
        label = {"group": f"[bold]{name}[/]", "line": f"  {name}",
                 "source": f"[italic]source: {name}[/]"}.get(row.kind, name)
        t.add_row(label, *out, end_section=row.kind == "total" and row.key == "balance_residual_j")
    return t


def _with_blanks(values: list[str]) -> list[str]:
    out = []
    for i, v in enumerate(values):
        out.append(v)
        if i:
            out.append("")
    return out


def _num(v: float | None, noise: float = 0.0, signed: bool = False) -> str:
    """A number for the table: ``—`` when absent, ``0`` for round-off, else 3 decimals."""
    if v is None:
        return "—"
    if abs(v) <= noise:
        v = 0.0
    if v != 0 and abs(v) < 1e-3:
        return f"{v:+.2e}" if signed else f"{v:.2e}"
    return f"{v:+,.3f}" if signed else f"{v:,.3f}"


@click.command()
@click.argument("result", metavar="RESULT.parquet")
@click.option("--kind", "-k", required=True, metavar="KIND",
              help="speed, power, soc, engine_map, motor_map, losses, or all (one file per kind that applies).")
@click.option("--output", "-o", required=True, type=click.Path(dir_okay=False),
              help="Image file (.png, .svg or .pdf); with --kind all, FILE_<kind>.png etc.")
@click.option("--dpi", type=int, default=110, show_default=True, help="Resolution of PNG output.")
def plot(result: str, kind: str, output: str, dpi: int) -> None:
    """Plot a saved RESULT (.parquet from 'qsim run -o'; a VEHICLE:CYCLE spec is run first).

    Needs the plot extra: pip install "qsim-vehicle[plot]". The map kinds reload the vehicle file named in
    the result for its maps.

    \b
    Examples:
      qsim plot run.parquet --kind motor_map -o motor.png
      qsim plot run.parquet --kind all -o plots/run.svg    # plots/run_speed.svg, …
    """
    from qsim.reports.plots import check_kind, check_output, plot_result
    from qsim.studies.compare import load_item

    check_kind(kind)
    check_output(output)
    for path in plot_result(load_item(result), kind, output, dpi=dpi):
        click.echo(f"wrote {path}")


@click.command()
@click.argument("vehicle", required=False)
@click.argument("cycle", required=False)
@click.option("--from", "from_file", metavar="RESULT.parquet", help="Report a saved result instead of running.")
@click.option("--output", "-o", required=True, type=click.Path(dir_okay=False), help="HTML file to write.")
@click.option("--strategy", help="Energy-management strategy (hybrids only).")
@_soc
@_miss
def report(vehicle: str | None, cycle: str | None, from_file: str | None, output: str, strategy: str | None,
           soc_init: float | None, trace_miss: str) -> None:
    """Write a self-contained HTML report of VEHICLE over CYCLE (or of a saved result).

    One file that opens offline: summary, energy-flow Sankey diagram, plots, the vehicle's
    parameters and the inputs' names, hashes and qsim version.

    \b
    Examples:
      qsim report compact_bev udds -o report.html
      qsim report --from run.parquet -o report.html
    """
    from qsim.reports.html import check_output, write_report
    from qsim.studies.compare import RunSpec, read_result, run_spec

    if from_file and (vehicle or cycle):
        raise OptionError("give either VEHICLE CYCLE or --from RESULT.parquet, not both",
                          fix="drop one of them")
    check_output(output)
    if from_file and strategy:
        raise OptionError("--strategy applies to a run, not to a saved result", fix="leave it out")
    if not from_file and not (vehicle and cycle):
        raise OptionError("missing VEHICLE and CYCLE (or --from RESULT.parquet)",
                          fix="e.g. qsim report compact_bev udds -o report.html")
    with progress_bar(2) as step:  # (the plots take seconds: a bar on a terminal, nothing in CI logs)
        if from_file:
            step(f"reading {from_file}")
            data = read_result(from_file)
        else:
            step(f"running {vehicle} on {cycle}")
            data = run_spec(RunSpec(str(vehicle), str(cycle), strategy), soc_init=soc_init, trace_miss=trace_miss)
        step("drawing the plots and the Sankey diagram")
        built = write_report(data, output)
    for note in built.notes:
        click.echo(f"Warning: {note}", err=True)
    click.echo(f"wrote {output}")
