"""Peer-tool benchmark adapter for NREL FASTSim 3 (``pip install fastsim``, 3.1.x).

Importing this module never imports FASTSim; every function that needs it
imports it lazily, so ``import benchmarks.peer_fastsim`` works on a machine
without FASTSim (``available()`` then returns False).

What it provides
----------------
- ``available()``                      -> bool
- ``run_once(vehicle, time_s, speed_mps, ...)`` -> dict of SI results (J, m, W, kg)
- ``time_runs(vehicle, time_s, speed_mps, repeats=20, ...)`` -> timing dict
- ``sweep_throughput(vehicle="zoe", n_variants=..., processes=1|2, ...)``
  -> vehicle-seconds simulated per wall-clock second
- ``vehicle_parameters(vehicle)``      -> the FASTSim parameters that matter for
  building an equivalent qsim vehicle
- a CLI (``python -m benchmarks.peer_fastsim --cycle PATH ...``), see ``main``.

Vehicles are FASTSim's bundled resources: "zoe" (2022 Renault Zoe ZE50 R135,
BEV), "fusion" (2012 Ford Fusion, conventional), "prius" (2016 Toyota Prius
Two, parallel/power-split HEV modelled by FASTSim as an HEV).

FASTSim 3.1.0 behaviours worth knowing (verified against the simulation
history; see benchmarks/fastsim_vehicle_notes.md):
- ``SimDrive`` objects are single-use: a second ``run()`` raises
  ("self.cyc.time.len() > i"), so a fresh ``SimDrive`` is built per run.
  ``SimDrive(veh, cyc)`` clones the Rust vehicle and cycle (~0.05 ms).
- ``SimDrive.run()`` for a BEV first sets SOC to ``max_soc``; for an HEV it
  starts at mid SOC and re-runs the whole cycle until SOC balance (so an HEV
  ``run()`` is several cycle simulations).
- Aerodynamic drag uses ``Air::get_density(None, None)`` = 1.1728 kg/m^3
  (22 C, 180 m), even though the reported ``air_density`` state is 1.2.
  Rolling resistance uses g = 9.8 m/s^2. Speeds are step averages.
- Motor efficiency in regen is the zero-load table value (0.84 for the Zoe):
  the lookup fraction is clamped with ``max(0)`` for negative power.
- ``energy_brake_joules`` reported by the vehicle state is not the friction
  brake energy (it is minus the positive tractive energy); we compute
  braking quantities from the histories instead.
- Cumulative ``energy_*`` states are signed (net) integrals, sum(P_i * dt_i).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

#: qsim-facing vehicle names -> FASTSim bundled resource file names
VEHICLE_RESOURCES: dict[str, str] = {
    "zoe": "2022_Renault_Zoe_ZE50_R135.yaml",
    "fusion": "2012_Ford_Fusion.yaml",
    "prius": "2016_TOYOTA_Prius_Two.yaml",
}

#: FASTSim trace-miss handling options (``SimParams.trace_miss_opts``)
TRACE_MISS_OPTIONS = {"error": "Error", "allow": "Allow", "allow_checked": "AllowChecked",
                      "correct": "Correct"}


# --------------------------------------------------------------------------
# availability / loading helpers
# --------------------------------------------------------------------------

def available() -> bool:
    """True when FASTSim 3 can be imported and exposes the API used here."""
    try:
        import fastsim
    except Exception:  # noqa: BLE001 - a FASTSim that fails to import in any way counts as absent
        return False
    return all(hasattr(fastsim, n) for n in ("Vehicle", "Cycle", "SimDrive", "SimParams"))


def fastsim_version() -> str | None:
    """Installed FASTSim version string, or None."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("fastsim")
    except PackageNotFoundError:
        return None


def _fsim():
    import fastsim
    return fastsim


def _resource_name(vehicle: str) -> str:
    key = vehicle.lower()
    if key not in VEHICLE_RESOURCES:
        raise ValueError(f"unknown vehicle {vehicle!r}; expected one of {sorted(VEHICLE_RESOURCES)}")
    return VEHICLE_RESOURCES[key]


def vehicle_dict(vehicle: str) -> dict:
    """FASTSim's bundled vehicle as a plain Python dict (SI, FASTSim key names)."""
    fsim = _fsim()
    return fsim.Vehicle.from_resource(_resource_name(vehicle)).to_dict()


def _pt_key(vd: dict) -> str:
    """'BEV', 'Conv' or 'HEV' -- the single key of ``pt_type``."""
    return next(iter(vd["pt_type"]))


