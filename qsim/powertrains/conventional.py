"""Conventional car (``powertrain = "conventional"``): engine, clutch and a manual gearbox.

The gear comes from the cycle's gear column, a shift schedule, or (``shift = "min_fuel"``) the
feasible gear of least fuel per interval, chosen after evaluating every gear on a leading candidate
axis (or by the compiled chooser, :func:`qsim.kernels.choice.gear_chooser`). With a ``[power_net]``
the chain runs twice and the LV battery takes the rest (:func:`with_power_net`; the net's parts are
in :mod:`qsim.powertrains.power_net`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Intervals
from qsim.core.feasibility import limits_conventional
from qsim.core.flows import Flows
from qsim.core.select import take
from qsim.core.shapes import shape_of
from qsim.core.vehicle import Vehicle, required
from qsim.kernels import choice as kernels
from qsim.kernels.compile import FloatOrArray, arrays
from qsim.powertrains import automatic
from qsim.powertrains.common import full_shape, gears, in_gear, road_and_wheel
from qsim.powertrains.power_net import (
    PowerNetFlow,
    PowerNetParams,
    alternator,
    electric_for_shaft,
    lv_battery,
    max_electric_power,
    set_points,
)
from qsim.powertrains.registry import Powertrain
from qsim.stages import accessories as acc_stage
from qsim.stages import auxiliaries as aux_stage
from qsim.stages import brakes as brake_stage
from qsim.stages import clutch as clutch_stage
from qsim.stages import engine as engine_stage
from qsim.stages import gearbox as gearbox_stage
from qsim.stages.auxiliaries import AuxFlow
from qsim.stages.clutch import ClutchFlow
from qsim.stages.driveline import gear_stage, wheel_torque_limit
from qsim.stages.engine import EngineFlow

F64 = NDArray[np.float64]


def evaluate(veh: Vehicle, iv: Intervals, soc_init: float | F64 | None = None) -> Flows:
    """Wheel → final drive → gearbox → clutch → engine (+ accessories, alternator); with a
    ``[power_net]``, the alternator map and the low-voltage battery (:mod:`qsim.powertrains.power_net`)."""
    if veh.power_net is not None:
        return with_power_net(veh, veh.power_net, iv)
    return driveline(veh, iv)[0]


def driveline(veh: Vehicle, iv: Intervals,
              lv_shaft_w: Callable[[F64], F64] | None = None) -> tuple[Flows, EngineFlow, ClutchFlow]:
    """The conventional chain's flows, and its engine and clutch flows (also in the flows, there
    typed as optional); ``lv_shaft_w(engine_speed_radps)``: a power net's alternator shaft power, W."""
    e = required(veh, veh.engine, "engine")
    lv = (lambda w: 0.0) if lv_shaft_w is None else lv_shaft_w
    auto = veh.automatic  # an automatic gearbox: a torque converter in place of the clutch
    known: NDArray[np.intp] | None
    if veh.cvt is not None and veh.shift == "schedule":  # a CVT's engine-speed schedule
        known = automatic.cvt_schedule(veh, iv)
        gear_ratio, road, gearbox = in_gear(veh, known)
    else:
        known, gear_ratio, road, gearbox = gears(veh, iv)  # known: None when the gears are candidates
    shift_demand = None
    if known is None and veh.shift_map is not None:  # the shift map's gears (a cycle's gear column wins)
        known, shift_demand = automatic.shift_gears(veh, iv)
        gear_ratio, road, gearbox = in_gear(veh, known)
    if known is None and lv_shaft_w is None and auto is None and veh.cvt is None:  # min_fuel: the compiled choice, if on, fixes the gears first
        chooser = kernels.gear_chooser()
        chosen = None if chooser is None else chooser(veh, iv)
        if chosen is not None:
            known, (gear_ratio, road, gearbox) = chosen, in_gear(veh, chosen)
    rl, wh = road_and_wheel(veh, road, iv)
    w_gb = wh.speed_radps * veh.final_drive_ratio * gear_ratio
    standstill = iv.speed_mps <= 0.0
    # engine braking where the clutch is closed, down to the engine's drag; the friction brakes take the rest
    neutral = gearbox_stage.neutral(veh, iv)
    if auto is None:
        closed = clutch_stage.closes(w_gb, neutral, e.idle_speed_radps, e.launch_speed_radps)
        pump: Callable[[F64], FloatOrArray] = lambda w: 0.0
    else:  # the lock-up clutch engaged (engine braking only through it)
        lock = automatic.locked(auto, automatic.gear_index(veh, iv, known), iv, w_gb, e.idle_speed_radps)
        closed = lock & ~neutral
        pump = automatic.oil_pump(auto, ~(standstill & e.stop_at_standstill))
    engine_on = ~(standstill & e.stop_at_standstill)
    acc = acc_stage.engine_driven(veh.accessories, engine_on)  # the same for every gear
    # auxiliary subsystems: fed through the alternator while the engine runs
    aux = aux_stage.switched(aux_stage.evaluate(veh.auxiliaries, iv, wh.torque_nm < 0.0), engine_on)
    aux_shaft_w, _ = aux_stage.engine_fed(aux, veh.accessories.alternator_efficiency)
    # (the accessories and an automatic's oil pump take their power from the braking; with FASTSim's
    # convention, accessories.while_braking = "from_fuel", the accessories are fuelled even then)
    braking_load = (lambda w: acc.shaft_power_w + aux_shaft_w + lv(w) + pump(w)) if veh.accessories.braking_drives \
        else pump
    t_drag_gb = engine_stage.braking_torque(e, w_gb, closed, braking_load)
    # brake blending: the braking first covers the driveline's own losses and the engine's drag (not
    # shared by the brake balance: the engine brakes the driven axle, the friction brakes add the rest)
    w_fd = wh.speed_radps * veh.final_drive_ratio
    t_lim = wheel_torque_limit(veh.final_drive, veh.final_drive_ratio,
                               wheel_torque_limit(gearbox, gear_ratio, np.minimum(t_drag_gb, 0.0), w_fd),
                               wh.speed_radps)
    br = brake_stage.split(brake_stage.ENGINE_BRAKING, wh.torque_nm, wh.speed_radps, iv.speed_mps, t_lim)
    fd = gear_stage(veh.final_drive, veh.final_drive_ratio, br.drive_torque_nm, wh.speed_radps)
    if veh.cvt is not None and veh.cvt.efficiency_map is not None:  # a CVT's efficiency at its torque
        gearbox = automatic.cvt_stage(veh.cvt, gearbox, gear_ratio, fd.input_torque_nm)
    gb = gear_stage(gearbox, gear_ratio, fd.input_torque_nm, fd.input_speed_radps)
    cf = None
    if auto is None:
        cl = clutch_stage.clutch(gb.input_torque_nm, gb.input_speed_radps, neutral, e.idle_speed_radps,
                                 e.launch_speed_radps)
        shaft_w = acc.shaft_power_w + aux_shaft_w + lv(cl.engine_speed_radps)
    else:
        cl, cf = automatic.couple(veh, auto, iv, gb.input_torque_nm, gb.input_speed_radps, lock, neutral)
        shaft_w = acc.shaft_power_w + aux_shaft_w + lv(cl.engine_speed_radps) + cf.oil_pump_w
    t_engine = cl.torque_nm + shaft_w / cl.engine_speed_radps
    ef = engine_stage.engine(e, t_engine, cl.engine_speed_radps, cl.open, standstill)

    if known is None:  # every gear evaluated: keep the feasible one of least fuel per interval
        shape = full_shape(veh, ef.fuel_rate_gps, rl.total_force_n)
        stall = gearbox_stage.stall(cl, shape)  # below idle in a gear other than first
        infeasible = ef.over_torque | ef.over_speed | stall | wh.over_adhesion
        idx = gearbox_stage.choose(cost=arrays(gearbox_stage.fuel_cost(ef.fuel_rate_gps, ef.speed_radps)),
                                   infeasible=infeasible, shape=shape)
        rl, wh, br, fd, gb, cl, ef, acc, aux, cf = take((rl, wh, br, fd, gb, cl, ef, acc, aux, cf), idx, shape)
    else:
        full = np.broadcast_shapes(shape_of(ef.fuel_rate_gps), shape_of(rl.total_force_n))
        idx = known if shape_of(known) == full else np.broadcast_to(known, full)
    stall = gearbox_stage.stalled(cl, idx)  # below idle in a gear other than first, in the gears kept
    _, aux_alternator_w = aux_stage.engine_fed(aux, veh.accessories.alternator_efficiency)
    friction, unserved = clutch_stage.open_driveline(cl.open, gb.input_torque_nm, gb.input_speed_radps,
                                                     br.friction_loss_w)
    limits = limits_conventional(wh, ef, cl, stall, unserved)
    power: dict[str, F64 | float] = {
        "aero": rl.aero_power_w, "rolling": rl.rolling_power_w, "grade": rl.grade_power_w,
        "kinetic": rl.inertia_power_w, "friction_brakes": friction, "final_drive": fd.loss_w,
        "gearbox": gb.loss_w, "geared_inertia": rl.geared_inertia_power_w, "clutch_slip": cl.slip_loss_w, "engine": ef.loss_w, "accessories": acc.load_w,
        "alternator": acc.alternator_loss_w + aux_alternator_w, "fuel": ef.fuel_power_w, "unserved": unserved,
    }
    power.update(aux_stage.audit_lines(aux))
    if cf is not None:
        power["torque_converter"], power["transmission_pump"] = cf.loss_w, cf.oil_pump_w
        power["friction_brakes"] = friction + cf.creep_brake_w  # the creep the driver's brake holds
    flows = Flows(intervals=iv, road=rl, wheel=wh, brakes=br, final_drive=fd, gearbox=gb,
                  gear=np.where(gearbox_stage.neutral(veh, iv), 0, idx + 1), accessories=acc, limits=limits,
                  power_w=power, engine=ef, clutch=cl, auxiliaries=aux, converter=cf,
                  shift_demand=shift_demand)
    return flows, ef, cl


