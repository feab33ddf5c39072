"""Forward mode's stages: the backward chain's stages inverted, from a driver's command to wheel forces.

The same stage functions as the backward chain (:mod:`qsim.stages`), solved for the other unknown:
the wheel torque of a motor torque, the motor torque of an electric power, the regeneration limit.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.errors import OptionError
from qsim.core.solve import solve_increasing
from qsim.io.vehicle import Vehicle
from qsim.powertrains import registry
from qsim.stages import auxiliaries as aux_stage
from qsim.stages.brakes import split as brake_split
from qsim.stages.driveline import gear_stage, wheel_torque_limit
from qsim.stages.motor import loss_power, regen_torque_limit, torque_limits
from qsim.stages.roadload import road_load
from qsim.stages.wheel import wheel

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Stages:
    """The vehicle's stage parameters for a forward run (first gear)."""

    veh: Vehicle
    road: Any
    gearbox: Any
    gear_ratio: float
    m_eff_kg: float
    radius_m: float
    const_load_w: float  # constant electric loads (accessories + auxiliaries on a straight road)
    ideal_driveline: bool = False  # constant efficiencies, no spin loss: inverted in closed form


def stages_of(veh: Vehicle) -> Stages:
    if not registry.of(veh).battery_only or veh.motor is None or veh.battery is None:
        raise OptionError(f"forward mode needs an electric vehicle (got powertrain {veh.powertrain!r})",
                          fix="give a 'bev' vehicle with a [motor] and a [battery]")
    m_rot = float(np.ravel(veh.road.rotating_mass_kg)[0])
    road = replace(veh.road, rotating_mass_kg=m_rot)
    eff = veh.gearbox.efficiency
    gearbox = replace(veh.gearbox, efficiency=float(np.ravel(eff)[0])) if np.ndim(eff) else veh.gearbox
    one = SimpleNamespace(speed_mps=np.array([10.0]), dt_s=np.array([1.0]), time_s=np.array([1.0]), extra={})
    aux = aux_stage.evaluate(veh.auxiliaries, one, np.zeros(1, dtype=bool))
    const = float(veh.accessories.electrical_power_w + veh.accessories.mechanical_power_w
                  + np.ravel(aux_stage.bus_power(aux))[0])
    return Stages(veh=veh, road=road, gearbox=gearbox, gear_ratio=float(veh.gear_ratios[0]),
                   m_eff_kg=float(road.mass_kg + m_rot), radius_m=float(veh.wheel.radius_m), const_load_w=const,
                   ideal_driveline=ideal_driveline(veh.final_drive, gearbox))


def input_torque(c: Stages, wheel_torque_nm: F64, wheel_speed_radps: F64) -> F64:
    """Machine torque for a wheel torque: backward through final drive and gearbox."""
    veh = c.veh
    fd = gear_stage(veh.final_drive, veh.final_drive_ratio, wheel_torque_nm, wheel_speed_radps)
    gb = gear_stage(c.gearbox, c.gear_ratio, fd.input_torque_nm, fd.input_speed_radps)
    return gb.input_torque_nm


def ideal_driveline(*stages) -> bool:
    """Constant efficiencies and no spin loss: the driveline inverts exactly in closed form."""
    return all(st.loss_map is None and not np.any(st.spin_loss_w) for st in stages)


def wheel_torque(c: Stages, motor_torque_nm: F64, wheel_speed_radps: F64, newton: int = 2) -> F64:
    """Wheel torque for a machine torque: :func:`input_torque` inverted by Newton steps (slope
    ``1/(i·η)``; the first guess is exact for constant efficiencies without spin loss)."""
    veh = c.veh
    guess = wheel_torque_limit(veh.final_drive, veh.final_drive_ratio,
                               wheel_torque_limit(c.gearbox, c.gear_ratio, motor_torque_nm))
    if c.ideal_driveline:
        return guess
    for _ in range(newton):
        residual = motor_torque_nm - input_torque(c, guess, wheel_speed_radps)
        guess = guess + wheel_torque_limit(veh.final_drive, veh.final_drive_ratio,
                                           wheel_torque_limit(c.gearbox, c.gear_ratio, residual))
    return guess


def elec_power(motor, speed_radps: F64, torque_nm: F64) -> F64:
    """Electric power the machine draws, ``T·ω + P_loss(ω, T)``."""
    return torque_nm * speed_radps + loss_power(motor, speed_radps, torque_nm)


def coast_torque(motor, speed_radps: F64, t_min: F64, iters: int = 12) -> F64:
    """Shaft torque of the machine with its controller off (no electric power): ``T·ω + P_loss = 0``.

    Newton steps from ``T = 0`` downwards (finite-difference slope). ``T·ω + P_loss`` is convex in
    ``T`` near its minimum, so they converge to the root on its increasing side — the one that
    bounds the motoring range (``−K·I₀`` for the DC model); 0 at standstill.
    """
    w = np.asarray(speed_radps, dtype=float)
    t = np.zeros_like(w)
    active = w > 0
    for _ in range(iters):
        h = 1e-6 * (1.0 + np.abs(t))
        pair = elec_power(motor, np.stack((w, w)), np.stack((t, t + h)))
        f, slope = pair[0], (pair[1] - pair[0]) / h
        step = np.where(active & (slope > 0), f / np.where(slope > 0, slope, 1.0), 0.0)
        t = np.maximum(t - step, t_min)
        active &= np.abs(step) > 1e-9 * (1.0 + np.abs(t))
        if not active.any():
            break
    return np.where(w > 0, np.minimum(t, 0.0), 0.0)