def load_vehicle(vehicle: str, *, save_history: bool = True,
                 mass_kg: float | None = None,
                 motor_power_w: float | None = None,
                 engine_power_w: float | None = None):
    """Build a ``fastsim.Vehicle`` from the bundled resource, optionally modified.

    - ``save_history``: FASTSim's ``save_interval`` 1 (bundled default; per-step
      history kept) or None (no history; end-state cumulative energies only).
    - ``mass_kg``: total simulated mass (FASTSim's top-level ``mass``; the
      bundled files set it explicitly, so glider/cargo fields are not added).
    - ``motor_power_w``: electric machine ``pwr_out_max`` (BEV/HEV).
    - ``engine_power_w``: fuel converter ``pwr_out_max`` (Conv/HEV); the
      initial (ramp-start) power ``pwr_out_max_init`` is scaled in proportion.
    """
    fsim = _fsim()
    if mass_kg is None and motor_power_w is None and engine_power_w is None:
        veh = fsim.Vehicle.from_resource(_resource_name(vehicle))
    else:
        vd = vehicle_dict(vehicle)
        _apply_variant(vd, mass_kg=mass_kg, motor_power_w=motor_power_w,
                       engine_power_w=engine_power_w)
        veh = fsim.Vehicle.from_dict(vd)
    veh.set_save_interval(1 if save_history else None)
    return veh


def _apply_variant(vd: dict, *, mass_kg=None, motor_power_w=None, engine_power_w=None) -> None:
    pt = vd["pt_type"][_pt_key(vd)]
    if mass_kg is not None:
        vd["mass_kilograms"] = float(mass_kg)
    if motor_power_w is not None:
        if "em" not in pt:
            raise ValueError("vehicle has no electric machine")
        pt["em"]["pwr_out_max_watts"] = float(motor_power_w)
    if engine_power_w is not None:
        if "fc" not in pt:
            raise ValueError("vehicle has no fuel converter")
        fc = pt["fc"]
        scale = float(engine_power_w) / fc["pwr_out_max_watts"]
        fc["pwr_out_max_watts"] = float(engine_power_w)
        if fc.get("pwr_out_max_init_watts") is not None:
            fc["pwr_out_max_init_watts"] *= scale


def make_cycle(time_s: Sequence[float], speed_mps: Sequence[float], grade: Sequence[float] | None = None):
    """``fastsim.Cycle`` from arrays: flat road (grade 0) unless ``grade`` (rise/run per
    sample; FASTSim applies each sample's grade to the step ending there), FASTSim's default
    ambient/elevation.  FASTSim derives ``dist_meters`` itself."""
    fsim = _fsim()
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    if t.shape != v.shape or t.ndim != 1 or t.size < 2:
        raise ValueError("time_s and speed_mps must be 1-D arrays of equal length >= 2")
    d: dict[str, Any] = {"time_seconds": t.tolist(), "speed_meters_per_second": v.tolist()}
    if grade is not None:
        d["grade"] = np.asarray(grade, dtype=float).tolist()
    return fsim.Cycle.from_dict(d)


def make_sim_params(trace_miss: str = "error"):
    """``fastsim.SimParams`` with the given trace-miss handling
    ('error' = FASTSim default, 'allow', 'allow_checked', 'correct')."""
    fsim = _fsim()
    sp = fsim.SimParams.default().to_dict()
    sp["trace_miss_opts"] = TRACE_MISS_OPTIONS[trace_miss.lower()]
    return fsim.SimParams.from_dict(sp)


def load_cycle_csv(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``time_s,speed_mps`` CSV (one header line)."""
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return a[:, 0].copy(), a[:, 1].copy()


def load_grade_csv(path: str) -> np.ndarray | None:
    """The ``grade`` column of a cycle CSV (rise/run), or None where it has none."""
    with open(path, encoding="utf-8") as f:
        header = [h.strip() for h in f.readline().split(",")]
    if "grade" not in header:
        return None
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return a[:, header.index("grade")].copy()


# --------------------------------------------------------------------------
# results extraction
# --------------------------------------------------------------------------

def _pos(x: np.ndarray, dt: np.ndarray) -> float:
    return float(np.sum(np.where(x > 0, x, 0.0) * dt))


def _neg(x: np.ndarray, dt: np.ndarray) -> float:
    """Magnitude (>= 0) of the negative part's integral."""
    return float(-np.sum(np.where(x < 0, x, 0.0) * dt))


def _h(comp: dict) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in comp.get("history", {}).items()}


