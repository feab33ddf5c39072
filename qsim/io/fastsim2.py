"""FASTSim 2 vehicle database rows (``qsim import fastsim DB.csv --row NAME``).

A row of FASTSim 2's vehicle database CSV (one vehicle per row, ``Scenario name`` its name) is put
into the shape of a FASTSim 3 vehicle and imported like one (:mod:`qsim.io.fastsim`), with the
TOML's comments naming the row's columns. FASTSim 2's rules that a row leaves implicit:

* the mass: ``veh_override_kg`` where given, else FASTSim 2's sum ``cargo + glider +
  m·(transmission + engine + fuel store + motor + battery)`` with ``m = comp_mass_multiplier``,
  engine ``fc_max_kw/fc_kw_per_kg + fc_base_kg``, fuel store ``fs_kwh/fs_kwh_per_kg``, motor
  ``mc_pe_base_kg + mc_pe_kg_per_kw·mc_max_kw``, battery ``ess_base_kg + ess_kg_per_kwh·ess_max_kwh``
  (FASTSim 3.1.0's own conversion of the 2012 Ford Fusion row gives its 1644.27 kg so);
* the engine's efficiency over ``[0, .005, .015, .04, .06, .1, .14, .2, .4, .6, .8, 1]`` of its power:
  ``fc_eff_map`` where given, else the default of ``fc_eff_type`` (SI as in FASTSim 3's Fusion; Diesel);
* the motor's over ``mc_pwr_out_perc`` (default ``[0, .02, .04, .06, .08, .1, .2, .4, .6, .8, 1]``):
  ``mc_eff_map`` where given, else FASTSim's large-machine curve scaled to a 0.95 peak (what FASTSim
  3.1.0's Zoe carries; FASTSim 2 blends in a small-machine curve below 75 kW, which is not reproduced);
* the battery's one-way efficiency ``√ess_round_trip_eff``; a BEV starts at ``max_soc``; the fuel's
  energy 43.2 MJ/kg (FASTSim reports fuel as energy; 3.1.0 converts its rows so).

Cars and light trucks (four wheels, at most 4536 kg: 10 000 lb) of a conventional or battery-electric
powertrain are imported; motorcycles, Class 4–8 trucks and the hybrids are refused with one error.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from qsim.core.errors import VehicleError, read_text_file

FC_GRID = [0.0, 0.005, 0.015, 0.04, 0.06, 0.1, 0.14, 0.2, 0.4, 0.6, 0.8, 1.0]
FC_DEFAULTS = {"SI": [0.10, 0.12, 0.16, 0.22, 0.28, 0.33, 0.35, 0.36, 0.35, 0.34, 0.32, 0.30],
               "Diesel": [0.10, 0.14, 0.20, 0.26, 0.32, 0.39, 0.41, 0.42, 0.41, 0.38, 0.36, 0.34]}
MC_GRID = [0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
MC_LARGE = [0.83, 0.85, 0.87, 0.89, 0.90, 0.91, 0.93, 0.94, 0.94, 0.93, 0.92]
MC_PEAK = 0.95
FUEL_JPKG = 43.2e6
LIGHT_TRUCK_MAX_KG = 4536.0  # 10 000 lb
KINDS = {"1": "Conv", "2": "HEV", "3": "PHEV", "4": "BEV"}


def _fail(source: str, what: str, fix: str) -> VehicleError:
    return VehicleError(what, file=source, fix=fix)


def read_rows(path: str | Path) -> list[dict[str, str]]:
    text, _ = read_text_file(path, VehicleError, "FASTSim 2 vehicle database", "a CSV with a 'Scenario name' column")
    rows = list(csv.DictReader(io.StringIO(text)))
    if not rows or "Scenario name" not in rows[0] or "veh_pt_type" not in rows[0]:
        raise _fail(str(path), "not a FASTSim 2 vehicle database (no 'Scenario name' and 'veh_pt_type' columns)",
                    "give FASTSim 2's vehicle database CSV")
    return rows


def find_row(rows: list[dict[str, str]], name: str, source: str) -> dict[str, str]:
    for r in rows:
        if r["Scenario name"].strip() == name.strip():
            return r
    import difflib

    names = [r["Scenario name"].strip() for r in rows]
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.5)
    hint = f"did you mean {close[0]!r}?" if close else f"one of {len(names)} Scenario names, e.g. {names[0]!r}"
    raise _fail(source, f"no vehicle {name!r} in the database", hint)


def _num(row: dict[str, str], key: str, source: str, default: float | None = None) -> float:
    text = (row.get(key) or "").strip()
    if not text:
        if default is None:
            raise _fail(source, f"row {row['Scenario name']!r}: column {key} is empty", "give the value in the database")
        return default
    try:
        return float(text[:-1]) / 100.0 if text.endswith("%") else float(text)
    except ValueError:
        raise _fail(source, f"row {row['Scenario name']!r}: column {key} is {text!r}, not a number",
                    "give a plain number") from None


def _list(row: dict[str, str], key: str, source: str) -> list[float] | None:
    text = (row.get(key) or "").strip()
    if not text:
        return None
    try:
        return [float(v) for v in text.strip("[]").split(",") if v.strip()]
    except ValueError:
        raise _fail(source, f"row {row['Scenario name']!r}: column {key} is not a list of numbers",
                    "give [a, b, ...]") from None


def mass_kg(row: dict[str, str], source: str) -> float:
    """The simulated mass: the override, else FASTSim 2's component sum (module text)."""
    over = _num(row, "veh_override_kg", source, 0.0)
    if over > 0.0:
        return over
    m = _num(row, "comp_mass_multiplier", source, 1.4)
    fc_kw, mc_kw, kwh = (_num(row, k, source, 0.0) for k in ("fc_max_kw", "mc_max_kw", "ess_max_kwh"))
    fc = fc_kw / _num(row, "fc_kw_per_kg", source) + _num(row, "fc_base_kg", source, 0.0) if fc_kw > 0 else 0.0
    fs_kwh = _num(row, "fs_kwh", source, 0.0)
    fs = fs_kwh / _num(row, "fs_kwh_per_kg", source) if fs_kwh > 0 else 0.0
    mc = _num(row, "mc_pe_base_kg", source, 0.0) + _num(row, "mc_pe_kg_per_kw", source, 0.0) * mc_kw if mc_kw > 0 else 0.0
    ess = (_num(row, "ess_base_kg", source, 0.0) + _num(row, "ess_kg_per_kwh", source, 0.0) * kwh
           if kwh > 0 and _num(row, "ess_max_kw", source, 0.0) > 0 else 0.0)
    return (_num(row, "cargo_kg", source, 0.0) + _num(row, "glider_kg", source)
            + m * (_num(row, "trans_kg", source, 0.0) + fc + fs + mc + ess))