# --------------------------------------------------------------------------------------------
# The conventional chain with a power net


def electric_loads(veh: Vehicle, pn: PowerNetParams, iv: Intervals, braking: NDArray[np.bool_],
                   engine_on: NDArray[np.bool_]) -> tuple[F64, AuxFlow | None]:
    """Every electric load on the LV bus (W) and the auxiliaries' flow (on also with the engine stopped)."""
    aux = aux_stage.evaluate(veh.auxiliaries, iv, braking)
    el_acc = np.broadcast_to(np.asarray(veh.accessories.electrical_power_w, dtype=float), shape_of(iv.speed_mps))
    total = el_acc + aux_stage.bus_power(aux) + pn.loads_w
    return np.broadcast_to(total, np.broadcast_shapes(shape_of(total), shape_of(engine_on))), aux


def with_power_net(veh: Vehicle, pn: PowerNetParams, iv: Intervals) -> Flows:
    """:func:`driveline` with the power net ``pn`` (:mod:`qsim.powertrains.power_net`): two passes, then the
    LV battery; each pass's ``lv_shaft_w(engine_speed_radps)`` is the alternator's extra shaft power for
    candidate speeds."""
    alt = pn.alternator
    e = required(veh, veh.engine, "engine")
    base = replace(veh, accessories=replace(veh.accessories, electrical_power_w=0.0), auxiliaries=None)
    standstill = iv.speed_mps <= 0.0
    engine_on = ~(standstill & e.stop_at_standstill)

    def shaft_for(sp: F64) -> Callable[[F64], F64]:
        def f(w: F64) -> F64:
            p, loss = alternator(alt, w, sp)
            return p + loss
        return f

    # pass 1: the alternator follows the load (brake lamps from the deceleration)
    loads1, _ = electric_loads(veh, pn, iv, iv.accel_mps2 < 0.0, engine_on)
    sp1 = np.where(engine_on, loads1, 0.0)
    fl1, engine1, cl = driveline(base, iv, shaft_for(sp1))
    w1 = np.where(engine1.on, engine1.speed_radps, 0.0)
    loads, aux = electric_loads(veh, pn, iv, fl1.wheel.torque_nm < 0.0, engine_on)
    cap1 = max_electric_power(alt, w1)
    budget = np.zeros(shape_of(cap1))
    if pn.mode == "braking_charge":
        br = fl1.brakes
        wheel_w = br.drive_torque_nm * fl1.wheel.speed_radps  # transmitted braking (< 0)
        crank_w = cl.torque_nm * cl.engine_speed_radps
        k = np.where((wheel_w < 0.0) & (crank_w < 0.0), crank_w / np.where(wheel_w < 0.0, wheel_w, -1.0), 0.0)
        # the braking that the engine's drag limit left to the friction brakes (a harder engine
        # braking on the driven axle lets the friction brakes on both axles off)
        t_w = fl1.wheel.torque_nm
        free_wheel_w = np.where(t_w < 0.0, np.maximum(br.drive_torque_nm - t_w, 0.0) * fl1.wheel.speed_radps, 0.0)
        brake = (free_wheel_w > 0.0) & ~cl.open & engine1.on
        p1, l1 = alternator(alt, w1, sp1)
        free_shaft = np.where(brake, p1 + l1 + np.clip(k, 0.0, 1.0) * free_wheel_w, 0.0)
        budget = np.where(brake, electric_for_shaft(alt, w1, free_shaft), 0.0)
    sp = set_points(pn, loads, cap1, budget, iv.dt_s)
    # pass 2: the set-points, then the battery takes the rest of the load
    fl, engine, _ = driveline(base, iv, shaft_for(sp))
    w = np.where(engine.on, engine.speed_radps, 0.0)
    p_el, alt_loss = alternator(alt, w, np.where(engine.on, sp, 0.0))
    loads = np.broadcast_to(loads, shape_of(p_el))
    bat = lv_battery(pn.battery, loads - p_el, iv.dt_s)
    flow = PowerNetFlow(mode=pn.mode, loads_w=loads, lumped_loads_w=np.broadcast_to(pn.loads_w, shape_of(p_el)),
                        set_point_w=np.broadcast_to(sp, shape_of(p_el)), alternator_electric_w=p_el,
                        alternator_loss_w=alt_loss, alternator_shaft_w=p_el + alt_loss, battery=bat)
    el_acc = np.broadcast_to(veh.accessories.electrical_power_w, shape_of(p_el))
    power = dict(fl.power_w)
    power["accessories"] = power["accessories"] + el_acc
    power["alternator"] = power["alternator"] + alt_loss
    power["unserved"] = power["unserved"] + bat.unserved_w
    power.update(aux_stage.audit_lines(aux))
    power["lv_loads"] = flow.lumped_loads_w
    power["lv_battery_internal"] = bat.internal_loss_w
    power["lv_battery_charge"] = -bat.chemical_power_w
    a = fl.accessories
    accessories = acc_stage.AccessoryFlow(load_w=a.load_w + el_acc, alternator_loss_w=alt_loss,
                                          shaft_power_w=a.shaft_power_w + flow.alternator_shaft_w,
                                          bus_power_w=a.bus_power_w)
    return replace(fl, power_w=power, accessories=accessories, power_net=flow,
                   auxiliaries=aux if aux is not None else fl.auxiliaries)


POWERTRAIN = Powertrain(
    name="conventional", evaluate=evaluate, summary=None,
    description="conventional: engine, clutch and gearbox (or torque converter and automatic gearbox, or a CVT)",
    requires=("engine", "gearbox"), allows=("power_net", "torque_converter"),
    electric_traction=False, fuelled=True, battery_only=False, engine_drives_wheels=True,
    strategies=(), stacks=lambda veh: True, compiled_totals=False,
    stages=("roadload", "wheel", "brakes", "driveline", "gearbox", "clutch", "engine", "accessories", "auxiliaries"),
    audit_lines=("aero", "rolling", "grade", "kinetic", "friction_brakes", "final_drive", "gearbox", "geared_inertia", "clutch_slip", "torque_converter",
                 "transmission_pump", "engine", "accessories", *aux_stage.LINES, "alternator", "lv_loads", "lv_battery_internal", "lv_battery_charge", "fuel",
                 "unserved"),
    # the idle and launch speeds enter a Python max(); the 12 V battery is stepped through time
    unstackable=("engine.idle_speed_radps", "engine.launch_speed_radps", "shift_map.min_time_in_gear_s"), unstackable_prefixes=("power_net.battery.",),
)