def regen_limit(c: Stages, motor_speed_radps: F64, t_min: F64) -> F64:
    """Wheel torque the powertrain may recover (the backward chain's limit, :func:`qsim.stages.motor.regen_torque_limit`)."""
    veh = c.veh
    w = motor_speed_radps
    t_regen = regen_torque_limit(t_min, w, veh.regen_max_torque_nm,
                                 veh.battery.max_charge_power_w + veh.accessories.electrical_power_w)
    return wheel_torque_limit(veh.final_drive, veh.final_drive_ratio,
                              wheel_torque_limit(c.gearbox, c.gear_ratio, t_regen))


def forces(c: Stages, kind: str, value: F64, v: F64, grade_rad: float, wind_mps: float, step_m: float,
            max_speed_mps: float = np.inf):
    """Acceleration, machine torque/speed, electric power, wheel force and friction-brake power at
    speeds ``v`` (one value per variant) on one step. With ``max_speed_mps`` the driver of a
    torque/power/duty strategy brakes (as the speed strategy does) wherever the strategy would
    exceed that speed."""
    if kind != "speed" and np.isfinite(max_speed_mps):
        free = forces(c, kind, value, v, grade_rad, wind_mps, step_m)
        held = forces(c, "speed", np.full_like(value, max_speed_mps), v, grade_rad, wind_mps, step_m)
        cap = held[0] < free[0]
        return tuple(np.where(cap, h, f) for h, f in zip(held, free))
    veh, motor = c.veh, c.veh.motor
    # evaluated as moving even at the instant of starting: road_load sets rolling resistance to 0 at
    # rest and a DC machine's no-load current switches on with rotation — jumps at v = 0 that the
    # integrator would otherwise step over at a standing start
    v = np.maximum(v, 1e-9)
    rl = road_load(c.road, v, 0.0, grade_rad, wind_mps)
    f_res = rl.total_force_n
    w_w = v / c.radius_m
    w_m = w_w * veh.final_drive_ratio * c.gear_ratio
    t_max, t_min = torque_limits(motor, w_m)
    friction_w = np.zeros_like(v)
    if kind == "speed":
        a_req = (value * value - v * v) / (2.0 * step_m)
        wh = wheel(veh.wheel, f_res + c.m_eff_kg * a_req, v)
        br = brake_split(veh.brakes, wh.torque_nm, wh.speed_radps, v, regen_limit(c, w_m, t_min))
        t_m = input_torque(c, br.drive_torque_nm, w_w)
        over = (t_m > t_max) & (wh.torque_nm > 0.0)  # traction beyond the envelope (braking is split)
        t_w = wh.torque_nm
        if over.any():
            t_m = np.where(over, t_max, t_m)
            t_w = np.where(over, wheel_torque(c, t_max, w_w), t_w)
        friction_w = np.where(over, 0.0, br.friction_loss_w)
    else:
        if kind == "torque":
            t_cmd = np.broadcast_to(value, v.shape)
        elif kind == "duty":
            if motor.model != "dc":
                raise OptionError(f"the duty strategy needs a DC-machine motor (motor.model = 'dc'; got {motor.model!r})",
                                  fix="use the torque, power or speed strategy")
            t_cmd = torque_limits(replace(motor, supply_voltage_v=value * motor.supply_voltage_v), w_m)[0]
        else:
            t_cmd = None
        # the controller off: only where the command (or the envelope) falls to zero or below
        if kind == "power" or bool(np.any(np.minimum(t_cmd, t_max) <= 0.0)):
            t_coast = coast_torque(motor, w_m, t_min)
        else:
            t_coast = np.full_like(v, -np.inf)
        t_max = np.maximum(t_max, t_coast)
        if kind == "power":
            t_cmd = solve_increasing(lambda x: elec_power(motor, w_m, x), value - c.const_load_w, t_coast, t_max)
        t_m = np.clip(t_cmd, t_coast, t_max)
        t_w = wheel_torque(c, t_m, w_w)
    f_w = t_w / c.radius_m
    if veh.wheel.adhesion_coefficient is not None:  # traction control: the machine torque is cut back
        lim = wheel(veh.wheel, f_w, v).adhesion_limit_n
        slip = f_w > lim
        f_w = np.where(slip, lim, f_w)
        t_m = np.where(slip, input_torque(c, lim * c.radius_m, w_w), t_m)
    p_el = elec_power(motor, w_m, t_m)
    return (f_w - f_res) / c.m_eff_kg, t_m, w_m, p_el, f_w, friction_w
