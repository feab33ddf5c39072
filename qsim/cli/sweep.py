"""``qsim sweep``, ``qsim table``, ``qsim baseline`` and ``qsim check`` (attached to the ``qsim`` group).

Each command turns library errors into one ``Error: …`` line and exit code 1 itself
(:func:`qsim.cli.common.reports_errors`), so it behaves the same attached to :data:`qsim.cli.app.cli`
or run on its own.
"""

from __future__ import annotations

import math
import sys
import time

import click

from qsim.cli.common import format_option, reports_errors, to_json

# a sweep interrupted with Ctrl-C says how to go on
_errors = reports_errors("interrupted (a sweep keeps its finished parts: complete it with --resume)")


# --------------------------------------------------------------------------------------------
# sweep / table


def _rate(x: float) -> str:
    """A vehicle-seconds-per-second figure, readable at any size (``12.3 k``, ``4.56 M``)."""
    if math.isnan(x):
        return "?"
    if x >= 1e6:
        return f"{x / 1e6:,.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:,.1f} k"
    return f"{x:,.0f}"


def rate_text(done: float, elapsed_s: float | None, duration_s: float) -> str:
    """The progress bar's rate: variants done per second since the bar started, and the vehicle-
    seconds that makes (``duration_s`` per variant: the cycles' total duration). The average since
    the start, not rich's windowed speed, which a process pool's results arriving in bursts inflated
    several-fold above the sweep's own figure."""
    if not done or not elapsed_s:
        return ""
    speed = done / elapsed_s
    return f"{speed:,.0f} variants/s · {_rate(speed * duration_s)} veh-s/s"


def _progress(quiet: bool, label: str, duration_s: float):
    """A rich progress bar (variants done, rate in variants/s and vehicle-s/s, ETA) on stderr."""
    if quiet:
        return None, None
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class Rate(ProgressColumn):
        def render(self, task):
            return Text(rate_text(task.completed, task.elapsed, duration_s), style="progress.data.speed")

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), Rate(),
                   TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                   console=Console(stderr=True), transient=False)
    state = {"task": None}

    def update(done: int, total: int) -> None:
        if state["task"] is None:  # started by the first report, after the inputs were checked
            bar.start()
            state["task"] = bar.add_task(label, total=total)
        bar.update(state["task"], completed=done)

    return bar, update


def _print_analysis(a: dict, fmt: str) -> None:
    if fmt == "json":
        click.echo(to_json(a))
        return
    from rich.table import Table

    from qsim.reports.render import console as Console

    console = Console()
    obj = a["objective"]
    t = Table(title=f"best {len(a['best'])} of {a['n_done']} variants by {obj} "
                    f"({'max' if a['maximize'] else 'min'}, mean over {', '.join(a['cycles'])})",
              title_justify="left")
    cols = list(a["best"][0].keys()) if a["best"] else ["variant", obj]
    for c in cols:  # per-cycle objective columns are headed by the cycle's name
        head = c[len(obj) + 1:-1] if c.startswith(f"{obj}[") else c
        t.add_column(head, justify="right", overflow="fold")
    for row in a["best"]:
        t.add_row(*[f"{v:.6g}" if isinstance(v, float) else str(v) for v in row.values()])
    console.print(t)
    if a["sensitivity"]:
        s = Table(title=f"sensitivity of {obj} (effect: range of the mean over each key's values)",
                  title_justify="left")
        extra = [c for c in ("sobol_s1", "sobol_st", "morris_mu_star", "morris_sigma") if c in a["sensitivity"][0]]
        for c in ("key", "values", "effect", "spearman", "elasticity", *extra):
            s.add_column(c.replace("sobol_", "").replace("morris_", ""), justify="right" if c != "key" else "left")
        for r in a["sensitivity"]:
            s.add_row(r["key"], str(r["values"]), f"{r['effect']:.4g}",
                      "" if r["spearman"] is None else f"{r['spearman']:+.3f}",
                      "" if r["elasticity"] is None else f"{r['elasticity']:+.3g}", *[f"{r[c]:.3g}" for c in extra])
        console.print(s)
        if a.get("global_sensitivity") and not a["global_sensitivity"].startswith(("sobol", "morris")):
            console.print(f"no global indices: {a['global_sensitivity']}", markup=False)
    if a["n_failed"]:
        console.print(f"{a['n_failed']} variant(s) failed, e.g.: {a['errors'][0]}", style="yellow")


