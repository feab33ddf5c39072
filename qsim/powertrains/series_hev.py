"""The series-hybrid chain: wheel → final drive → gearbox → traction motor → bus ← genset + battery.

Sequencing only (the physics is in the stages):

1. the wheel side exactly as for a battery-electric car (road load, brakes with regeneration limited
   by the motor, the brake settings and the battery's charge power, final drive, gearbox — usually a
   single ratio —, traction motor, electric accessories and auxiliaries); it does not depend on the
   engine, so the **bus demand** ``P_bus = P_motor,el + P_acc`` is computed once for the whole cycle;
2. the supervisory strategy (:mod:`qsim.strategies.registry`) chooses the genset output ``P_gen`` and engine
   state per interval from ``P_bus``;
3. the genset (:func:`qsim.stages.genset.genset_flow`) and the battery (:func:`qsim.powertrains.common.battery_flow`, the
   vehicle's battery model) are evaluated on the whole schedule. The bus balances in every interval:
   ``P_motor,el + P_acc = P_gen + P_bat`` (+ ``unserved`` where the pack cannot deliver).

Audit lines: those of the electric chain, plus ``generator`` (generator + its inverter),
``engine`` (fuel not turned into shaft work, start fuel included) and the source ``fuel``; the
balance closes to round-off (tests/test_series.py).

Every hybrid result carries the strategy's name and figures, the engine starts and the
charge-sustaining-corrected fuel (:mod:`qsim.strategies.cs_correction`) in ``Flows.hybrid.summary``;
:func:`vs_optimum` adds the gap to the dynamic-programming optimum on the same vehicle, cycle and
initial SOC. Design variants (leading parameter axes) are taken by the rule strategies when they run
compiled (:func:`stacks`); otherwise a series hybrid is evaluated one vehicle at a time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.battery.rint import BatteryFlow
from qsim.core.audit import integrate
from qsim.core.cycle import Intervals
from qsim.core.errors import OptionError
from qsim.core.feasibility import limits_bev
from qsim.core.flows import Flows, HybridFlows
from qsim.core.shapes import ndim_of, size_of
from qsim.core.summary import EXTRA, col
from qsim.core.vehicle import Vehicle, required
from qsim.kernels import choice as kernels
from qsim.kernels.choice import AUTO_MIN_INTERVALS_SERIES
from qsim.powertrains.common import ElectricSide, battery_flow, electric_drive, friction_brakes_w
from qsim.powertrains.registry import Powertrain
from qsim.stages import auxiliaries as aux_stage
from qsim.stages.genset import GensetFlow, genset_flow
from qsim.strategies.cs_correction import J1711_WAIVER, corrected_fuel, cs_factors
from qsim.strategies.names import NAMES as STRATEGY_NAMES
from qsim.strategies.problem import Decision, Problem
from qsim.strategies.registry import RULE_BASED, check_name
from qsim.strategies.registry import run as run_strategy

F64 = NDArray[np.float64]


def with_strategy(veh: Vehicle, name: str) -> Vehicle:
    """The vehicle with its ``[control] strategy`` replaced (``--strategy``)."""
    check_name(name)
    control = required(veh, veh.control, "control")
    return replace(veh, control=control.model_copy(update={"strategy": name}))


def stacks(veh: Vehicle) -> bool:
    """Whether the chain takes design variants of ``veh`` on a leading axis: with a rule strategy
    (no initial-SOC iteration) on the Rint pack while the compiled solver is in use, whose
    strategies decide every variant in one pass (:func:`qsim.strategies.rules.compiled`). Otherwise
    a series hybrid is evaluated one vehicle at a time."""
    ctl = veh.control
    return (ctl is not None and ctl.strategy in RULE_BASED and not ctl.soc_iteration and veh.battery_model is None
            and kernels.rule_solver() is not None)


def bus_demand(veh: Vehicle, iv: Intervals) -> ElectricSide:
    """The wheel side of the series chain (as for a battery-electric car) and its bus demand."""
    if ndim_of(iv.speed_mps) != 1 and not stacks(veh):
        raise OptionError("the series-hybrid chain evaluates one trace at a time: design variants (leading "
                          "parameter axes) need a rule strategy and the compiled solver (qsim.kernels.choice), and "
                          "--trace-miss follow is not supported for it",
                          fix="loop over the variants; use --trace-miss flag")
    side = electric_drive(veh, iv)
    return replace(side, bus_power_w=np.asarray(side.bus_power_w, dtype=float))


def problem(veh: Vehicle, iv: Intervals, bus_w: F64, soc_init: float | F64) -> Problem:
    ctl = required(veh, veh.control, "control")
    b = required(veh, veh.battery, "battery")
    plant: Callable[[F64, F64, float | F64], F64] | None = None
    if veh.battery_model is not None:  # rc / kibam plant: the strategies' SOC comes from the plant itself
        def plant(p: F64, dt: F64, s0: float | F64) -> F64:
            return battery_flow(veh, p, dt, s0).soc
    target = ctl.soc_target if ctl.soc_target is not None else veh.soc_init
    # (the SOCs are arrays per design variant, which Problem takes: its `float` fields are too narrow)
    return Problem(bus_power_w=bus_w, dt_s=np.asarray(iv.dt_s, dtype=float),
                   genset=required(veh, veh.genset, "genset"), battery=b,
                   soc_init=_soc(soc_init), soc_target=_soc(target), control=ctl,  # type: ignore[arg-type]
                   discharge_max_w=b.max_discharge_power_w, charge_max_w=b.max_charge_power_w, plant=plant)


def _soc(x: float | F64) -> float | F64:
    """An SOC as a float, or per design variant as an ``(N,)`` array."""
    a = np.asarray(x, dtype=float)
    return float(a.reshape(-1)[0]) if a.size == 1 else a.reshape(-1)  # (a (1,) array too: trace-miss follow)


def evaluate(veh: Vehicle, iv: Intervals, soc_init: float | F64 | None = None) -> Flows:
    """Run the series-hybrid chain with the vehicle's ``[control] strategy`` (module docstring).

    Design variants stacked on a leading axis (see :func:`stacks`) give flows of shape (N, T);
    their per-variant totals are then :func:`qsim.core.summary.columns`', with the CS-corrected fuel of
    :func:`cs_corrected` (the other hybrid summary fields of a single run are not computed)."""
    soc0 = _soc(veh.soc_init if soc_init is None else soc_init)
    side = bus_demand(veh, iv)
    bus = side.bus_power_w
    prob = problem(veh, iv, bus, soc0)
    name = required(veh, veh.control, "control").strategy
    dec = run_strategy(prob, name)
    gs = genset_flow(prob.genset, dec.genset_power_w, dec.engine_on, iv.dt_s)
    # a compiled rule strategy has solved the pack for exactly this power in its own pass
    bat = battery_flow(veh, bus - gs.electric_power_w, iv.dt_s, dec.soc_init, path=dec.info.get("battery_path"))
    wh, mf, acc, aux, rl = side.wheel, side.motor, side.accessories, side.auxiliaries, side.road
    limits = limits_bev(wh, mf, bat)
    power: dict[str, F64 | float] = {
        "aero": rl.aero_power_w, "rolling": rl.rolling_power_w, "grade": rl.grade_power_w,
        "kinetic": rl.inertia_power_w, "friction_brakes": friction_brakes_w(side.brakes.friction_loss_w, bat),
        "final_drive": side.final_drive.loss_w, "gearbox": side.gearbox.loss_w, "motor": mf.loss_w,
        "generator": gs.generator_loss_w, "engine": gs.engine_loss_w, "accessories": acc.load_w,
        "battery_internal": bat.internal_loss_w, "battery_coulombic": bat.coulombic_loss_w,
        "fuel": gs.fuel_power_w, "battery_stored": bat.stored_power_w, "unserved": bat.unserved_w,
    }
    if hasattr(bat, "polarisation_power_w"):
        power["battery_polarisation"] = bat.polarisation_power_w
    power.update(aux_stage.audit_lines(aux))
    if size_of(veh.gear_ratios) > 1:  # rotating parts behind a gearbox of several gears: their own line
        power["geared_inertia"] = rl.geared_inertia_power_w  # (qsim.stages.roadload; the kinetic line excludes them)
    hybrid = HybridFlows(
        decision=dec, genset=gs, line=prob.genset.line,
        timeseries={"genset_power_w": gs.electric_power_w, "generator_torque_nm": gs.generator.torque_nm,
                    "generator_speed_radps": gs.generator.speed_radps, "bus_power_w": bus},
        summary=hybrid_summary(veh, iv, prob, name, dec, gs, bat) if ndim_of(bus) == 1 else None)
    return Flows(intervals=iv, road=rl, wheel=wh, brakes=side.brakes, final_drive=side.final_drive,
                 gearbox=side.gearbox, gear=side.gear, accessories=acc, limits=limits, power_w=power,
                 motor=mf, battery=bat, engine=gs.engine, generator=gs.generator, auxiliaries=aux, hybrid=hybrid)


def cs_corrected(veh: Vehicle, iv: Intervals, fuel_power_w: F64, stored_power_w: F64, n: int) -> dict[str, F64]:
    """The charge-sustaining-corrected fuel of ``n`` variants (``n = 1``: one run; module
    docstring): the totals ``fuel_j`` and ``battery_released_j``, ``cs_factor`` and
    :func:`qsim.strategies.cs_correction.corrected_fuel`'s columns, each of shape ``(n,)``."""
    dt = iv.dt_s
    ctl = required(veh, veh.control, "control")
    b = required(veh, veh.battery, "battery")
    e = required(veh, veh.engine, "engine")
    target = ctl.soc_target if ctl.soc_target is not None else veh.soc_init
    fuel_j = col(integrate(fuel_power_w, dt), n)
    released_j = col(integrate(stored_power_w, dt), n)
    km = col(integrate(iv.speed_mps, dt), n) / 1000.0
    k = cs_factors(b, required(veh, veh.genset, "genset").line, target, b.max_charge_power_w, n)
    fuel = corrected_fuel(fuel_j, released_j, k, col(e.lhv_jpkg, n), col(e.density_kgpl, n), km)
    return {"fuel_j": fuel_j, "battery_released_j": released_j, "cs_factor": k, **fuel}


