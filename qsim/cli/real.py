"""Real-world commands: ``qsim estimate``, ``qsim circuit`` and ``qsim perf``.

Plain click commands, attached to the ``qsim`` group in :mod:`qsim.cli.app`; library errors
(:class:`qsim.core.errors.QsimError`) become ``Error: …`` lines there.
"""

from __future__ import annotations

import click

from qsim.cli.common import format_option, progress_bar, to_json
from qsim.core.errors import OptionError
from qsim.powertrains import registry


def _fmt(x, spec: str, none: str = "—") -> str:
    return none if x is None else format(x, spec)


# ------------------------------------------------------------------------------------ estimate


@click.command()
@click.argument("vehicle")
@click.argument("trip")
@click.option("--wh-per-km", type=float, default=220.0, show_default=True,
              help="Label consumption for the label-based estimate, Wh/km.")
@click.option("--ambient-temp-c", type=float, default=None,
              help="Ambient temperature, °C, where the trip has no ambient_temp_c column (HVAC and regression).")
@click.option("--soc-init", type=float, default=None, help="Initial state of charge (fraction).")
@format_option
def estimate(vehicle, trip, wh_per_km, ambient_temp_c, soc_init, fmt):
    """Quick trip-energy estimators beside the simulation of VEHICLE over TRIP.

    Average operating point (mean tractive force × distance / mean chain efficiency), a label
    consumption × distance, and a regression of electric-car trip energy (Zhang et al.), each with
    its difference from the simulation; then propulsion vs each subsystem.

    \b
    Examples:
      qsim estimate compact_bev tsdc_trip_42648
      qsim estimate my_ev.toml ride.csv --ambient-temp-c -5 --wh-per-km 180 --format json
    """
    from qsim.studies.estimate import estimate as run_estimate

    out = run_estimate(vehicle, trip, wh_per_km=wh_per_km, ambient_temp_c=ambient_temp_c, soc_init=soc_init)
    if fmt == "json":
        click.echo(to_json(out))
        return
    from rich.table import Table

    from qsim.reports.render import console as Console

    km = out["distance_m"] / 1000.0
    what = "battery energy" if registry.get(out["powertrain"]).battery_only else "fuel energy"
    t = Table(title=f"qsim estimate — {out['vehicle']} on {out['trip']} ({km:.2f} km, {what})", title_justify="left")
    for col in ("method", "kWh", "Wh/km", "Δ kWh", "Δ %", "note"):
        t.add_column(col, justify="left" if col in ("method", "note") else "right")
    t.add_row("[bold]simulation[/]", f"{out['simulation_j'] / 3.6e6:.3f}", _fmt(out["simulation_wh_per_km"], ".1f"),
              "", "", "backward quasi-static run")
    for r in out["estimators"]:
        e = r["energy_j"]
        t.add_row(r["name"].replace("_", " "), _fmt(None if e is None else e / 3.6e6, ".3f"), _fmt(r["wh_per_km"], ".1f"),
                  _fmt(None if r["difference_j"] is None else r["difference_j"] / 3.6e6, "+.3f"),
                  _fmt(r["difference_pct"], "+.1f"), r["note"])
    b = out["breakdown"]
    t2 = Table(title=f"Propulsion vs subsystems ({b['basis']})", title_justify="left")
    for col in ("consumer", "kWh", "share %"):
        t2.add_column(col, justify="left" if col == "consumer" else "right")
    for r in b["lines"]:
        t2.add_row(r["name"].replace("_", " "), f"{r['energy_j'] / 3.6e6:.3f}", f"{100 * r['share']:.1f}")
    console = Console()
    console.print(t)
    console.print(t2)


# ------------------------------------------------------------------------------------ circuit


