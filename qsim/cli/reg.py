"""CLI for the regulatory results: ``qsim range``, ``qsim label`` and the ``qsim run --phases`` report.

Thin: the work is in :mod:`qsim.studies.range_test`, :mod:`qsim.studies.label`, :mod:`qsim.studies.phases` and
:mod:`qsim.stages.charger`. Library errors (:class:`~qsim.core.errors.QsimError`) propagate to the group
(:class:`qsim.cli.app.QsimGroup`), which prints one ``Error: …`` line and exits 1.

Wiring: ``qsim/cli/app.py`` loads the two commands on first use (``LAZY_COMMANDS``), and for
``qsim run --phases`` calls: :func:`phase_report` (raises before anything is printed when the
cycle has no phases) and :func:`print_phase_report` (tables).
"""

from __future__ import annotations

from typing import Any

import click

from qsim.cli.common import format_option, to_json
from qsim.reports.figures import kwh as _kwh

_charger_option = click.option("--charger-efficiency", type=float, default=None, metavar="ETA",
                               help="Constant charger efficiency (0 < ETA <= 1) instead of the vehicle's "
                                    "[charger] (default without one: 0.90).")


def _console():
    from qsim.reports.render import console as Console

    return Console()


def _esc(text: str) -> str:
    """Escape rich markup in plain text (``[charger]`` would otherwise vanish as a tag)."""
    from rich.markup import escape

    return escape(str(text))


def _per_km(energy_j: float, distance_m: float) -> str:
    return f"{energy_j / 3.6 / distance_m:.1f}" if distance_m > 0 else "—"


def _kv_table(title: str, rows: list[tuple[str, str]]):
    from rich.table import Table

    t = Table(title=title, show_header=False, title_justify="left")
    t.add_column("quantity", style="bold")
    t.add_column("value", justify="right")
    for k, v in rows:
        t.add_row(_esc(k), _esc(v))
    return t


# --------------------------------------------------------------------------------------------
# qsim run --phases


def phase_report(result) -> list[dict[str, Any]]:
    """Per-phase totals and loss lines of a run (:func:`qsim.studies.phases.phase_summaries`).

    Raises :class:`~qsim.core.errors.CycleError` (one ``Error:`` line in the CLI) for a cycle without
    phases. In ``--format json`` the list goes under the key ``"phases"`` of the summary.
    """
    from qsim.studies.phases import phase_summaries

    return phase_summaries(result)


def print_phase_report(rows: list[dict[str, Any]], console=None, breakdown: bool = True) -> None:
    """Two tables: totals per phase, and (``breakdown``) every loss line per phase (kWh), with the cycle total."""
    from rich.table import Table

    from qsim.core.audit import GROUPS
    from qsim.reports.render import LABELS

    console = console or _console()
    names = [r["phase"] for r in rows]
    fuel = any(r["fuel_j"] > 0 for r in rows)
    battery = any(r["soc_change"] is not None for r in rows)
    t = Table(title="Per phase", title_justify="left")
    for h in ["phase", "duration s", "distance km"] + (["fuel L", "L/100 km", "g CO2/km"] if fuel else []) + (
            ["battery kWh", "Wh/km", "ΔSOC"] if battery else []) + ["regen kWh", "trace miss s"]:
        t.add_column(h, justify="left" if h == "phase" else "right")
    for r in rows:
        cells = [_esc(r["phase"]) + (f" (×{r['occurrences']})" if r["occurrences"] > 1 else ""),
                 f"{r['duration_s']:.0f}", f"{r['distance_m'] / 1000:.3f}"]
        if fuel:
            cells += [f"{r['fuel_l']:.3f}", f"{r['fuel_l_per_100km']:.2f}", f"{r['co2_g_per_km']:.0f}"]
        if battery:
            cells += [_kwh(r["battery_j"]), _per_km(r["battery_j"], r["distance_m"]), f"{r['soc_change']:+.4f}"]
        cells += [_kwh(r["regen_j"]), f"{r['trace_miss_s']:.0f}"]
        t.add_row(*cells)
    console.print(t)
    if not breakdown:
        return
    t2 = Table(title="Where the energy goes, per phase (kWh)", title_justify="left")
    t2.add_column("group / line")
    for n in names:
        t2.add_column(_esc(n), justify="right")
    t2.add_column("cycle", justify="right")
    present = [k for k in rows[0]["losses_j"]]
    for group, keys in GROUPS.items():
        ks = [k for k in keys if k in present]
        if not ks:
            continue
        vals = [r["loss_groups_j"][group] for r in rows]
        t2.add_row(f"[bold]{group}[/]", *[f"[bold]{_kwh(v)}[/]" for v in vals], f"[bold]{_kwh(sum(vals))}[/]")
        for k in ks:
            vals = [r["losses_j"][k] for r in rows]
            t2.add_row(f"  {LABELS.get(k, k)}", *[_kwh(v) for v in vals], _kwh(sum(vals)))
    for k in rows[0]["sources_j"]:
        vals = [r["sources_j"][k] for r in rows]
        t2.add_row(f"[italic]source: {k}[/]", *[_kwh(v) for v in vals], _kwh(sum(vals)))
    console.print(t2)