def _extract(sd_dict: dict, time_s: np.ndarray, speed_mps: np.ndarray) -> dict[str, Any]:
    """Turn ``SimDrive.to_dict()`` into a flat dict of SI results."""
    veh = sd_dict["veh"]
    vs = veh["state"]
    ptk = _pt_key(veh)
    pt = veh["pt_type"][ptk]
    out: dict[str, Any] = {
        "fastsim_version": fastsim_version(),
        "powertrain": ptk,
        "vehicle_name": veh.get("name"),
        "n_points": len(time_s),
        "duration_s": float(time_s[-1] - time_s[0]),
        "mass_kg": float(vs["mass_kilograms"]),
        "distance_m": float(vs["dist_meters"]),
        # trapezoidal distance of the prescribed trace, for comparison
        "cycle_distance_m": float(np.sum(np.diff(time_s) * 0.5 * (speed_mps[1:] + speed_mps[:-1]))),
        "trace_met": bool(vs["cyc_met_overall"]),
        # signed (net) cumulative road-load energies, sum(P_i * dt_i)
        "energy_tractive_net_J": float(vs["energy_tractive_joules"]),
        "energy_drag_J": float(vs["energy_drag_joules"]),
        "energy_rolling_J": float(vs["energy_rr_joules"]),
        "energy_ascent_net_J": float(vs["energy_ascent_joules"]),
        "energy_accel_net_J": float(vs["energy_accel_joules"]),
        "energy_wheel_inertia_net_J": float(vs["energy_whl_inertia_joules"]),
        "energy_aux_J": float(vs["energy_aux_joules"]),
    }
    h = _h(veh)
    have_hist = bool(h) and len(h.get("time_seconds", [])) == len(time_s)
    if have_hist:
        t = h["time_seconds"]
        dt = np.diff(t, prepend=t[0])
        v_ach = h["speed_ach_meters_per_second"]
        short = np.asarray(speed_mps, dtype=float) - v_ach
        pt_w = h["pwr_tractive_watts"]
        out.update({
            "trace_max_speed_shortfall_mps": float(np.max(short)),
            "trace_steps_missed": int(np.sum(~h["cyc_met"].astype(bool))),
            "distance_shortfall_m": out["cycle_distance_m"] - out["distance_m"],
            "energy_tractive_positive_J": _pos(pt_w, dt),
            "energy_tractive_negative_J": _neg(pt_w, dt),  # braking demand at wheels, >= 0
            "energy_accel_positive_J": _pos(h["pwr_accel_watts"], dt),
            "energy_wheel_inertia_positive_J": _pos(h["pwr_whl_inertia_watts"], dt),
            "power_tractive_max_W": float(pt_w.max()),
            "power_tractive_min_W": float(pt_w.min()),
        })
        if ptk == "Conv":
            # no regen: all negative tractive power is dissipated by friction brakes
            out["energy_friction_brake_J"] = out["energy_tractive_negative_J"]

    trans = pt.get("transmission")
    if trans is not None:
        ts = trans["state"]
        out["transmission_energy_in_net_J"] = float(ts["energy_in_joules"])
        out["transmission_energy_out_net_J"] = float(ts["energy_out_joules"])
        out["transmission_loss_J"] = float(ts["energy_loss_joules"])

    if "res" in pt:
        rs = pt["res"]["state"]
        cap = float(pt["res"]["energy_capacity_joules"])
        out.update({
            # chemical = terminal / eff when discharging, terminal * eff when charging
            "battery_chemical_J": float(rs["energy_out_chemical_joules"]),
            "battery_terminal_J": float(rs["energy_out_electrical_joules"]),
            "battery_terminal_prop_J": float(rs["energy_out_prop_joules"]),
            "battery_terminal_aux_J": float(rs["energy_aux_joules"]),
            "battery_loss_J": float(rs["energy_loss_joules"]),
            "battery_capacity_J": cap,
            "soc_final": float(rs["soc"]),
        })
        rh = _h(pt["res"])
        if have_hist and rh and len(rh["soc"]) == len(time_s):
            dt = np.diff(h["time_seconds"], prepend=h["time_seconds"][0])
            pel = rh["pwr_out_electrical_watts"]
            pch = rh["pwr_out_chemical_watts"]
            out.update({
                "soc_initial": float(rh["soc"][0]),
                "battery_terminal_discharge_J": _pos(pel, dt),
                "battery_terminal_charge_J": _neg(pel, dt),
                "battery_chemical_discharge_J": _pos(pch, dt),
                "battery_chemical_charge_J": _neg(pch, dt),
                "battery_terminal_power_max_W": float(pel.max()),
                "battery_terminal_power_min_W": float(pel.min()),
            })
    if "em" in pt:
        es = pt["em"]["state"]
        out.update({
            "motor_elec_in_net_J": float(es["energy_elec_prop_in_joules"]),
            "motor_mech_out_net_J": float(es["energy_mech_prop_out_joules"]),
            "motor_loss_J": float(es["energy_loss_joules"]),
            # regen demand beyond the motor's regen limit, dissipated ("dynamic brake")
            "motor_dyn_brake_mech_J": float(es["energy_mech_dyn_brake_joules"]),
        })
        eh = _h(pt["em"])
        if have_hist and eh:
            dt = np.diff(h["time_seconds"], prepend=h["time_seconds"][0])
            pm = eh["pwr_mech_prop_out_watts"]
            pe = eh["pwr_elec_prop_in_watts"]
            out.update({
                "motor_mech_out_positive_J": _pos(pm, dt),
                "motor_mech_regen_J": _neg(pm, dt),     # mech energy absorbed at motor shaft
                "motor_elec_in_positive_J": _pos(pe, dt),
                "motor_elec_regen_J": _neg(pe, dt),     # electrical energy returned by motor
            })
            if ptk == "BEV" and trans is not None:
                th = _h(trans)
                # negative tractive power the driveline did not pass to the motor
                # (regen-limit overflow) + motor dynamic braking = friction/dissipative braking
                out["energy_friction_brake_J"] = (out["energy_tractive_negative_J"]
                                                  - _neg(th["pwr_out_watts"], dt)
                                                  + out["motor_dyn_brake_mech_J"])
    if "fc" in pt:
        fc = pt["fc"]["state"]
        out.update({
            "fuel_J": float(fc["energy_fuel_joules"]),
            "engine_out_prop_J": float(fc["energy_prop_joules"]),
            "engine_out_aux_J": float(fc["energy_aux_joules"]),
            # FASTSim's engine loss = fuel - propulsion shaft energy (it includes
            # the aux shaft energy); thermal loss below excludes it
            "engine_loss_J": float(fc["energy_loss_joules"]),
            "engine_thermal_loss_J": float(fc["energy_fuel_joules"] - fc["energy_prop_joules"]
                                           - fc["energy_aux_joules"]),
        })
        lhv = (pt.get("fs") or {}).get("specific_energy_joules_per_kilogram")
        lhv = float(lhv) if lhv is not None else 43.2e6  # FASTSim's FUEL_LHV_MJ_PER_KG default
        out["fuel_lhv_J_per_kg"] = lhv
        out["fuel_kg"] = out["fuel_J"] / lhv
        fh = _h(pt["fc"])
        if have_hist and fh:
            out["engine_time_on_s"] = float(np.sum(
                np.diff(h["time_seconds"], prepend=h["time_seconds"][0])
                * (fh["pwr_fuel_watts"] > 0)))
    if ptk == "HEV":
        out["soc_balance_iterations"] = int(pt.get("soc_bal_iters", 0) or 0)
    return out


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------