summary_options = [
    click.option("--objective", help="Column to rank by (default: electric_wh_per_km for battery-electric "
                                     "variants, fuel_cs_corrected_l_per_100km for hybrids, else "
                                     "fuel_l_per_100km)."),
    click.option("--top", type=click.IntRange(1), default=10, show_default=True, help="Variants to show."),
    click.option("--maximize", is_flag=True, help="Rank the largest values first."),
    click.option("--cycle", "only_cycle", help="Rank by this cycle only (default: mean over the cycles)."),
    format_option,
]


def _with(options):
    def deco(fn):
        for opt in reversed(options):
            fn = opt(fn)
        return fn

    return deco


@click.command()
@click.argument("args", nargs=-1, metavar="VEHICLE CYCLE [CYCLE…]")
@click.option("--set", "sets", multiple=True, metavar="KEY=SPEC",
              help="Vary a TOML key: a list a,b,c, a range start:stop:step (stop included), or with "
                   "--sample normal(mu,sigma) / uniform(a,b). Repeat for several keys.")
@click.option("--grid", "combine", flag_value="grid", help="Every combination of the values (default).")
@click.option("--zip", "combine", flag_value="zip", help="The i-th value of every key together.")
@click.option("--sample", type=click.IntRange(1), metavar="N", help="N variants by Latin hypercube sampling "
              "(or --design).")
@click.option("--seed", type=int, help="Seed of --sample (default 0).")
@click.option("--design", "--sampler", "sampler", type=click.Choice(["lhs", "sobol", "halton", "saltelli", "morris"]),
              default=None,
              help="Design of --sample: lhs (Latin hypercube, default), sobol, halton (scipy.stats.qmc, seeded; "
                   "sobol and halton made block by block); saltelli "
                   "(N·(keys+2) variants, Sobol' indices) or morris (N trajectories, N·(keys+1) variants) for "
                   "global sensitivity with SALib (qsim-vehicle[salib]).")
@click.option("--sweep-file", type=click.Path(dir_okay=False), help="Read the sweep from a TOML file "
              "(vehicle, cycles, combine, samples, seed, [set]); arguments and options given here override it.")
@click.option("--output", "-o", type=click.Path(), help="Result dataset (a folder of Parquet parts, partitioned "
              "by cycle): a path or an fsspec URL (file://, s3://, gs://, abfs://).")
@click.option("--storage-option", "storage_opts", multiple=True, metavar="KEY=VALUE",
              help="An argument of the output URL's filesystem (e.g. endpoint_url=http://127.0.0.1:9000); "
                   "VALUE is read as JSON when it parses. Repeat for several.")
@click.option("--resume", is_flag=True, help="Complete the dataset at -o: run only the variants it lacks.")
@click.option("--workers", type=click.IntRange(1), help="Local worker processes (default: the core count).")
@click.option("--scheduler", metavar="ADDRESS", help="Run on a Dask cluster (tcp://host:8786), or 'local' for "
              "a dask.distributed LocalCluster (needs qsim-vehicle[dask]).")
@click.option("--part-size", type=click.IntRange(1), metavar="N", help="Variants per block (one task, one part "
              "file per cycle; default: a few blocks per worker, 64…4096).")
@click.option("--connect-timeout", type=click.FloatRange(0.1), default=10.0, show_default=True,
              help="Seconds to wait for the Dask scheduler.")
@click.option("--build-each", is_flag=True, help="Build every variant's vehicle from the file (slower; the "
              "default builds one per distinct value and verifies a sample).")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no closing line.")
@click.option("--summary", "summary_path", type=click.Path(), metavar="RESULTS",
              help="Print the best variants and sensitivities of a result dataset instead of running.")