def _parse_strategies(specs: tuple[str, ...], motor_model: str):
    from qsim.studies.forward import KINDS, Strategy

    out = []
    for spec in specs:
        for part in spec.split(","):
            part = part.strip()
            if not part:
                continue
            if part == "all":
                out += [k for k in KINDS if k != "duty" or motor_model == "dc"]
                continue
            kind, _, value = part.partition("=")
            if kind not in KINDS:
                raise OptionError(f"unknown strategy {kind!r}", fix=f"use {', '.join(KINDS)} or all, optionally =VALUE")
            if value:
                try:
                    out.append(Strategy(kind, float(value)))
                except ValueError:
                    raise OptionError(f"strategy {part!r}: {value!r} is not a number",
                                      fix="write e.g. torque=12 (N·m), power=200 (W), speed=8 (m/s), duty=0.8") from None
            else:
                out.append(kind)
    if not out:
        raise OptionError("no strategy given", fix="give --strategy torque|power|speed|duty[=VALUE] or all")
    return out


@click.command()
@click.argument("vehicle")
@click.argument("route")
@click.option("--strategy", "-s", "strategies", multiple=True, default=("all",), show_default=True,
              help="KIND[=VALUE], repeatable or comma-separated: torque (N·m), power (W, battery), speed (m/s), "
                   "duty (0–1, DC machine), or all. Without a value the strategy is tuned to --target-lap-time.")
@click.option("--target-lap-time", type=float, default=None, help="Tune strategies to this mean lap time, s.")
@click.option("--laps", type=int, default=1, show_default=True, help="Laps of the circuit.")
@click.option("--initial-speed-kmh", type=float, default=0.0, show_default=True, help="Speed at the start (0: standing start).")
@click.option("--max-speed-kmh", type=float, default=None,
              help="The driver brakes to stay below this speed (torque, power and duty strategies), km/h.")
@click.option("--step-m", type=float, default=2.0, show_default=True, help="Largest integration step, m.")
@click.option("--output", "-o", type=click.Path(dir_okay=False), help="Write the speed profiles (CSV).")
@format_option
def circuit(vehicle, route, strategies, target_lap_time, laps, initial_speed_kmh, max_speed_kmh, step_m, output, fmt):
    """Drive VEHICLE round ROUTE with driving strategies (forward mode) and compare them.

    ROUTE is a route CSV (distance_m with elevation_m, grade or grade_pct; optional wind_mps,
    curvature_1pm) or a bundled circuit name. Energy per lap (Wh, Wh/km, km/kWh), lap times and speeds.

    \b
    Examples:
      qsim circuit lev_trike hilly_circuit --target-lap-time 300
      qsim circuit lev_trike hilly_circuit -s torque=16 -s speed=7.5 --laps 3
      qsim circuit lev_trike my_track.csv -s power,duty --target-lap-time 280 -o profiles.csv
    """
    from qsim.io.route import load_route
    from qsim.io.vehicle import load_vehicle
    from qsim.studies.forward import Strategy, run, tune

    veh = load_vehicle(vehicle)
    rt = load_route(route, laps)
    kw = {"initial_speed_mps": initial_speed_kmh / 3.6, "step_m": step_m,
          "max_speed_mps": None if max_speed_kmh is None else max_speed_kmh / 3.6}
    results = []
    specs = _parse_strategies(strategies, veh.motor.model if veh.motor is not None else "")
    for s in specs:
        if not isinstance(s, Strategy) and target_lap_time is None:
            raise OptionError(f"strategy {s} has no value and no --target-lap-time is given",
                              fix=f"write {s}=VALUE or give --target-lap-time SECONDS")
    with progress_bar(len(specs)) as step:  # tuning takes seconds per strategy
        for s in specs:
            if isinstance(s, Strategy):
                step(f"driving {s.kind}")
                results.append(run(veh, rt, s, **kw))
            else:
                step(f"tuning {s} to a {target_lap_time:g} s lap")
                results.append(tune(veh, rt, s, target_lap_time, **kw))
    rows = [r.summary(0) for r in results]
    if output:
        _write_profiles(output, results)
    if fmt == "json":
        click.echo(to_json(rows))
        return
    from rich.table import Table

    from qsim.reports.render import console as Console

    t = Table(title=f"qsim circuit — {veh.name} on {rt.name} ({rt.lap_length_m / 1000:.3f} km × {rt.laps} lap"
                    f"{'s' if rt.laps > 1 else ''}, {rt.climb_m():.1f} m climb per lap)", title_justify="left")
    t.add_column("quantity")
    for r in rows:
        t.add_column(r["strategy"], justify="right")

    def line(label, key, spec, scale=1.0):
        t.add_row(label, *[_fmt(None if r[key] is None else r[key] * scale, spec) for r in rows])

    t.add_row("value", *[f"{r['value']:.4g} {r['value_unit']}" for r in rows])
    line("mean lap time s", "mean_lap_time_s", ".1f")
    line("energy Wh", "energy_wh", ".2f")
    t.add_row("energy per lap Wh", *["—" if r["energy_wh_per_lap"] is None else
                                     ", ".join(f"{x:.2f}" for x in r["energy_wh_per_lap"]) for r in rows])
    line("Wh/km", "wh_per_km", ".2f")
    line("km/kWh", "km_per_kwh", ".1f")
    line("mean speed km/h", "mean_speed_mps", ".1f", 3.6)
    line("max speed km/h", "max_speed_mps", ".1f", 3.6)
    line("min speed km/h (after start)", "min_speed_mps", ".1f", 3.6)
    line("peak motor power W", "max_motor_power_w", ".0f")
    line("SOC at the end", "soc_end", ".4f")
    t.add_row("stalled at m", *[_fmt(r["stall_distance_m"], ".0f", "no") for r in rows])
    Console().print(t)
    if output:
        click.echo(f"speed profiles written to {output}")


