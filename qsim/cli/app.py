"""The ``qsim`` command line: a thin layer over the library.

Library errors (:class:`qsim.core.errors.QsimError`) become one ``Error: …`` line on stderr and exit
code 1, never a traceback (:mod:`qsim.cli.common`, shared by every command).
"""

from __future__ import annotations

import gc
import sys

import click

from qsim._version import DIST_NAME, __version__
from qsim.cli.common import error_lines, format_option, handle_sigterm, to_json
from qsim.kernels import allocator
from qsim.strategies.names import NAMES as STRATEGY_NAMES

EXIT_TRACE_MISS = 3


# Commands that live in their own modules, imported only when they run (or for --help), so that
# `qsim run` does not pay for the trip, sweep, plot or report machinery: name -> (module, attribute)
LAZY_COMMANDS = {
    "trip": ("trip", "trip"), "compare": ("viz", "compare"), "plot": ("viz", "plot"),
    "report": ("viz", "report"), "range": ("reg", "range_command"), "label": ("reg", "label_command"),
    "sweep": ("sweep", "sweep"), "table": ("sweep", "table"), "baseline": ("sweep", "baseline"),
    "check": ("sweep", "check"), "estimate": ("real", "estimate"), "circuit": ("real", "circuit"),
    "perf": ("real", "perf"), "powernet": ("real", "powernet"), "import": ("imports", "import_group"),
    "keys": ("keys", "keys"), "coastdown": ("convert", "coastdown"),
}


class QsimGroup(click.Group):
    """Errors become one ``Error:`` line; the commands of LAZY_COMMANDS load on first use."""

    def list_commands(self, ctx) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(LAZY_COMMANDS))

    def get_command(self, ctx, name: str):
        command = super().get_command(ctx, name)
        if command is None and name in LAZY_COMMANDS:
            import importlib

            module, attr = LAZY_COMMANDS[name]
            command = getattr(importlib.import_module(f"{__package__}.{module}"), attr)
            self.add_command(command, name)
        return command

    def invoke(self, ctx):
        with error_lines():
            return super().invoke(ctx)


@click.group(cls=QsimGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(version=__version__, prog_name="qsim", message=f"%(prog)s %(version)s (distribution {DIST_NAME})")
def cli() -> None:
    """qsim — where a vehicle's energy goes over a drive cycle.

    A backward quasi-static calculator: from a prescribed speed trace it works back from the wheels
    through final drive, gearbox, motor or engine, power bus and battery.

    Environment: QSIM_KERNELS picks the battery SOC solver (and with it how a series hybrid's
    thermostat and power follower run). auto (default): the array solver, except in sweeps of 4
    million variant-intervals or more (a series hybrid's: 0.5 million) when numba is installed
    (pip install 'qsim-vehicle[fast]'), which take the compiled one; numba or numpy: always that one.
    QSIM_MALLOC=system keeps glibc's default heap settings (qsim otherwise keeps freed array memory
    for reuse, see the README's Speed section).

    \b
    Example:
      qsim run compact_bev udds
      qsim run vehicles/my_car.toml my_trace.csv --format json
    """
    from qsim.kernels import choice as kernels

    kernels.mode()  # a bad QSIM_KERNELS is an error before any work


@cli.command()
@click.argument("vehicle")
@click.argument("cycle")
@format_option
@click.option("--output", "-o", type=click.Path(dir_okay=False),
              help="Write the time series (.parquet, or a plain .csv with its provenance in FILE.json).")
@click.option("--soc-init", type=float, help="Initial state of charge (fraction), overrides the vehicle's.")
@click.option("--trace-miss", type=click.Choice(["flag", "follow"]), default="flag", show_default=True,
              help="flag: evaluate the prescribed trace and report misses; follow: evaluate the achievable trace.")
@click.option("--strict", is_flag=True, help=f"Exit with code {EXIT_TRACE_MISS} if the vehicle misses the trace.")
@click.option("--breakdown/--no-breakdown", default=True, show_default=True, help="Show the loss breakdown tables (with --phases: per phase too).")
@click.option("--phases", is_flag=True, help="Also report every total and loss line per phase (WLTC phases, FTP bags, …).")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False),
              help="Also draw plots (.png/.svg/.pdf, needs qsim-vehicle[plot]); several kinds go to FILE_<kind>.png.")
@click.option("--plot-kind", default="all", show_default=True, metavar="KIND",
              help="speed, power, soc, engine_map, motor_map, generator_map, losses or all.")
@click.option("--strategy", type=click.Choice(STRATEGY_NAMES),
              help="Series hybrids: supervisory strategy, overrides the vehicle's [control] strategy.")
@click.option("--vs-optimum", is_flag=True,
              help="Series hybrids: also report the gap to the dynamic-programming optimum.")