def run_once(vehicle: str, time_s: np.ndarray, speed_mps: np.ndarray, *,
             trace_miss: str = "error", save_history: bool = True,
             mass_kg: float | None = None, motor_power_w: float | None = None,
             engine_power_w: float | None = None, grade: np.ndarray | None = None) -> dict[str, Any]:
    """Run one FASTSim ``SimDrive.run()`` of a bundled vehicle on the given trace.

    Returns SI results (J, m, W, kg). Key fields: ``distance_m``; BEV/HEV:
    ``battery_chemical_J`` (electrochemical, FASTSim ``energy_out_chemical``),
    ``battery_terminal_J`` (``energy_out_electrical``, incl. aux); Conv/HEV:
    ``fuel_J``; loss breakdown (drag, rolling, transmission, motor, battery,
    engine, friction brake); trace-miss info (``trace_met``,
    ``trace_max_speed_shortfall_mps``, ``distance_shortfall_m``).
    ``trace_miss='error'`` (FASTSim default) raises on a trace miss; use
    'allow' to get the achieved-speed result instead.
    Positive/negative splits need ``save_history=True`` (the default).
    """
    fsim = _fsim()
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    veh = load_vehicle(vehicle, save_history=save_history, mass_kg=mass_kg,
                       motor_power_w=motor_power_w, engine_power_w=engine_power_w)
    sd = fsim.SimDrive(veh, make_cycle(t, v, grade), make_sim_params(trace_miss))
    sd.run()
    res = _extract(sd.to_dict(), t, v)
    res["vehicle"] = vehicle.lower()
    res["trace_miss_option"] = trace_miss.lower()
    return res