def _write_profiles(path: str, results) -> None:
    import csv

    from qsim.io.output import atomic_write

    def write(fh):
        w = csv.writer(fh, lineterminator="\n")
        cols = list(results[0].profile(0).keys())
        w.writerow(["strategy", "value"] + cols)
        for r in results:
            prof = r.profile(0)
            for k in range(prof["distance_m"].size):
                w.writerow([r.kind, repr(float(r.value[0]))] + [repr(float(prof[c][k])) for c in cols])

    if not str(path).lower().endswith(".csv"):
        raise OptionError(f"unsupported output format: {path}", fix="give a .csv file name")
    atomic_write(path, write, mode="w")


# ------------------------------------------------------------------------------------ perf


@click.command()
@click.argument("vehicle")
@click.option("--grade-speed-kmh", type=float, default=30.0, show_default=True,
              help="Speed at which the maximum grade is reported, km/h.")
@click.option("--grade", type=float, default=0.06, show_default=True,
              help="Grade (rise over run) on which the top speed is reported.")
@format_option
def perf(vehicle, grade_speed_kmh, grade, fmt):
    """Acceleration, top speed and gradeability of VEHICLE.

    From the maximum tractive force envelope (best gear at every speed, adhesion-limited),
    integrated forward from rest.

    \b
    Examples:
      qsim perf compact_bev
      qsim perf midsize_conventional --grade 0.12 --format json
    """
    from qsim.studies.performance import performance

    if not grade_speed_kmh >= 0:
        raise OptionError(f"--grade-speed-kmh must be >= 0 (got {grade_speed_kmh})", fix="give a speed in km/h")
    if not -1.0 < grade < 1.0:
        raise OptionError(f"--grade must be a rise over run between -1 and 1 (got {grade})", fix="e.g. 0.06 for 6 %")
    s = performance(vehicle, grade_speed_mps=grade_speed_kmh / 3.6, grade=grade).summary(0)
    if fmt == "json":
        click.echo(to_json(s))
        return
    from rich.table import Table

    from qsim.reports.render import console as Console

    t = Table(title=f"qsim perf — {s['vehicle']}", title_justify="left", show_header=False)
    t.add_column("quantity", style="bold")
    t.add_column("value", justify="right")
    kmh = lambda x: None if x is None else 3.6 * x
    t.add_row("0–100 km/h", _fmt(s["t_0_100_kmh_s"], ".2f", "not reached") + (" s" if s["t_0_100_kmh_s"] else ""))
    t.add_row("0–60 mph", _fmt(s["t_0_60_mph_s"], ".2f", "not reached") + (" s" if s["t_0_60_mph_s"] else ""))
    t.add_row("quarter mile", f"{_fmt(s['quarter_mile_s'], '.2f')} s at {_fmt(kmh(s['quarter_mile_speed_mps']), '.1f')} km/h")
    t.add_row("top speed", f"{_fmt(kmh(s['top_speed_mps']), '.1f')} km/h")
    t.add_row(f"max grade at {grade_speed_kmh:g} km/h", f"{_fmt(None if s['max_grade'] is None else 100 * s['max_grade'], '.1f')} %")
    t.add_row(f"top speed on {100 * grade:g} % grade", f"{_fmt(kmh(s['speed_on_grade_mps']), '.1f')} km/h")
    if "launch_torque_multiplication" in s:  # an automatic: its converter at a full-load launch
        t.add_row("converter stall speed", f"{_fmt(s['stall_speed_radps'] * 30 / 3.141592653589793, '.0f')} rpm")
        t.add_row("converter torque multiplication at launch",
                  f"{_fmt(s['launch_torque_multiplication'], '.2f')} × ({_fmt(s['launch_engine_torque_nm'], '.0f')} → "
                  f"{_fmt(s['launch_turbine_torque_nm'], '.0f')} N·m)")
    Console().print(t)