def _interp(values: list[float], grid: list[float]) -> dict[str, Any]:
    return {"data": {"grid": [grid], "values": values}, "strategy": "Linear", "extrapolate": "Error"}


def as_fastsim3(row: dict[str, str], source: str) -> tuple[dict[str, Any], dict[str, str]]:
    """The row in the shape of a FASTSim 3 vehicle, and the FASTSim 2 column (or rule) behind each field."""
    name = row["Scenario name"].strip()
    kind = KINDS.get(row["veh_pt_type"].strip(), row["veh_pt_type"].strip())
    wheels = _num(row, "num_wheels", source, 4.0)
    mass = mass_kg(row, source)
    if wheels != 4.0 or mass > LIGHT_TRUCK_MAX_KG:
        what = "a motorcycle" if wheels < 4 else "a heavy truck (Class 4-8)"
        raise _fail(source, f"row {name!r} is {what} ({wheels:g} wheels, {mass:.0f} kg): only cars and light trucks "
                    "are imported", "import a car or light truck (4 wheels, up to 4536 kg)")
    if (row.get("fc_eff_type") or "").strip() == "H2FC":
        kind = "FCEV"
    if kind not in ("Conv", "BEV"):
        return {"name": name, "pt_type": {kind: {}}, "chassis": {}}, {}
    chassis = {"drag_coef": _num(row, "drag_coef", source), "frontal_area_square_meters": _num(row, "frontal_area_m2", source),
               "wheel_rr_coef": _num(row, "wheel_rr_coef", source),
               "wheel_inertia_kilogram_square_meters": _num(row, "wheel_inertia_kg_m2", source), "num_wheels": wheels,
               "wheel_radius_meters": _num(row, "wheel_radius_m", source), "wheel_fric_coef": _num(row, "wheel_coef_of_fric", source),
               "drive_axle_weight_frac": _num(row, "drive_axle_weight_frac", source)}
    names = {"mass_kilograms": "veh_override_kg, else FASTSim 2's component mass sum",
             "chassis.drag_coef": "drag_coef", "chassis.frontal_area_square_meters": "frontal_area_m2",
             "chassis.wheel_rr_coef": "wheel_rr_coef", "chassis.wheel_radius_meters": "wheel_radius_m",
             "chassis.num_wheels x chassis.wheel_inertia_kilogram_square_meters": "num_wheels x wheel_inertia_kg_m2",
             "chassis.wheel_fric_coef": "wheel_coef_of_fric", "chassis.drive_axle_weight_frac": "drive_axle_weight_frac",
             "pwr_aux_base_watts": "aux_kw x 1000"}
    pt: dict[str, Any] = {"transmission": {"eff_interp": _num(row, "trans_eff", source)}}
    p = f"pt_type.{kind}"
    names[f"{p}.transmission.eff_interp"] = "trans_eff"
    if kind == "BEV":
        mc = _list(row, "mc_eff_map", source)
        grid = _list(row, "mc_pwr_out_perc", source) or MC_GRID
        if mc is None:
            mc = [v * MC_PEAK / max(MC_LARGE) for v in MC_LARGE]
            grid = MC_GRID
        pt["em"] = {"eff_interp_achieved": _interp(mc, grid), "pwr_out_max_watts": 1e3 * _num(row, "mc_max_kw", source)}
        rt = _num(row, "ess_round_trip_eff", source)
        pt["res"] = {"eff_interp": {"Constant": math.sqrt(rt)}, "energy_capacity_joules": 3.6e6 * _num(row, "ess_max_kwh", source),
                     "min_soc": _num(row, "min_soc", source), "max_soc": _num(row, "max_soc", source),
                     "pwr_out_max_watts": 1e3 * _num(row, "ess_max_kw", source)}
        names.update({f"{p}.em.eff_interp_achieved": "mc_eff_map over mc_pwr_out_perc (default: FASTSim's large-machine curve)",
                      f"{p}.em.pwr_out_max_watts": "mc_max_kw x 1000", f"{p}.res.eff_interp.Constant (one way)":
                      "sqrt(ess_round_trip_eff)", f"{p}.res.energy_capacity_joules": "ess_max_kwh x 3.6e6",
                      f"{p}.res.min_soc": "min_soc", f"{p}.res.max_soc": "max_soc",
                      f"{p}.res.pwr_out_max_watts": "ess_max_kw x 1000"})
    else:
        fc = _list(row, "fc_eff_map", source)
        typ = (row.get("fc_eff_type") or "SI").strip()
        if fc is None:
            if typ not in FC_DEFAULTS:
                raise _fail(source, f"row {name!r}: fc_eff_type {typ!r} has no default curve here", "give fc_eff_map")
            fc = FC_DEFAULTS[typ]
        if len(fc) != len(FC_GRID):
            raise _fail(source, f"row {name!r}: fc_eff_map has {len(fc)} values for {len(FC_GRID)} power fractions",
                        "give 12 efficiencies")
        pt["fc"] = {"eff_interp_from_pwr_out": _interp(fc, FC_GRID), "pwr_out_max_watts": 1e3 * _num(row, "fc_max_kw", source),
                    "pwr_idle_fuel_watts": 1e3 * _num(row, "idle_fc_kw", source, 0.0),
                    "pwr_ramp_lag_seconds": _num(row, "fc_sec_to_peak_pwr", source, 0.0)}
        pt["fs"] = {"specific_energy_joules_per_kilogram": FUEL_JPKG}
        pt["alt_eff"] = _num(row, "alt_eff", source, 1.0)
        pt["stop_start"] = (row.get("stop_start") or "").strip().upper() == "TRUE"
        names.update({f"{p}.fc.eff_interp_from_pwr_out": f"fc_eff_map (default: fc_eff_type {typ})",
                      f"{p}.fc.pwr_out_max_watts": "fc_max_kw x 1000", f"{p}.fc.pwr_idle_fuel_watts": "idle_fc_kw x 1000",
                      f"{p}.fc.pwr_ramp_lag_seconds": "fc_sec_to_peak_pwr",
                      f"{p}.fs.specific_energy_joules_per_kilogram": "43.2 MJ/kg (as FASTSim 3.1.0 converts)",
                      f"{p}.alt_eff": "alt_eff"})
    doc = {"name": name, "mass_kilograms": mass, "pwr_aux_base_watts": 1e3 * _num(row, "aux_kw", source, 0.0),
           "chassis": chassis, "pt_type": {kind: pt}}
    return doc, names