def _columns(veh: Vehicle, flows: Flows, n: int) -> dict[str, F64]:
    """The hybrid's per-variant summary columns (:data:`qsim.core.summary.EXTRA`)."""
    bat = required(veh, flows.battery, "battery")
    cs = cs_corrected(veh, flows.intervals, np.asarray(flows.power_w["fuel"]), bat.stored_power_w, n)
    return {c: cs[c] for c in EXTRA}


def hybrid_summary(veh: Vehicle, iv: Intervals, prob: Problem, name: str, dec: Decision, gs: GensetFlow,
                   bat: BatteryFlow) -> dict[str, Any]:
    """The hybrid fields of the run's summary (strategy, engine use, CS-corrected fuel)."""
    dt = iv.dt_s
    e = required(veh, veh.engine, "engine")
    line = prob.genset.line
    cs = {c: float(v[0]) for c, v in cs_corrected(veh, iv, gs.fuel_power_w, bat.stored_power_w, 1).items()}
    fuel_j, released_j = cs["fuel_j"], cs["battery_released_j"]
    soc_start, soc_end = float(bat.soc_start), float(bat.soc[-1])
    gen_j = float(integrate(gs.electric_power_w, dt))
    info = dec.info
    out: dict[str, Any] = {
        "strategy": name,
        "engine_starts": int(np.count_nonzero(gs.starts)),
        "engine_on_s": float(np.sum(np.where(gs.on, dt, 0.0))),
        "genset_energy_j": gen_j,
        "genset_mean_efficiency": gen_j / fuel_j if fuel_j > 0 else 0.0,
        "genset_best_efficiency": line.best_efficiency,
        "genset_best_power_w": line.best_power_w,
        "genset_max_power_w": line.max_power_w,
        "delta_soc": soc_end - soc_start,
        "charge_sustaining": abs(soc_end - soc_start) <= required(veh, veh.control, "control").cs_tolerance_soc,
        "battery_released_j": released_j,
        "net_energy_change_fraction": released_j / fuel_j if fuel_j > 0 else None,
        "cs_correction": "SAE J1711-style linear: fuel + cs_factor * battery_released_j",
        "cs_factor": cs["cs_factor"],
        "cs_correction_waived_j1711": abs(released_j) <= J1711_WAIVER * fuel_j,
        "fuel_cs_corrected_j": cs["fuel_cs_corrected_j"],
        "fuel_cs_corrected_g": cs["fuel_cs_corrected_g"],
        "fuel_cs_corrected_l": cs["fuel_cs_corrected_l"],
        "fuel_cs_corrected_l_per_100km": cs["fuel_cs_corrected_l_per_100km"],
        "soc_iterated": bool(info.get("soc_iterated", False)),
        "equivalence_factor": info.get("equivalence_factor") if name == "ecms" else None,
    }
    if name == "dp":
        out["dp_model_fuel_g"] = info["dp_model_fuel_j"] / e.lhv_jpkg * 1e3
        out["dp_soc_grid_points"] = info["dp_soc_grid_points"]
        out["dp_engine_state"] = info["dp_engine_state"]
    return out