# ------------------------------------------------------------------------------------ powernet


@click.command()
@click.argument("vehicle")
@click.argument("cycle")
@format_option
def powernet(vehicle, cycle, fmt):
    """Fuel effect of the LV power net of VEHICLE (a conventional car with [power_net]) over CYCLE.

    Runs both alternator set-point modes (regulated: follows the load; braking_charge: charges
    while braking, the LV battery feeds the loads otherwise) and the car with its electric loads
    off; compares fuel, also corrected to equal LV battery energy at the cycle's mean fuel cost of
    alternator electricity.

    \b
    Examples:
      qsim powernet midsize_conventional_powernet udds
      qsim powernet my_car.toml wltc_class3b --format json
    """
    from qsim.studies.power_net import fuel_effect

    out = fuel_effect(vehicle, cycle)
    if fmt == "json":
        click.echo(to_json(out))
        return
    from rich.table import Table

    from qsim.reports.render import console as Console

    km = out["distance_m"] / 1000.0
    t = Table(title=f"qsim powernet — {out['vehicle']} on {out['cycle']} ({km:.2f} km; loads off: "
                    f"{out['fuel_without_loads_j'] / 3.6e6:.3f} kWh fuel; alternator electricity costs "
                    f"{out['fuel_per_alternator_j']:.2f} J fuel per J)", title_justify="left")
    t.add_column("quantity")
    modes = list(out["modes"])
    for m in modes:
        t.add_column(m + (" (vehicle)" if m == out["default_mode"] else ""), justify="right")

    def line(label, key, scale=1 / 3.6e6, spec=".3f"):
        t.add_row(label, *[_fmt(None if out["modes"][m][key] is None else out["modes"][m][key] * scale, spec)
                           for m in modes])

    line("fuel kWh", "fuel_j")
    line("fuel for the electric loads kWh", "electric_fuel_j")
    line("Δ fuel vs regulated kWh", "fuel_difference_vs_regulated_j", spec="+.3f")
    line("fuel at equal LV energy kWh", "fuel_soc_corrected_j")
    line("Δ at equal LV energy kWh", "corrected_difference_vs_regulated_j", spec="+.3f")
    line("LV loads kWh", "loads_j")
    line("alternator electric kWh", "alternator_electric_j")
    line("alternator mechanical load on the engine kWh", "alternator_shaft_j")
    line("alternator loss kWh", "alternator_loss_j")
    line("alternator mean efficiency", "alternator_efficiency", scale=1.0)
    line("LV battery energy released kWh", "lv_battery_released_j", spec="+.4f")
    line("LV SOC at the end", "lv_soc_end", scale=1.0, spec=".4f")
    Console().print(t)