@_with(summary_options)
@_errors
def sweep(args, sets, combine, sample, sampler, seed, sweep_file, output, storage_opts, resume, workers, scheduler,
          part_size, connect_timeout, build_each, quiet, summary_path, objective, top, maximize, only_cycle, fmt):
    """Run VEHICLE over each CYCLE for every variant of the --set parameters.

    KEY is a dotted TOML key of the vehicle file (chassis.mass_kg, battery.cells_parallel,
    motor.peak_power_w, …). Writes one row per variant × cycle (the varied keys, energy totals,
    losses, trace miss, error) to a Parquet dataset that pyarrow, pandas or polars read as one table.
    Sweeps of 4 million variant-intervals or more (≈ 3 000 UDDS variants; a series hybrid's from
    0.5 million, ≈ 400) use the compiled battery solver when numba is installed (QSIM_KERNELS, see
    qsim --help); the last line says which ran. A series hybrid with the thermostat or power
    follower then runs its variants in array passes too; otherwise one variant at a time.

    \b
    Examples:
      qsim sweep compact_bev udds hwfet --set chassis.mass_kg=1300:1700:50 \\
          --set motor.peak_power_w=60000,80000,100000 -o mass_power.parquet
      qsim sweep compact_bev udds --set road_load.drag_coefficient='normal(0.28,0.01)' \\
          --set chassis.mass_kg='uniform(1400,1700)' --sample 1000 --seed 1 -o mc.parquet
      qsim sweep --sweep-file study.toml -o study.parquet --resume
      qsim sweep --summary mass_power.parquet
    """
    from qsim.sweeps.analysis import analyse
    from qsim.sweeps.spec import SweepError, SweepSpec, load_sweep_file, parse_set
    from qsim.sweeps.sweep import run_sweep

    if summary_path:
        if args or sets or output:
            raise SweepError("--summary reads a result dataset: give no vehicle, cycle, --set or -o with it")
        _print_analysis(analyse(summary_path, objective, top, maximize, only_cycle), fmt)
        return
    conf = load_sweep_file(sweep_file) if sweep_file else {"vehicle": None, "cycles": (), "mode": "grid",
                                                             "samples": None, "seed": 0, "sampler": "lhs",
                                                             "set": []}
    vehicle = args[0] if args else conf["vehicle"]
    cycles = tuple(c for a in args[1:] for c in a.split(",") if c) or tuple(conf["cycles"])
    if not vehicle:
        raise SweepError("no vehicle given", fix="qsim sweep VEHICLE CYCLE [CYCLE…] --set KEY=SPEC -o out.parquet")
    if not output:
        raise SweepError("no output given", fix="add -o results.parquet")
    params = {p.key: p for p in conf["set"]}
    for item in sets:
        p = parse_set(item)
        params[p.key] = p
    if sample is not None and combine == "zip":
        raise SweepError("--sample and --zip exclude each other", fix="choose one combination")
    mode = "sample" if sample is not None else combine or conf["mode"]
    samples = sample if sample is not None else conf["samples"] if mode == "sample" else None
    if sampler is not None and mode != "sample":
        raise SweepError("--design applies to --sample N", fix="add --sample N, or leave --design out")
    spec = SweepSpec(vehicle=vehicle, cycles=cycles, params=tuple(params.values()), mode=mode, samples=samples,
                     seed=seed if seed is not None else conf["seed"],
                     sampler=sampler or conf.get("sampler", "lhs"))
    from qsim.core.cycle import load_cycle

    duration = sum(load_cycle(c).duration_s for c in cycles) if cycles else 0.0
    bar, update = _progress(quiet, f"{vehicle} × {', '.join(cycles)}", duration)
    t0 = time.perf_counter()
    kw = {"resume": resume, "workers": workers, "scheduler": scheduler, "connect_timeout_s": connect_timeout,
          "build_each": build_each, "part_size": part_size, "storage_options": _storage_options(storage_opts)}
    try:
        rep = run_sweep(spec, output, progress=update, **kw)
    finally:
        if bar is not None:
            bar.stop()
    if not quiet:
        rows = rep.n_run * rep.n_cycles
        if rep.n_run == 0:
            click.echo(f"nothing to do: all {rep.n_variants} variants of {output} are done", err=True)
        else:
            solver = "compiled" if rep.battery_solver == "numba" else "array"
            click.echo(f"wrote {rows} rows ({rep.n_run} variants × {rep.n_cycles} "
                       f"cycle{'s' if rep.n_cycles != 1 else ''}, {rep.n_failed} failed) "
                       f"to {output} in {time.perf_counter() - t0:.1f} s "
                       f"({_rate(rep.vehicle_seconds_per_s)} vehicle-s/s; {rep.executor}; "
                       f"vehicles: {rep.mode}; battery solver: {solver})", err=True)
    if rep.n_failed:
        click.echo(f"Warning: {rep.n_failed} variant(s) failed; see the error column", err=True)


def _storage_options(items) -> dict:
    import json

    from qsim.sweeps.spec import SweepError

    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise SweepError(f"--storage-option needs KEY=VALUE (got {item!r})", fix="e.g. endpoint_url=http://host:9000")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