def vs_optimum(veh: Vehicle, iv: Intervals, flows: Flows) -> Flows:
    """``flows`` with the gap to the DP optimum (same vehicle, cycle and initial SOC) in its summary:
    ``dp_gap_pct = 100·(fuel_cs - fuel_cs,DP)/fuel_cs,DP`` on the charge-sustaining-corrected fuels."""
    hybrid, s = _run_summary(flows)
    if s["strategy"] == "dp":
        ref = s
    else:
        soc_start = float(required(veh, flows.battery, "battery").soc_start)
        ref = _run_summary(evaluate(with_strategy(veh, "dp"), iv, soc_start))[1]
    s["dp_fuel_cs_corrected_g"] = ref["fuel_cs_corrected_g"]
    s["dp_fuel_cs_corrected_l_per_100km"] = ref["fuel_cs_corrected_l_per_100km"]
    s["dp_gap_pct"] = 100.0 * (s["fuel_cs_corrected_g"] - ref["fuel_cs_corrected_g"]) / ref["fuel_cs_corrected_g"]
    return replace(flows, hybrid=replace(hybrid, summary=s))


def _run_summary(flows: Flows) -> tuple[HybridFlows, dict[str, Any]]:
    """A single series-hybrid run's hybrid flows and (a copy of) their summary fields."""
    if flows.hybrid is None or flows.hybrid.summary is None:
        raise OptionError("the gap to the DP optimum is computed for a single series-hybrid run",
                          fix="leave --vs-optimum out for design variants")
    return flows.hybrid, dict(flows.hybrid.summary)