# --------------------------------------------------------------------------------------------
# qsim range


@click.command("range")
@click.argument("vehicle")
@click.option("--cycle", default="udds", show_default=True, metavar="CYCLE",
              help="Cycle repeated from full charge: udds, hwfet, wltc_class3b, mct (SAE J1634-like "
                   "multi-cycle test), us06+hwfet, or any cycle name or path.")
@click.option("--stop-on-miss", is_flag=True, help="End the test at the first trace miss (default: at the "
                                                   "battery's lower SOC limit, misses reported).")
@click.option("--max-laps", type=click.IntRange(min=1), default=1000, show_default=True,
              help="Give up after this many laps.")
@_charger_option
@click.option("--laps/--no-laps", "show_laps", default=True, show_default=True, help="Show the per-lap table.")
@format_option
def range_command(vehicle, cycle, stop_on_miss, max_laps, charger_efficiency, show_laps, fmt):
    """Range of an electric VEHICLE: repeat a cycle from full charge until the battery is empty.

    Each lap starts at the SOC the previous one ended with; the last lap is cut where the SOC
    reaches the battery's soc_min. Reports range, usable battery energy, consumption per lap,
    battery and wall (through the charger) energy per km, and the first lap with a trace miss.

    \b
    Examples:
      qsim range compact_bev
      qsim range bolt_ev_coastdown --cycle mct --format json
      qsim range compact_bev --cycle us06+hwfet --stop-on-miss
    """
    from qsim.studies.range_test import run_range

    res = run_range(vehicle, cycle, stop_on_miss=stop_on_miss, max_laps=max_laps,
                    charger_efficiency=charger_efficiency)
    s = res.summary()
    if fmt == "json":
        click.echo(to_json(s))
        return
    from rich.table import Table

    console = _console()
    end = ("the battery's lower SOC limit" if s["ended_by"] == "soc_limit"
           else f"the first trace miss ({s['first_miss_limit']})")
    miss = ("none" if s["first_miss_lap"] is None else
            f"lap {s['first_miss_lap']} at {s['first_miss_time_s']:.0f} s ({s['first_miss_limit']})")
    rc = s["recharge"]
    km = s["range_km"]
    rows = [
        ("range", f"{km:.1f} km ({s['range_mi']:.1f} mi)"),
        ("laps", (f"{s['laps']:.3f} laps of {s['cycle_distance_m'] / 1000:.3f} km; ended at {end}, "
                  f"lap {s['end_lap']}, t = {s['end_time_in_lap_s']:.0f} s")),
        ("SOC", f"{s['soc_start']:.4f} → {s['soc_end']:.4f} (limit {s['soc_min']:.4f})"),
        ("usable battery energy", (f"{_kwh(s['usable_energy_j'])} kWh drawn from the store "
                                   f"(table: {_kwh(s['usable_energy_nominal_j'])} kWh; at the terminals "
                                   f"{_kwh(s['battery_terminal_j'])} kWh)")),
        ("battery energy per km", f"{s['electric_wh_per_km']:.1f} Wh/km (electrochemical)"),
        ("wall energy per km", f"{s['wall_wh_per_km']:.1f} Wh/km ({_kwh(s['wall_energy_j'])} kWh AC to recharge)"),
        ("recharge", (f"{_kwh(rc['dc_energy_j'])} kWh DC in {rc['duration_s'] / 3600:.2f} h; battery losses "
                      f"{_kwh(rc['battery_internal_loss_j'] + rc['battery_coulombic_loss_j'])} kWh, charger "
                      f"{_kwh(rc['charger_loss_j'])} kWh")),
        ("charger", rc["charger"]),
        ("first trace miss", miss),
    ]
    console.print(_kv_table(f"qsim range — {s['vehicle']} on {s['cycle']}", rows))
    if show_laps:
        t = Table(title="Per lap", title_justify="left")
        for h in ("lap", "share", "distance km", "battery kWh", "Wh/km", "SOC start", "SOC end", "trace miss s"):
            t.add_column(h, justify="right")
        for lap in s["lap_results"]:
            t.add_row(str(lap["lap"]), f"{lap['fraction']:.3f}", f"{lap['distance_m'] / 1000:.3f}",
                      _kwh(lap["battery_j"]), _per_km(lap["battery_j"], lap["distance_m"]), f"{lap['soc_start']:.4f}",
                      f"{lap['soc_end']:.4f}", f"{lap['trace_miss_s']:.0f}")
        console.print(t)
    if s["phases"]:
        t = Table(title="Per phase, over the whole test", title_justify="left")
        for h in ("phase", "distance km", "battery kWh", "Wh/km"):
            t.add_column(h, justify="left" if h == "phase" else "right")
        for p in s["phases"]:
            t.add_row(_esc(p["phase"]), f"{p['distance_m'] / 1000:.3f}", _kwh(p["battery_j"]),
                      _per_km(p["battery_j"], p["distance_m"]))
        console.print(t)