def time_runs(vehicle: str, time_s: np.ndarray, speed_mps: np.ndarray, repeats: int = 20, *,
              warmup: int = 2, save_history: bool = True, trace_miss: str = "error") -> dict[str, Any]:
    """Time FASTSim simulations of one vehicle on one trace, in this process.

    Prepared OUTSIDE the timed region (once): the ``fastsim`` import, the
    ``Vehicle`` (loaded from the bundled YAML), the ``Cycle`` (built from the
    arrays) and the ``SimParams``.  Per repeat, also outside the timed region:
    a fresh ``SimDrive(veh, cyc, params)`` (FASTSim sims are single-use; this
    clones the Rust vehicle and cycle, ~0.05 ms).
    TIMED REGION: exactly one ``sd.run()`` call -- the whole Rust time-stepping
    loop, including (for ``save_history=True``, FASTSim's bundled default) the
    per-step history recording, and for an HEV all SOC-balance iterations.
    Results extraction (``to_dict``, ~7 ms with history) is NOT timed.
    ``warmup`` untimed runs precede the timed ones; the first run's time is
    reported separately as ``first_s``.
    """
    fsim = _fsim()
    veh = load_vehicle(vehicle, save_history=save_history)
    cyc = make_cycle(time_s, speed_mps)
    sp = make_sim_params(trace_miss)
    clock = time.perf_counter
    first = None
    for i in range(max(0, warmup)):
        sd = fsim.SimDrive(veh, cyc, sp)
        t0 = clock()
        sd.run()
        t1 = clock()
        if first is None:
            first = t1 - t0
    times: list[float] = []
    for _ in range(repeats):
        sd = fsim.SimDrive(veh, cyc, sp)
        t0 = clock()
        sd.run()                      # <-- the only timed call
        times.append(clock() - t0)
    if first is None:
        first = times[0]
    return {
        "vehicle": vehicle.lower(),
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "mean_s": statistics.fmean(times),
        "times_s": times,
        "first_s": first,
        "repeats": repeats,
        "warmup": warmup,
        "save_history": save_history,
        "n_points": len(time_s),
        "duration_s": float(time_s[-1] - time_s[0]),
        "fastsim_version": fastsim_version(),
    }


# ---- sweep -----------------------------------------------------------------

def variant_specs(vehicle: str, n_variants: int, spread: float = 0.2) -> list[dict[str, float]]:
    """n variants: mass scaled over [1-spread, 1+spread] and (BEV) motor /
    (Conv) engine power over [1-spread, 1+spread], the two stepped in
    independent orders so that the pairs cover the square."""
    vd = vehicle_dict(vehicle)
    ptk = _pt_key(vd)
    pt = vd["pt_type"][ptk]
    m0 = float(vd["mass_kilograms"])
    n = max(1, int(n_variants))
    fr = np.linspace(1 - spread, 1 + spread, n) if n > 1 else np.array([1.0])
    perm = (np.arange(n) * 7) % n if n % 7 else np.arange(n)[::-1]
    specs = []
    for i in range(n):
        s: dict[str, float] = {"mass_kg": m0 * fr[i]}
        if ptk == "BEV":
            s["motor_power_w"] = float(pt["em"]["pwr_out_max_watts"]) * fr[perm[i]]
        elif ptk == "Conv":
            s["engine_power_w"] = float(pt["fc"]["pwr_out_max_watts"]) * fr[perm[i]]
        specs.append(s)
    return specs


_WORKER: dict[str, Any] = {}


def _worker_init(vehicle: str, time_s: list[float], speed_mps: list[float],
                 save_history: bool, trace_miss: str) -> None:
    fsim = _fsim()
    _WORKER["base"] = vehicle_dict(vehicle)
    _WORKER["cyc"] = make_cycle(time_s, speed_mps)
    _WORKER["sp"] = make_sim_params(trace_miss)
    _WORKER["save"] = 1 if save_history else None
    _WORKER["fsim"] = fsim


def _worker_ping(_: int) -> int:
    return os.getpid()


def _run_variants(specs: list[dict[str, float]]) -> list[float]:
    """Per variant: build Vehicle from the base dict, fresh SimDrive, run(),
    read the headline scalar (battery chemical J or fuel J)."""
    import copy

    import msgpack  # installed with fastsim
    fsim = _WORKER["fsim"]
    out = []
    for s in specs:
        vd = copy.deepcopy(_WORKER["base"])
        _apply_variant(vd, **s)
        veh = fsim.Vehicle.from_dict(vd)
        veh.set_save_interval(_WORKER["save"])
        sd = fsim.SimDrive(veh, _WORKER["cyc"], _WORKER["sp"])
        sd.run()
        d = msgpack.loads(sd.to_msg_pack())
        pt = d["veh"]["pt_type"][_pt_key(d["veh"])]
        if "res" in pt and "fc" not in pt:
            out.append(float(pt["res"]["state"]["energy_out_chemical_joules"]))
        else:
            out.append(float(pt["fc"]["state"]["energy_fuel_joules"]))
    return out