def run(vehicle, cycle, fmt, output, soc_init, trace_miss, strict, breakdown, phases, plot_file, plot_kind,
        strategy, vs_optimum):
    """Simulate VEHICLE over CYCLE and print the energy totals.

    VEHICLE and CYCLE are file paths or bundled names ('qsim vehicles', 'qsim cycles'); join cycles
    with '+', e.g. us06+hwfet.

    \b
    Examples:
      qsim run compact_bev udds
      qsim run midsize_conventional wltc_class3b --format json
      qsim run compact_bev us06+hwfet -o us06_hwfet.parquet
      qsim run series_hev udds --strategy ecms --vs-optimum
    """
    from qsim.core.cycle import load_cycle
    from qsim.core.simulation import simulate
    from qsim.io.vehicle import load_vehicle

    if output:  # a bad -o fails before any work (a FIFO, a device or a folder there: refused)
        from qsim.io.output import FORMATS, check_output_path

        check_output_path(output, FORMATS, "output")
    veh = load_vehicle(vehicle)
    cyc = load_cycle(cycle)
    if plot_file:  # fail before simulating
        from qsim.reports.plots import check_kind, check_output

        check_kind(plot_kind)
        check_output(plot_file)
    result = simulate(veh, cyc, soc_init=soc_init, trace_miss=trace_miss, strategy=strategy, vs_optimum=vs_optimum)
    s = result.summary()
    report = None
    if phases:
        from qsim.cli.reg import phase_report

        report = phase_report(result)  # raises before any output: one Error: line
    if output:
        from qsim.io.output import write_timeseries

        write_timeseries(result, output)
    if plot_file:
        from qsim.reports.plots import plot_result

        for p in plot_result(result, plot_kind, plot_file):
            click.echo(f"plot written to {p}", err=(fmt == "json"))
    if fmt == "json":
        click.echo(to_json({**s, "phases": report} if phases else s))
    else:
        from qsim.reports.render import print_tables, summary_table

        print_tables(summary_table(s, breakdown=breakdown))
        if phases:
            from qsim.cli.reg import print_phase_report

            print_phase_report(report, breakdown=breakdown)
        if output:
            from pathlib import Path

            extra = f" (provenance and units: {Path(output).name}.json)" if output.lower().endswith(".csv") else ""
            click.echo(f"time series written to {output}{extra}")
    if s["trace_miss_s"] > 0:
        click.echo(f"Warning: {s['vehicle']} misses the {s['cycle']} trace for {s['trace_miss_s']:.0f} s "
                   f"(limited by {s['trace_miss_limit']})", err=True)
        if strict:
            sys.exit(EXIT_TRACE_MISS)


@cli.command()
@format_option
def cycles(fmt):
    """List the bundled drive cycles.

    \b
    Example:
      qsim cycles --format json
    """
    from qsim.core.cycle import load_cycle
    from qsim.io.resources import bundled_names

    rows = [load_cycle(n).stats() for n in bundled_names("cycles")]
    if fmt == "json":
        click.echo(to_json(rows))
        return
    from qsim.reports.render import console as Console
    from qsim.reports.render import list_table

    for r in rows:
        r["distance_km"] = r["distance_m"] / 1000
        r["max_kmh"] = r["max_speed_mps"] * 3.6
        r["mean_kmh"] = r["mean_speed_mps"] * 3.6
    Console().print(list_table(rows, [("name", "name", "{}"), ("duration_s", "duration s", "{:.0f}"),
                                      ("distance_km", "distance km", "{:.3f}"), ("max_kmh", "max km/h", "{:.1f}"),
                                      ("mean_kmh", "mean km/h", "{:.1f}"), ("stops", "stops", "{}")],
                               "Bundled drive cycles"))


@cli.command()
@format_option
def vehicles(fmt):
    """List the bundled vehicles.

    \b
    Example:
      qsim vehicles
    """
    from qsim.io.resources import bundled_names, data_dir
    from qsim.io.vehicle import read_vehicle_toml

    rows = []
    for n in bundled_names("vehicles"):
        path = data_dir("vehicles") / f"{n}.toml"
        raw, _ = read_vehicle_toml(path)
        rows.append({"name": n, "powertrain": raw.get("powertrain"), "description": raw.get("description", ""),
                     "path": str(path)})
    if fmt == "json":
        click.echo(to_json(rows))
        return
    from qsim.reports.render import console as Console
    from qsim.reports.render import list_table

    Console().print(list_table(rows, [("name", "name", "{}"), ("powertrain", "powertrain", "{}"),
                                      ("description", "description", "{}")], "Bundled vehicles"))


@cli.command()
def schema():
    """Print the JSON Schema of the vehicle file format (for editor completion).

    \b
    Example:
      qsim schema > qsim-vehicle.schema.json
    """
    from qsim.io.schema import VehicleSpec

    click.echo(to_json(VehicleSpec.model_json_schema()))


@cli.command()
@click.argument("vehicle")
@format_option
def show(vehicle, fmt):
    """Print the resolved VEHICLE with derived figures (masses, peak powers, pack energy).

    \b
    Example:
      qsim show compact_bev
    """
    from qsim.io.vehicle import load_vehicle

    veh = load_vehicle(vehicle)
    doc = {"name": veh.name, "powertrain": veh.powertrain, "source": veh.source, "sha256": veh.sha256,
           "derived": veh.derived, "spec": veh.spec.model_dump(mode="json", exclude_none=True)}
    if fmt == "json":
        click.echo(to_json(doc))
        return
    from rich.table import Table

    from qsim.reports.render import console as Console

    console = Console()
    t = Table(title=f"{veh.name} ({veh.powertrain}) — {veh.source}", title_justify="left", show_header=False)
    t.add_column("key", style="bold")
    t.add_column("value", justify="right")
    for k, v in veh.derived.items():
        t.add_row(k, f"{v:,.4g}")
    console.print(t)
    spec = Table(title="parameters", title_justify="left", show_header=False)
    spec.add_column("key")
    spec.add_column("value")

    def walk(prefix, node):
        for k, v in node.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            else:
                spec.add_row(f"{prefix}{k}", str(v))

    walk("", doc["spec"])
    console.print(spec)


def main() -> None:  # console-script entry point
    handle_sigterm()  # first: SIGTERM is one `Error: interrupted` line and exit 143, like Ctrl-C's 130
    allocator.tune()  # a process-wide setting: the program applies it, not `import qsim`
    # What the imports built lives until the process ends: take it out of the cyclic garbage
    # collector's sight, so that neither a collection during the command nor the interpreter's
    # shutdown walks those objects again (README, Speed). Objects the command creates are
    # collected as usual.
    gc.freeze()
    cli(prog_name="qsim")


if __name__ == "__main__":
    main()