# --------------------------------------------------------------------------------------------
# qsim label


@click.command("label")
@click.argument("vehicle")
@_charger_option
@format_option
def label_command(vehicle, charger_efficiency, fmt):
    """US city / highway / combined label figures and WLTP combined consumption of VEHICLE.

    From UDDS, HWFET and WLTC class 3b runs: mpg for fuel (unadjusted and EPA derived 5-cycle
    adjusted), MPGe, Wh/mi and kWh/100 mi of wall energy for electric vehicles (unadjusted and
    × 0.7); 55 % city / 45 % highway combined. Every figure names its method.

    \b
    Examples:
      qsim label midsize_conventional
      qsim label compact_bev --format json
    """
    from qsim.studies.label import label

    doc = label(vehicle, charger_efficiency=charger_efficiency)
    if fmt == "json":
        click.echo(to_json(doc))
        return
    from rich.table import Table

    console = _console()
    t = Table(title=f"qsim label — {doc['vehicle']} ({doc['powertrain']})", title_justify="left")
    t.add_column("figure")
    t.add_column("value", justify="right")
    t.add_column("unit")
    t.add_column("method")
    for f in doc["figures"]:
        t.add_row(_esc(f["label"]), f"{f['value']:,.4g}" if abs(f["value"]) < 1000 else f"{f['value']:,.0f}",
                  _esc(f["unit"]), _esc(f["method"]))
    console.print(t)
    if doc["charger"]:
        console.print(f"charger: {doc['charger']}", markup=False, highlight=False)
    for w in doc["warnings"]:
        click.echo(f"Warning: {w}", err=True)