def _summary(flows: Flows) -> dict[str, Any]:
    return dict(flows.hybrid.summary or {}) if flows.hybrid is not None else {}


POWERTRAIN = Powertrain(
    name="series_hev", evaluate=evaluate, summary=_summary, columns=_columns,
    description="series hybrid: electric traction, an engine-generator set and a battery",
    requires=("motor", "battery", "engine", "generator"), allows=("gearbox", "genset", "control"),
    electric_traction=True, fuelled=True, battery_only=False, engine_drives_wheels=False,
    strategies=STRATEGY_NAMES, stacks=stacks, compiled_totals=False,
    with_strategy=with_strategy, vs_optimum=vs_optimum,
    sweep_auto_min_intervals=AUTO_MIN_INTERVALS_SERIES,
    stages=("roadload", "wheel", "brakes", "driveline", "gearbox", "motor", "accessories", "auxiliaries", "genset"),
    audit_lines=("aero", "rolling", "grade", "kinetic", "friction_brakes", "final_drive", "gearbox", "geared_inertia", "motor", "generator", "engine", "accessories",
                 *aux_stage.LINES, "battery_internal", "battery_coulombic", "battery_polarisation", "battery_stored",
                 "fuel", "unserved"),
    unstackable=("genset.line.best_index",),  # an index into the operating line's arrays
)
