"""Quick trip-energy estimators beside the simulation, and the propulsion-vs-subsystems breakdown.

Engineers check a simulated trip against cheaper estimates; ``qsim estimate`` prints each with its
difference from the simulation (the backward run of :func:`qsim.simulate`):

* **Average operating point** (Guzzella & Sciarretta, *Vehicle Propulsion Systems*, §2.3: the
  mean tractive force ``F̄_trac = (1/d)·∫_{F·v>0} F·v dt`` over the whole distance ``d``, so the
  traction energy at the wheels is ``F̄_trac·d``), divided by a mean chain efficiency ``η̄``: the
  chain is evaluated once, at the cycle's average traction operating point — the mean speed of the
  traction intervals ``v̄`` and the force ``E_trac/∫_{trac} v dt`` that gives the same traction
  energy — through final drive, gearbox (the best gear), machine and battery (electric) or engine
  (fuel map). The accessory and auxiliary loads are added at their mean power (through the
  battery, or the alternator and the engine). The classic method ignores recuperation; the second
  figure credits the braking energy ``E_brake = −∫_{F·v<0} F·v dt`` times the regeneration share
  and the chain efficiency at the average braking point (electric vehicles).
* **Label**: a given consumption ``w`` (Wh/km; default 220, a WLTP low-phase figure) times the
  distance.
* **Regression** of electric-car trip energy fitted on 11 052 trips of 50 cars (Zhang et al., as
  quoted in issue 6): ``E[kWh] = 0.626 + 0.002·E_soc0[kWh] − 0.030·T_amb[°C] + 0.169·d[km] −
  0.004·v̄[km/h]``, with ``E_soc0`` the battery energy at departure (``∫₀^SOC₀ OCV dQ``), ``T_amb``
  the trip's mean ambient temperature and ``v̄ = d/duration`` (stops included). It is a passenger-car
  fit and linear in temperature: it does not apply to light vehicles (its 0.626 kWh intercept alone
  is many km of a light three-wheeler's driving) or heavy ones; real consumption is U-shaped in
  temperature (least near 20–25 °C, more with the A/C in heat and much more in frost), so above
  ≈ 25 °C and below ≈ 0 °C the linear term is wrong in shape; its negative speed coefficient only
  holds within the urban/suburban speeds of its trips, not for motorway driving (aero grows with
  v²); for short hot trips it can even go negative. :func:`regression_notes` lists which of these
  apply.

The **breakdown** (:func:`subsystem_breakdown`) splits the energy a trip draws — the battery's
stored energy (electric) or the fuel energy (combustion) — into propulsion and each subsystem.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from qsim.battery.rint import rint
from qsim.core.cycle import Cycle, discretise, load_cycle
from qsim.core.errors import OptionError
from qsim.io.vehicle import Vehicle, load_vehicle
from qsim.powertrains import registry
from qsim.stages import auxiliaries as aux_stage
from qsim.stages.driveline import gear_stage
from qsim.stages.motor import loss_power

J_PER_KWH = 3.6e6
LABEL_WH_PER_KM = 220.0
ZHANG = {"intercept_kwh": 0.626, "e_soc0": 0.002, "t_amb_c": -0.030, "distance_km": 0.169, "v_avg_kmh": -0.004}


def zhang_regression_kwh(e_soc0_kwh: float, ambient_temp_c: float, distance_km: float, v_avg_kmh: float) -> float:
    """Trip energy in kWh from the passenger-EV regression (module docstring)."""
    z = ZHANG
    return (z["intercept_kwh"] + z["e_soc0"] * e_soc0_kwh + z["t_amb_c"] * ambient_temp_c
            + z["distance_km"] * distance_km + z["v_avg_kmh"] * v_avg_kmh)


def regression_notes(vehicle: Vehicle, ambient_temp_c: float, v_avg_kmh: float, estimate_kwh: float) -> list[str]:
    """Where the regression is outside what it was fitted for."""
    notes = []
    m = vehicle.test_mass_kg
    if m < 1000.0 or m > 2800.0:
        notes.append(f"test mass {m:.0f} kg is outside the passenger-car range the regression was fitted on")
    if ambient_temp_c > 25.0:
        notes.append(f"T_amb {ambient_temp_c:.0f} °C: above ≈ 25 °C consumption rises again (A/C); the linear "
                     "temperature term predicts it falling")
    if ambient_temp_c < 0.0:
        notes.append(f"T_amb {ambient_temp_c:.0f} °C: in frost consumption rises faster than the linear term")
    if v_avg_kmh > 80.0:
        notes.append(f"mean speed {v_avg_kmh:.0f} km/h: motorway driving, where the negative speed coefficient "
                     "does not hold")
    if estimate_kwh <= 0.0:
        notes.append("the regression gives a non-physical (≤ 0) trip energy")
    return notes


def _traction_point(result) -> dict[str, float]:
    """Mean traction and braking operating points of a run (wheel power sign)."""
    fl = result.flows
    iv = fl.intervals
    dt, v = iv.dt_s, iv.speed_mps
    p = fl.wheel.power_w
    trac, brake = p > 0, p < 0
    e_trac = float(np.sum(np.where(trac, p * dt, 0.0)))
    e_brake = float(-np.sum(np.where(brake, p * dt, 0.0)))
    dist = float(np.sum(v * dt))
    out = {"e_trac_j": e_trac, "e_brake_j": e_brake, "distance_m": dist, "duration_s": float(np.sum(dt)),
           "f_trac_mean_n": e_trac / dist if dist > 0 else 0.0}
    for name, mask, e in (("trac", trac, e_trac), ("brake", brake, e_brake)):
        t = float(np.sum(np.where(mask, dt, 0.0)))
        s = float(np.sum(np.where(mask, v * dt, 0.0)))
        out[f"v_{name}_mps"] = s / t if t > 0 else 0.0
        out[f"f_{name}_n"] = e / s if s > 0 else 0.0
    return out



def _gear_input_points(veh, wheel_torque_nm, wheel_speed_radps):
    """(speed, torque) at the gearbox input in each gear, for one wheel operating point."""
    fd = gear_stage(veh.final_drive, veh.final_drive_ratio, wheel_torque_nm, wheel_speed_radps)
    eff = veh.gearbox.efficiency
    for g, ratio in enumerate(veh.gear_ratios):
        gb_p = replace(veh.gearbox, efficiency=float(np.ravel(eff)[g])) if np.ndim(eff) else veh.gearbox
        gb = gear_stage(gb_p, ratio, fd.input_torque_nm, fd.input_speed_radps)
        yield float(gb.input_speed_radps), float(gb.input_torque_nm)

def _bev_chain_efficiency(veh: Vehicle, speed_mps: float, force_n: float, soc: float) -> tuple[float, float]:
    """Efficiencies at one operating point, best gear: (wheel ↔ bus, bus ↔ electrochemical).

    Traction (``force_n > 0``): wheel power / bus power and bus / electrochemical power. Braking
    (``force_n < 0``): the inverse ratios (energy recovered per energy braked)."""
    if speed_mps <= 0 or force_n == 0:
        return 1.0, 1.0
    r = veh.wheel.radius_m
    w_w, t_w = np.array(speed_mps / r), np.array(force_n * r)
    best = None
    for w, t in _gear_input_points(veh, t_w, w_w):
        if w > veh.motor.max_speed_radps:
            continue
        p_el = float(t * w + loss_power(veh.motor, w, t))
        if best is None or p_el < best:
            best = p_el
    if best is None:
        return np.nan, np.nan
    chem = float(rint(veh.battery, np.array([best]), np.array([1.0]), soc).chemical_power_w[0])
    wheel_p = force_n * speed_mps
    if force_n > 0:
        return wheel_p / best, best / chem
    return best / wheel_p, chem / best


def _aux_energy_j(veh: Vehicle, cycle: Cycle) -> float:
    """Electric energy of the accessories and auxiliary subsystems over the cycle (no chain needed;
    brake lamps lit while decelerating)."""
    iv = discretise(cycle)
    aux = aux_stage.evaluate(veh.auxiliaries, iv, iv.accel_mps2 < 0)
    p = veh.accessories.electrical_power_w + aux_stage.bus_power(aux)
    return float(np.sum(np.broadcast_to(p, iv.dt_s.shape) * iv.dt_s))


def average_operating_point(result) -> dict[str, float]:
    """The average-operating-point estimate of a run's energy (module docstring), J.

    Electric: battery electrochemical energy, with and without recuperation. Combustion: fuel energy
    (traction and loads at the engine efficiency of the average point, plus idle fuel at standstill).
    """
    veh, cyc = result.vehicle, result.prescribed
    op = _traction_point(result)
    aux_j = _aux_energy_j(veh, cyc)
    if registry.of(veh).battery_only:
        soc = float(np.asarray(result.flows.battery.soc_start))
        eta_d, eta_b = _bev_chain_efficiency(veh, op["v_trac_mps"], op["f_trac_n"], soc)
        e = (op["e_trac_j"] / eta_d + aux_j) / eta_b
        recovered, eta_r = 0.0, 0.0
        if op["e_brake_j"] > 0:
            rd, rb = _bev_chain_efficiency(veh, op["v_brake_mps"], -op["f_brake_n"], soc)
            eta_r = rd * rb if np.isfinite(rd) else 0.0
            recovered = op["e_brake_j"] * veh.brakes.regen_share * eta_r
        return {"energy_j": e, "energy_with_recuperation_j": e - recovered, "chain_efficiency": eta_d * eta_b,
                "regen_efficiency": eta_r, **op, "aux_j": aux_j}
    from qsim.stages.engine import fuel_rate

    e = veh.engine
    r = veh.wheel.radius_m
    w_w, t_w = np.array(op["v_trac_mps"] / r), np.array(op["f_trac_n"] * r)
    alt = veh.accessories.alternator_efficiency
    acc_shaft_w = veh.accessories.mechanical_power_w + aux_j / max(op["duration_s"], 1e-9) / alt
    best = None
    for w, t in _gear_input_points(veh, t_w, w_w):
        if not e.idle_speed_radps <= w <= e.max_speed_radps or t > float(e.max_torque(w)) * e.torque_scale:
            continue
        t_e = t + acc_shaft_w / w
        fuel_w = float(fuel_rate(e, np.array(w), np.array(t_e))) * 1e-3 * e.lhv_jpkg
        eta = t_e * w / fuel_w if fuel_w > 0 else np.nan
        if best is None or eta > best:
            best, eta_dl = eta, float(t_w * w_w / (t * w))
    if best is None:
        raise OptionError("no gear reaches the average operating point", fix="check the vehicle and cycle")
    iv = result.flows.intervals
    t_stand = float(np.sum(np.where(iv.speed_mps <= 0, iv.dt_s, 0.0)))
    t_moving = op["duration_s"] - t_stand
    idle_w = 0.0 if e.stop_at_standstill else float(
        e.idle_fuel_rate_gps if e.idle_fuel_rate_gps is not None
        else fuel_rate(e, np.array(e.idle_speed_radps), np.array(acc_shaft_w / e.idle_speed_radps))) * 1e-3 * e.lhv_jpkg
    energy = (op["e_trac_j"] / eta_dl + acc_shaft_w * t_moving) / best + idle_w * t_stand
    return {"energy_j": energy, "energy_with_recuperation_j": energy, "chain_efficiency": best * eta_dl,
            "regen_efficiency": 0.0, **op, "aux_j": aux_j}


def subsystem_breakdown(result) -> dict[str, Any]:
    """Propulsion vs each subsystem for a run.

    Electric: the battery's stored-energy release split into propulsion (the machine's net
    electric energy, regeneration credited), each load at the bus (``accessories``, ``hvac``,
    ``lighting``, ``steering``, ``other_loads``) and the battery's own losses; the parts add up to
    the stored energy. Combustion: each load's electric energy, the shaft energy the alternator takes
    for it (``/η_alt``) and its fuel share at the trip's mean engine efficiency (fuel ÷ engine
    work); propulsion is the fuel not attributed to the loads.
    """
    fl, iv = result.flows, result.flows.intervals
    dt = iv.dt_s
    e = result.audit.energy_j
    loads = [k for k in ("accessories", *aux_stage.LINES) if k in e]
    rows = []
    if fl.battery is not None and fl.motor is not None:
        total = float(np.sum(fl.battery.stored_power_w * dt))
        rows.append({"name": "propulsion", "energy_j": float(np.sum(fl.motor.elec_power_w * dt))})
        rows += [{"name": k, "energy_j": float(e[k])} for k in loads]
        rows.append({"name": "battery_losses", "energy_j": float(e.get("battery_internal", 0.0)
                                                                 + e.get("battery_coulombic", 0.0)
                                                                 + e.get("battery_polarisation", 0.0))})
        basis = "battery_stored"
    else:
        total = float(e.get("fuel", 0.0))
        work = float(np.sum(np.maximum(fl.engine.torque_nm * fl.engine.speed_radps, 0.0) * dt))
        eta = work / total if total > 0 else 0.0
        alt = result.vehicle.accessories.alternator_efficiency
        load_rows = []
        for k in loads:
            el = float(e[k])
            shaft = el / alt if k != "accessories" else float(np.sum(fl.accessories.shaft_power_w * dt))
            load_rows.append({"name": k, "energy_j": shaft / eta if eta > 0 else 0.0, "electric_j": el,
                              "shaft_j": shaft})
        rows.append({"name": "propulsion", "energy_j": total - sum(r["energy_j"] for r in load_rows)})
        rows += load_rows
        basis = "fuel"
    for r in rows:
        r["share"] = r["energy_j"] / total if total else 0.0
    return {"vehicle": result.vehicle.name, "cycle": result.prescribed.name, "basis": basis, "total_j": total,
            "lines": rows}


def estimate(vehicle: Vehicle | str, trip: Cycle | str, *, wh_per_km: float = LABEL_WH_PER_KM,
             ambient_temp_c: float | None = None, soc_init: float | None = None) -> dict[str, Any]:
    """The simulation and the quick estimators side by side (module docstring), with differences."""
    from qsim.core.simulation import simulate

    veh = load_vehicle(vehicle)
    if ambient_temp_c is not None and veh.auxiliaries is not None and veh.auxiliaries.hvac is not None:
        veh = load_vehicle(veh, {"auxiliaries.hvac.ambient_temp_c": float(ambient_temp_c)})
    cyc = load_cycle(trip)
    if not wh_per_km > 0:
        raise OptionError(f"label consumption must be > 0 Wh/km (got {wh_per_km})", fix="give e.g. --wh-per-km 220")
    res = simulate(veh, cyc, soc_init=soc_init)
    s = res.summary()
    km = s["distance_m"] / 1000.0
    hours = s["duration_s"] / 3600.0
    electric = registry.of(veh).battery_only
    sim_j = s["battery_j"] if electric else s["fuel_j"]
    rows = []

    def add(name: str, energy_j: float | None, note: str = ""):
        diff = None if energy_j is None else energy_j - sim_j
        rows.append({"name": name, "energy_j": energy_j, "wh_per_km": None if energy_j is None or km == 0
                     else energy_j / 3600.0 / km, "difference_j": diff,
                     "difference_pct": None if diff is None or sim_j == 0 else 100.0 * diff / sim_j, "note": note})

    aop = average_operating_point(res)
    add("average_operating_point", aop["energy_j"],
        f"mean traction force {aop['f_trac_mean_n']:.0f} N over {km:.2f} km, chain efficiency "
        f"{aop['chain_efficiency']:.3f} at {aop['v_trac_mps'] * 3.6:.0f} km/h; no recuperation")
    if electric:
        add("average_operating_point_recuperation", aop["energy_with_recuperation_j"],
            f"recovers {aop['e_brake_j'] / 3600:.1f} Wh of braking × share {veh.brakes.regen_share:g} × "
            f"{aop['regen_efficiency']:.3f}")
        add("label", wh_per_km * km * 3600.0, f"{wh_per_km:g} Wh/km × {km:.2f} km")
        t_amb = _mean_ambient(veh, cyc, ambient_temp_c)
        e_soc0 = veh.battery.stored_energy_j(0.0, s["soc_start"]) / J_PER_KWH
        v_avg = km / hours if hours > 0 else 0.0
        z = zhang_regression_kwh(e_soc0, t_amb, km, v_avg)
        notes = regression_notes(veh, t_amb, v_avg, z)
        add("regression_zhang", z * J_PER_KWH,
            f"E_soc0 {e_soc0:.1f} kWh, T_amb {t_amb:.1f} °C, d {km:.2f} km, v_avg {v_avg:.1f} km/h"
            + ("; " + "; ".join(notes) if notes else ""))
    else:
        add("label", None, "a label in Wh/km applies to electric vehicles")
        add("regression_zhang", None, "fitted on electric cars only")
    return {"vehicle": veh.name, "trip": cyc.name, "powertrain": veh.powertrain, "distance_m": s["distance_m"],
            "duration_s": s["duration_s"], "simulation_j": sim_j,
            "simulation_basis": "battery_j" if electric else "fuel_j",
            "simulation_wh_per_km": sim_j / 3600.0 / km if km else None, "estimators": rows,
            "breakdown": subsystem_breakdown(res)}


def _mean_ambient(veh: Vehicle, cyc: Cycle, given: float | None) -> float:
    """Mean ambient temperature of the trip: the cycle's ambient_temp_c column (time-weighted), else
    the given value, else the vehicle's hvac default, else 20 °C."""
    col = cyc.extra.get("ambient_temp_c")
    if col is not None:
        dt = np.diff(cyc.time_s)
        return float(np.sum(0.5 * (col[1:] + col[:-1]) * dt) / np.sum(dt))
    if given is not None:
        return float(given)
    if veh.auxiliaries is not None and veh.auxiliaries.hvac is not None:
        return float(veh.auxiliaries.hvac.ambient_temp_c)
    return 20.0