def sweep_throughput(vehicle: str = "zoe", n_variants: int = 100, processes: int = 1, *,
                     time_s: np.ndarray | None = None, speed_mps: np.ndarray | None = None,
                     save_history: bool = False, trace_miss: str = "error",
                     spread: float = 0.2) -> dict[str, Any]:
    """Simulate ``n_variants`` variants (mass and motor/engine power each
    varied +-``spread``) on one trace and report vehicle-seconds per second
    = duration_s * n_variants / wall_s.

    Default trace: FASTSim's bundled UDDS (pass ``time_s``/``speed_mps`` to use
    exactly qsim's trace). ``save_history=False`` (``save_interval=None``) is
    FASTSim's fastest setting and what a sweep would use; True records history.

    Wall-clock region: per variant, Vehicle construction from a dict, a fresh
    SimDrive, run(), and reading the headline energy -- i.e. everything a
    sweep needs after setup.  Not timed: the fastsim import, loading the
    base vehicle/cycle, and (processes>1) starting the worker pool; the pool
    start-up is reported separately as ``pool_startup_s``.
    processes>1 uses a ``spawn`` multiprocessing pool (FASTSim imports polars,
    which dislikes fork) with the variants split into equal contiguous chunks.
    """
    fsim = _fsim()
    if time_s is None or speed_mps is None:
        cd = fsim.Cycle.from_resource("udds.csv").to_dict()
        time_s = np.asarray(cd["time_seconds"], dtype=float)
        speed_mps = np.asarray(cd["speed_meters_per_second"], dtype=float)
    time_s = np.asarray(time_s, dtype=float)
    speed_mps = np.asarray(speed_mps, dtype=float)
    duration = float(time_s[-1] - time_s[0])
    specs = variant_specs(vehicle, n_variants, spread)
    init_args = (vehicle, time_s.tolist(), speed_mps.tolist(), save_history, trace_miss)
    processes = max(1, int(processes))
    pool_startup = 0.0
    if processes == 1:
        _worker_init(*init_args)
        _run_variants(specs[:1])  # warm-up (untimed)
        t0 = time.perf_counter()
        results = _run_variants(specs)
        wall = time.perf_counter() - t0
    else:
        import multiprocessing as mp
        ctx = mp.get_context("spawn")
        t_pool = time.perf_counter()
        pool = ctx.Pool(processes, initializer=_worker_init, initargs=init_args)
        try:
            # make sure every worker has started and initialised, then warm up
            pool.map(_worker_ping, range(processes * 4), chunksize=1)
            pool.map(_run_variants, [specs[:1]] * processes, chunksize=1)
            pool_startup = time.perf_counter() - t_pool
            chunks = [list(c) for c in np.array_split(np.arange(len(specs)), processes)]
            chunk_specs = [[specs[i] for i in c] for c in chunks]
            t0 = time.perf_counter()
            parts = pool.map(_run_variants, chunk_specs, chunksize=1)
            wall = time.perf_counter() - t0
        finally:
            pool.close()
            pool.join()
        results = [r for p in parts for r in p]
    return {
        "vehicle": vehicle.lower(),
        "n_variants": len(specs),
        "processes": processes,
        "duration_s": duration,
        "wall_s": wall,
        "vehicle_seconds_per_s": duration * len(specs) / wall,
        "ms_per_variant": 1e3 * wall / len(specs),
        "pool_startup_s": pool_startup,
        "save_history": save_history,
        "result_min": min(results),
        "result_max": max(results),
        "result_key": "battery_chemical_J" if vehicle.lower() == "zoe" else "fuel_J",
        "fastsim_version": fastsim_version(),
    }


# ---- parameters ----------------------------------------------------------------

def _arr(a: Any) -> Any:
    """msgpack-serialised ndarray ({'v', 'dim', 'data'}) or plain list -> list."""
    if isinstance(a, dict) and "data" in a:
        return list(a["data"])
    return list(a) if isinstance(a, (list, tuple)) else a


def _interp_table(interp: Any) -> Any:
    if isinstance(interp, dict) and "data" in interp:
        return {"x": _arr(interp["data"]["grid"][0]), "y": _arr(interp["data"]["values"]),
                "strategy": interp.get("strategy")}
    return interp


