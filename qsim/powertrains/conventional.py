"""Conventional car (``powertrain = "conventional"``): engine, clutch and a manual gearbox.

The gear comes from the cycle's gear column, a shift schedule, or (``shift = "min_fuel"``) the
feasible gear of least fuel per interval, chosen after evaluating every gear on a leading candidate
axis (or by the compiled chooser, :func:`qsim.kernels.choice.gear_chooser`).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Intervals
from qsim.core.feasibility import limits_conventional
from qsim.core.flows import Flows
from qsim.core.select import take
from qsim.core.vehicle import Vehicle
from qsim.kernels import choice as kernels
from qsim.powertrains.common import full_shape, gears, in_gear, road_and_wheel
from qsim.powertrains.registry import Powertrain
from qsim.stages import accessories as acc_stage
from qsim.stages import auxiliaries as aux_stage
from qsim.stages import brakes as brake_stage
from qsim.stages import clutch as clutch_stage
from qsim.stages import engine as engine_stage
from qsim.stages import gearbox as gearbox_stage
from qsim.stages.driveline import gear_stage, wheel_torque_limit

F64 = NDArray[np.float64]


def evaluate(veh: Vehicle, iv: Intervals, soc_init: float | F64 | None = None) -> Flows:
    """Wheel → final drive → gearbox → clutch → engine (+ accessories, alternator); with a
    ``[power_net]``, the alternator map and the low-voltage battery (:mod:`qsim.powertrains.power_net`)."""
    if veh.power_net is not None:
        from qsim.powertrains.power_net import evaluate_conventional

        return evaluate_conventional(veh, iv, driveline)
    return driveline(veh, iv)


def driveline(veh: Vehicle, iv: Intervals, lv_shaft_w: Callable[[F64], F64] | None = None) -> Flows:
    """The conventional chain; ``lv_shaft_w(engine_speed_radps)``: a power net's alternator shaft power, W."""
    e = veh.engine
    lv = (lambda w: 0.0) if lv_shaft_w is None else lv_shaft_w
    known, gear_ratio, road, gearbox = gears(veh, iv)  # known: None when the gears are candidates
    if known is None and lv_shaft_w is None:  # min_fuel: the compiled choice, if on, fixes the gears first
        chooser = kernels.gear_chooser()
        chosen = None if chooser is None else chooser(veh, iv)
        if chosen is not None:
            known, (gear_ratio, road, gearbox) = chosen, in_gear(veh, chosen)
    rl, wh = road_and_wheel(veh, road, iv)
    w_gb = wh.speed_radps * veh.final_drive_ratio * gear_ratio
    standstill = iv.speed_mps <= 0.0
    # engine braking where the clutch is closed, down to the engine's drag; the friction brakes take the rest
    neutral = gearbox_stage.neutral(veh, iv)
    closed = clutch_stage.closes(w_gb, neutral, e.idle_speed_radps, e.launch_speed_radps)
    engine_on = ~(standstill & e.stop_at_standstill)
    acc = acc_stage.engine_driven(veh.accessories, engine_on)  # the same for every gear
    # auxiliary subsystems: fed through the alternator while the engine runs
    aux = aux_stage.switched(aux_stage.evaluate(veh.auxiliaries, iv, wh.torque_nm < 0.0), engine_on)
    aux_shaft_w, _ = aux_stage.engine_fed(aux, veh.accessories.alternator_efficiency)
    t_drag_gb = engine_stage.braking_torque(e, w_gb, closed, lambda w: acc.shaft_power_w + aux_shaft_w + lv(w))
    t_lim = wheel_torque_limit(veh.final_drive, veh.final_drive_ratio,
                               wheel_torque_limit(gearbox, gear_ratio, np.minimum(t_drag_gb, 0.0)))
    br = brake_stage.split(veh.brakes, wh.torque_nm, wh.speed_radps, iv.speed_mps, t_lim)
    fd = gear_stage(veh.final_drive, veh.final_drive_ratio, br.drive_torque_nm, wh.speed_radps)
    gb = gear_stage(gearbox, gear_ratio, fd.input_torque_nm, fd.input_speed_radps)
    cl = clutch_stage.clutch(gb.input_torque_nm, gb.input_speed_radps, neutral, e.idle_speed_radps,
                             e.launch_speed_radps)
    t_engine = cl.torque_nm + (acc.shaft_power_w + aux_shaft_w + lv(cl.engine_speed_radps)) / cl.engine_speed_radps
    ef = engine_stage.engine(e, t_engine, cl.engine_speed_radps, cl.open, standstill)

    if known is None:  # every gear evaluated: keep the feasible one of least fuel per interval
        shape = full_shape(veh, ef.fuel_rate_gps, rl.total_force_n)
        stall = gearbox_stage.stall(cl, shape)  # below idle in a gear other than first
        infeasible = ef.over_torque | ef.over_speed | stall | wh.over_adhesion
        idx = gearbox_stage.choose(cost=gearbox_stage.fuel_cost(ef.fuel_rate_gps, ef.speed_radps),
                                   infeasible=infeasible, shape=shape)
        rl, wh, br, fd, gb, cl, ef, acc, aux = take((rl, wh, br, fd, gb, cl, ef, acc, aux), idx, shape)
    else:
        full = np.broadcast_shapes(np.shape(ef.fuel_rate_gps), np.shape(rl.total_force_n))
        idx = known if np.shape(known) == full else np.broadcast_to(known, full)
    stall = gearbox_stage.stalled(cl, idx)  # below idle in a gear other than first, in the gears kept
    _, aux_alternator_w = aux_stage.engine_fed(aux, veh.accessories.alternator_efficiency)
    friction, unserved = clutch_stage.open_driveline(cl.open, gb.input_torque_nm, gb.input_speed_radps,
                                                     br.friction_loss_w)
    limits = limits_conventional(wh, ef, cl, stall, unserved)
    power = {
        "aero": rl.aero_power_w, "rolling": rl.rolling_power_w, "grade": rl.grade_power_w,
        "kinetic": rl.inertia_power_w, "friction_brakes": friction, "final_drive": fd.loss_w,
        "gearbox": gb.loss_w, "geared_inertia": rl.geared_inertia_power_w, "clutch_slip": cl.slip_loss_w, "engine": ef.loss_w, "accessories": acc.load_w,
        "alternator": acc.alternator_loss_w + aux_alternator_w, "fuel": ef.fuel_power_w, "unserved": unserved,
    }
    power.update(aux_stage.audit_lines(aux))
    return Flows(intervals=iv, road=rl, wheel=wh, brakes=br, final_drive=fd, gearbox=gb,
                 gear=np.where(gearbox_stage.neutral(veh, iv), 0, idx + 1), accessories=acc, limits=limits,
                 power_w=power, engine=ef, clutch=cl, auxiliaries=aux)


POWERTRAIN = Powertrain(
    name="conventional", evaluate=evaluate, summary=None,
    description="conventional: engine, clutch and gearbox",
    requires=("engine", "gearbox"), allows=("power_net",),
    electric_traction=False, fuelled=True, battery_only=False, engine_drives_wheels=True,
    strategies=(), stacks=lambda veh: True, compiled_totals=False,
)