@click.command()
@click.argument("results", type=click.Path())
@_with(summary_options)
@_errors
def table(results, objective, top, maximize, only_cycle, fmt):
    """Print the best variants of a sweep's RESULTS and which parameter moves the objective most.

    The same as 'qsim sweep --summary RESULTS'.

    \b
    Examples:
      qsim table mass_power.parquet
      qsim table mass_power.parquet --objective loss_motor_j --cycle udds --top 5
    """
    from qsim.sweeps.analysis import analyse

    _print_analysis(analyse(results, objective, top, maximize, only_cycle), fmt)


# --------------------------------------------------------------------------------------------
# baseline / check


@click.command()
@click.argument("vehicles", nargs=-1, required=True)
@click.option("--cycles", default="udds,hwfet", show_default=True, help="Comma-separated cycles (names or paths).")
@click.option("--output", "-o", type=click.Path(dir_okay=False), required=True, help="Baseline file (.json).")
@_errors
def baseline(vehicles, cycles, output):
    """Record the energy totals of each VEHICLE on each cycle, for 'qsim check' in CI.

    \b
    Example:
      qsim baseline compact_bev vehicles/my_car.toml --cycles udds,hwfet,us06 -o baseline.json
    """
    from qsim.studies import baseline as bl

    names = [c.strip() for c in cycles.split(",") if c.strip()]
    doc = bl.record(list(vehicles), names, output)
    bl.write(doc, output)
    click.echo(f"recorded {len(doc['entries'])} runs ({len(vehicles)} vehicles × {len(names)} cycles) to {output}")


@click.command()
@click.argument("baseline_file", metavar="BASELINE", type=click.Path(dir_okay=False))
@click.option("--rtol", type=click.FloatRange(0), default=1e-3, show_default=True, help="Relative tolerance.")
@click.option("--atol", type=click.FloatRange(0), default=1e-6, show_default=True,
              help="Absolute tolerance, in each line's own SI unit (J, m, s, fraction).")
@format_option
@click.option("--junit", type=click.Path(dir_okay=False), help="Also write a JUnit XML report (for CI).")
@_errors
def check(baseline_file, rtol, atol, fmt, junit):
    """Re-run a BASELINE's vehicles and cycles and compare every total and loss line.

    Exits 0 when every line is within |current - baseline| <= atol + rtol·|baseline|; 4 when some
    moved or a run failed (with a table of what moved, per line); 1 when the check cannot run at
    all (not a baseline file, an invalid option).

    \b
    Examples:
      qsim check baseline.json
      qsim check baseline.json --rtol 1e-6 --format json --junit qsim-check.xml
    """
    from qsim.studies import baseline as bl

    report = bl.check(baseline_file, rtol=rtol, atol=atol)
    if junit:
        from qsim.io.output import atomic_write

        atomic_write(junit, lambda fh: fh.write(bl.junit_xml(report)), mode="w")
    if fmt == "json":
        click.echo(to_json(report.as_dict()))
    else:
        from rich.table import Table

        from qsim.reports.render import console as Console

        console = Console()
        bad = [e for e in report.entries if e.status != "ok"]
        if bad:
            t = Table(title=f"moved beyond rtol={rtol:g}, atol={atol:g}", title_justify="left")
            for c, j in (("vehicle", "left"), ("cycle", "left"), ("line", "left"), ("baseline", "right"),
                         ("current", "right"), ("Δ", "right"), ("Δ %", "right")):
                t.add_column(c, justify=j, no_wrap=j == "left", overflow="fold")
            for e in bad:
                if e.status == "error":
                    t.add_row(e.vehicle, e.cycle, "error", "", e.error or "", "", "")
                for m in e.moved:
                    cur = "missing" if m.current is None else f"{m.current:.7g}"
                    rel = m.rel_diff
                    t.add_row(e.vehicle, e.cycle, m.line, f"{m.baseline:.7g}", cur,
                              "" if m.current is None else f"{m.abs_diff:+.4g}",
                              "" if math.isnan(rel) else f"{rel * 100:+.3g}")
            console.print(t)
        for e in report.entries:
            for note in e.notes:
                console.print(f"note: {e.vehicle} × {e.cycle}: {note}", style="dim")
        n = len(report.entries)
        ok = n - len(bad)
        console.print(f"{ok} of {n} runs within tolerance (baseline {baseline_file}, "
                      f"recorded with qsim {report.baseline_qsim_version})")
    if not report.passed:
        sys.exit(bl.EXIT_MOVED)