def vehicle_parameters(vehicle: str) -> dict[str, Any]:
    """FASTSim parameters relevant for an equivalent qsim vehicle (SI)."""
    vd = vehicle_dict(vehicle)
    ptk = _pt_key(vd)
    pt = vd["pt_type"][ptk]
    ch = vd["chassis"]
    n_w = int(ch["num_wheels"])
    r = float(ch["wheel_radius_meters"])
    i_w = float(ch["wheel_inertia_kilogram_square_meters"])
    p: dict[str, Any] = {
        "fastsim_version": fastsim_version(),
        "resource": _resource_name(vehicle),
        "name": vd["name"],
        "powertrain": ptk,
        "mass_kg": vd["mass_kilograms"],
        "glider_mass_kg_field": ch.get("glider_mass_kilograms"),
        "cargo_mass_kg_field": ch.get("cargo_mass_kilograms"),
        "drag_coef": ch["drag_coef"],
        "frontal_area_m2": ch["frontal_area_square_meters"],
        "rolling_coef": ch["wheel_rr_coef"],
        "wheel_radius_m": r,
        "wheel_inertia_kgm2_each": i_w,
        "num_wheels": n_w,
        "wheel_inertia_equivalent_mass_kg": n_w * i_w / r ** 2,
        "aux_power_W": vd["pwr_aux_base_watts"],
        "drive_type": ch.get("drive_type"),
        "drive_axle_weight_frac": ch.get("drive_axle_weight_frac"),
        "wheel_fric_coef": ch.get("wheel_fric_coef"),
        "air_density_drag_kg_m3": _drag_air_density(),
        "gravity_m_s2": 9.8,
    }
    if "transmission" in pt:
        p["transmission_eff"] = pt["transmission"]["eff_interp"]
    if "em" in pt:
        em = pt["em"]
        p["motor_peak_power_W"] = em["pwr_out_max_watts"]
        p["motor_eff_vs_output_power_fraction"] = _interp_table(em["eff_interp_achieved"])
        p["motor_regen_eff_effective"] = _interp_table(em["eff_interp_achieved"])["y"][0]
    if "res" in pt:
        res = pt["res"]
        p["battery_capacity_J"] = res["energy_capacity_joules"]
        p["battery_capacity_kWh"] = res["energy_capacity_joules"] / 3.6e6
        p["battery_eff_one_way"] = res["eff_interp"]
        ce = res["eff_interp"].get("Constant") if isinstance(res["eff_interp"], dict) else None
        if ce is not None:
            p["battery_round_trip_eff"] = ce * ce
        p["battery_min_soc"] = res["min_soc"]
        p["battery_max_soc"] = res["max_soc"]
        p["battery_power_max_W"] = res["pwr_out_max_watts"]
    if "fc" in pt:
        fc = pt["fc"]
        p["engine_peak_power_W"] = fc["pwr_out_max_watts"]
        p["engine_power_max_init_W"] = fc.get("pwr_out_max_init_watts")
        p["engine_power_ramp_lag_s"] = fc.get("pwr_ramp_lag_seconds")
        p["engine_idle_fuel_power_W"] = fc.get("pwr_idle_fuel_watts")
        p["engine_eff_vs_output_power_fraction"] = _interp_table(fc["eff_interp_from_pwr_out"])
        fs = pt.get("fs") or {}
        p["fuel_lhv_J_per_kg"] = fs.get("specific_energy_joules_per_kilogram") or 43.2e6
        p["fuel_tank_energy_J"] = fs.get("energy_capacity_joules")
        if "alt_eff" in pt:
            p["alternator_eff"] = pt["alt_eff"]
        if "pt_cntrl" in pt:
            p["powertrain_control"] = pt["pt_cntrl"] if ptk == "Conv" else list(pt["pt_cntrl"])
        if "dfco_cntrl" in pt:
            p["dfco_enabled"] = pt["dfco_cntrl"].get("dfco_enabled")
    return p


def _drag_air_density() -> float:
    """FASTSim 3.1.0 drag density: Air::get_density(None, None) (22 C, 180 m)."""
    t_std = 15.04 - 0.00649 * 180.0 + 273.15
    p = 101.29e3 * (t_std / 288.08) ** 5.256
    return p / 287.0 / (22.0 + 273.15)


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------

def _short_error(e: BaseException, limit: int = 600) -> str:
    """First lines of a FASTSim (anyhow) error, without the Rust backtrace."""
    lines = []
    for ln in str(e).split("\n"):
        if ln.strip().startswith("Stack backtrace"):
            break
        if ln.strip():
            lines.append(ln.strip())
    return " | ".join(lines)[:limit]


def _sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def dump_reference(out_path: str, cycles: dict[str, str],
                   vehicles: Sequence[str] = ("zoe", "fusion")) -> dict[str, Any]:
    """Write run_once results for ``vehicles`` x ``cycles`` (name -> CSV) and
    the vehicle parameters to ``out_path`` (JSON)."""
    import platform
    ref: dict[str, Any] = {
        "tool": "FASTSim",
        "fastsim_version": fastsim_version(),
        "python": platform.python_version(),
        "generated_by": "python -m benchmarks.peer_fastsim --dump-reference " + out_path + " "
                        + " ".join(f"--ref-cycle {k}={v}" for k, v in cycles.items())
                        + " --vehicles " + ",".join(vehicles),
        "settings": {"sim_params": "SimParams.default()", "trace_miss": "error",
                     "save_interval": 1, "grade": "the cycle's grade column where it has one, else 0"},
        "cycles": {},
        "vehicles": {},
        "results": {},
    }
    for cname, path in cycles.items():
        t, v = load_cycle_csv(path)
        grade = load_grade_csv(path)
        ref["cycles"][cname] = {"file": os.path.basename(path), "sha256": _sha256(path),
                                "n_points": len(t), "duration_s": float(t[-1] - t[0]),
                                "grade": grade is not None}
        for veh in vehicles:
            try:
                r = run_once(veh, t, v, grade=grade)
            except Exception as e:  # noqa: BLE001 - FASTSim's trace-miss error type is its own: rerun with 'allow'
                r = run_once(veh, t, v, trace_miss="allow", grade=grade)
                r["note"] = ("FASTSim raised with trace_miss='error' (" + _short_error(e)
                             + "); result is a rerun with trace_miss='allow'")
            ref["results"].setdefault(veh, {})[cname] = r
    for veh in vehicles:
        ref["vehicles"][veh] = vehicle_parameters(veh)
    with open(out_path, "w") as f:
        json.dump(ref, f, indent=1, sort_keys=False)
        f.write("\n")
    return ref


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycle", help="UDDS trace CSV (time_s,speed_mps) for timing/sweeps")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--variants", type=int, default=100, help="sweep size")
    ap.add_argument("--vehicles", default="zoe,fusion,prius")
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--no-history-timing", action="store_true",
                    help="also time runs with save_interval=None")
    ap.add_argument("--json", help="write all measurements to this JSON file")
    ap.add_argument("--dump-reference", metavar="OUT_JSON",
                    help="write run_once reference results (zoe, fusion) and exit")
    ap.add_argument("--ref-cycle", action="append", default=[], metavar="NAME=CSV",
                    help="cycle for --dump-reference (repeatable); default: udds=--cycle")
    ap.add_argument("--params", action="store_true", help="print vehicle parameters and exit")
    a = ap.parse_args(argv)

    if not available():
        print("fastsim is not installed (pip install fastsim)", file=sys.stderr)
        return 2
    vehicles = [s.strip() for s in a.vehicles.split(",") if s.strip()]

    if a.params:
        for veh in vehicles:
            print(json.dumps(vehicle_parameters(veh), indent=1))
        return 0

    if a.dump_reference:
        cycles = dict(s.split("=", 1) for s in a.ref_cycle)
        if not cycles:
            if not a.cycle:
                ap.error("--dump-reference needs --ref-cycle NAME=CSV or --cycle")
            cycles = {"udds": a.cycle}
        dump_reference(a.dump_reference, cycles, vehicles)
        print(f"wrote {a.dump_reference}")
        return 0

    if not a.cycle:
        ap.error("--cycle PATH is required (time_s,speed_mps CSV)")
    t, v = load_cycle_csv(a.cycle)
    print(f"FASTSim {fastsim_version()}  cycle {os.path.basename(a.cycle)}: "
          f"{len(t)} points, {t[-1] - t[0]:.0f} s")
    report: dict[str, Any] = {"fastsim_version": fastsim_version(), "cycle": a.cycle,
                              "timing": {}, "timing_no_history": {}, "sweep": {}, "results": {}}
    print(f"\n{'vehicle':8s} {'median ms':>10s} {'min ms':>8s} {'first ms':>9s}  (timed: SimDrive.run() only,"
          f" history on, {a.repeats} repeats)")
    for veh in vehicles:
        r = time_runs(veh, t, v, a.repeats, warmup=a.warmup)
        report["timing"][veh] = r
        print(f"{veh:8s} {r['median_s'] * 1e3:10.2f} {r['min_s'] * 1e3:8.2f} {r['first_s'] * 1e3:9.2f}")
    if a.no_history_timing:
        print("  -- save_interval=None (no history):")
        for veh in vehicles:
            r = time_runs(veh, t, v, a.repeats, warmup=a.warmup, save_history=False)
            report["timing_no_history"][veh] = r
            print(f"{veh:8s} {r['median_s'] * 1e3:10.2f} {r['min_s'] * 1e3:8.2f} {r['first_s'] * 1e3:9.2f}")
    if not a.no_sweep:
        print(f"\nsweep: zoe, {a.variants} variants (mass, motor power +-20%), no history")
        for procs in (1, 2):
            s = sweep_throughput("zoe", a.variants, procs, time_s=t, speed_mps=v)
            report["sweep"][str(procs)] = s
            print(f"  processes={procs}: {s['vehicle_seconds_per_s']:9.0f} vehicle-s/s "
                  f"({s['ms_per_variant']:.2f} ms/variant, wall {s['wall_s']:.2f} s"
                  + (f", pool start {s['pool_startup_s']:.1f} s untimed" if procs > 1 else "") + ")")
    print("\nresults (run_once, SI):")
    for veh in vehicles:
        r = run_once(veh, t, v)
        report["results"][veh] = r
        print(f"[{veh}]")
        for k, val in r.items():
            if isinstance(val, float):
                print(f"  {k:34s} {val:.6g}")
            else:
                print(f"  {k:34s} {val}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
