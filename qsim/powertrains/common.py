"""What several powertrains share: the gear candidates, the electric traction side, the battery.

Sequencing only: every formula is in a stage (:mod:`qsim.stages`) or a battery model (:mod:`qsim.battery`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.battery.rint import BatteryFlow, SocPath, rint
from qsim.core.cycle import Intervals
from qsim.core.errors import OptionError
from qsim.core.select import take, with_fields
from qsim.core.shapes import ndim_of, shape_of
from qsim.core.vehicle import Vehicle, required
from qsim.kernels.compile import arrays
from qsim.stages import accessories as acc_stage
from qsim.stages import auxiliaries as aux_stage
from qsim.stages import brakes as brake_stage
from qsim.stages import gearbox as gearbox_stage
from qsim.stages import motor as motor_stage
from qsim.stages.driveline import GearFlow, GearStageParams, gear_stage, wheel_torque_limit
from qsim.stages.roadload import RoadLoad, RoadLoadParams, road_load
from qsim.stages.wheel import WheelFlow, wheel

F64 = NDArray[np.float64]
#: The per-gear parameters: gear ratio, road-load params, gearbox params.
GearParams = tuple[F64, RoadLoadParams, GearStageParams]


def battery_flow(veh: Vehicle, power_w: F64, dt_s: F64, soc_init: float | F64,
                 path: SocPath | None = None) -> BatteryFlow:
    """The vehicle's battery model (``rint``, ``rc`` or ``kibam``) for a terminal power demand
    (``path``: the Rint pack's SOC solution for it, when already solved; :func:`qsim.battery.rint.rint`)."""
    model = veh.battery_model
    if model is None:
        return rint(required(veh, veh.battery, "battery"), power_w, dt_s, soc_init, path=path)
    from qsim.battery.constant import ConstantEfficiencyParams, constant_efficiency
    from qsim.battery.kibam import KibamParams, kibam
    from qsim.battery.rc import RCParams, rc

    if isinstance(model, RCParams):
        return rc(model, power_w, dt_s, soc_init)
    if isinstance(model, KibamParams):
        return kibam(model, power_w, dt_s, soc_init)
    if isinstance(model, ConstantEfficiencyParams):
        return constant_efficiency(model, required(veh, veh.battery, "battery"), power_w, dt_s, soc_init)
    raise OptionError(f"unknown battery model {type(model).__name__}")


def friction_brakes_w(friction_loss_w: F64, bat: BatteryFlow) -> F64:
    """The friction brakes' power with the charge the pack did not accept at a limit
    (``rejected_w``, :mod:`qsim.battery.limits`): braked instead of regenerated."""
    rejected = getattr(bat, "rejected_w", 0.0)
    return friction_loss_w + rejected if np.any(rejected) else friction_loss_w


def candidates(veh: Vehicle, iv: Intervals, axis: bool = True) -> GearParams:
    """Per-gear parameters on a leading candidate axis: (gear ratios, road params, gearbox params).

    The candidate axis is axis 0 of every flow; the operating points keep their own shape
    (``(T,)`` for one vehicle, ``(N, T)`` or ``(1, T)`` for N design variants) behind it.
    ``axis=False`` (one gear only): the same parameters without that axis, so the flows come out
    in the operating points' shape and no gear has to be picked.
    """
    nd = ndim_of(iv.speed_mps) if axis else -1
    # remembered on the vehicle (immutable) per layout: the same for every run of it
    memo: dict[int, GearParams] = veh.memo.setdefault("candidates", {})
    got = memo.get(nd)
    if got is None:
        shape = (veh.gear_ratios.size,) + (1,) * nd if axis else ()
        ratio = veh.gear_ratios.reshape(shape)
        road = replace(veh.road, rotating_mass_kg=np.reshape(veh.road.rotating_mass_kg, shape))
        eff = veh.gearbox.efficiency
        gearbox = replace(veh.gearbox, efficiency=np.reshape(eff, shape)) if ndim_of(eff) else veh.gearbox
        got = memo[nd] = (ratio, road, gearbox)
    return got


def in_gear(veh: Vehicle, gear_index: NDArray[np.intp]) -> GearParams:
    """The per-gear parameters of :func:`candidates` in the gear used per interval (``gear_index``,
    known before the run: :func:`qsim.stages.gearbox.prescribed`), in the operating points' shape: one
    evaluation instead of one per gear. The same numbers in the same operations as the gear's row of
    the candidate pass, so the same bits."""
    ratio = veh.gear_ratios[gear_index]
    rot = veh.road.rotating_mass_kg
    road = with_fields(veh.road, rotating_mass_kg=np.asarray(rot)[gear_index]) if ndim_of(rot) else veh.road
    eff = np.asarray(veh.gearbox.efficiency)
    if eff.ndim and np.all(eff == eff.flat[0]):  # one efficiency for every gear: the same quotients
        gearbox = with_fields(veh.gearbox, efficiency=float(eff.flat[0]))
    else:
        gearbox = with_fields(veh.gearbox, efficiency=eff[gear_index]) if eff.ndim else veh.gearbox
    return ratio, road, gearbox


def gears(veh: Vehicle, iv: Intervals) -> tuple[NDArray[np.intp] | None, F64, RoadLoadParams, GearStageParams]:
    """(gear index known before the run or None, gear ratio, road params, gearbox params): the gear's
    parameters per interval when it is known (a gear column, a shift schedule, one gear), else every
    gear's on a leading candidate axis, to choose from after the run."""
    known = gearbox_stage.prescribed(veh, iv)
    if known is None:
        return (None, *candidates(veh, iv))
    if veh.gear_ratios.size == 1:
        return (known, *candidates(veh, iv, axis=False))
    return (known, *in_gear(veh, known))


def road_and_wheel(veh: Vehicle, road: RoadLoadParams, iv: Intervals) -> tuple[RoadLoad, WheelFlow]:
    rl = road_load(road, iv.speed_mps, iv.accel_mps2, iv.grade_rad, iv.wind_mps)
    return rl, wheel(veh.wheel, rl.total_force_n, iv.speed_mps)


def full_shape(veh: Vehicle, *arrays: ArrayLike) -> tuple[int, ...]:
    return np.broadcast_shapes((veh.gear_ratios.size,) + (1,) * (ndim_of(arrays[0]) - 1), *(shape_of(a) for a in arrays))


@dataclass(frozen=True)
class ElectricSide:
    """The electric traction side's flows (battery-electric and series hybrid) and its bus demand."""

    road: RoadLoad
    wheel: WheelFlow
    brakes: brake_stage.BrakeFlow
    final_drive: GearFlow
    gearbox: GearFlow
    motor: motor_stage.MotorFlow
    accessories: acc_stage.AccessoryFlow
    auxiliaries: aux_stage.AuxFlow | None
    gear: NDArray[np.int64]
    bus_power_w: F64


def electric_drive(veh: Vehicle, iv: Intervals) -> ElectricSide:
    """The electric traction side (battery-electric and series-hybrid): road load, wheel, brakes with
    regeneration, final drive, gearbox (gear chosen per interval), traction motor, electric
    accessories and auxiliaries, and the bus demand they put on the battery (and genset)."""
    m = required(veh, veh.motor, "motor")
    battery = required(veh, veh.battery, "battery")
    known, gear_ratio, road, gearbox = gears(veh, iv)  # known: None when the gears are candidates
    rl, wh = road_and_wheel(veh, road, iv)
    w_motor = wh.speed_radps * veh.final_drive_ratio * gear_ratio
    cells = motor_stage.locate(m, w_motor)  # (also the speeds gb.input_speed_radps has: the same products)
    t_max, t_min = motor_stage.torque_limits(m, w_motor, cells)
    charge_w = battery.max_charge_power_w + veh.accessories.electrical_power_w
    t_regen = arrays(motor_stage.regen_torque_limit(t_min, w_motor, veh.regen_max_torque_nm, charge_w))
    t_lim = wheel_torque_limit(veh.final_drive, veh.final_drive_ratio,
                               wheel_torque_limit(gearbox, gear_ratio, t_regen))
    br = brake_stage.split(veh.brakes, wh.torque_nm, wh.speed_radps, iv.speed_mps, t_lim)
    fd = gear_stage(veh.final_drive, veh.final_drive_ratio, br.drive_torque_nm, wh.speed_radps)
    gb = gear_stage(gearbox, gear_ratio, fd.input_torque_nm, fd.input_speed_radps)
    mf = motor_stage.motor(m, gb.input_torque_nm, gb.input_speed_radps, limits=(t_max, t_min), cells=cells)

    if known is None:
        shape = full_shape(veh, mf.elec_power_w, rl.total_force_n)
        infeasible = mf.over_torque | mf.over_power | mf.over_speed | wh.over_adhesion
        idx = gearbox_stage.choose(cost=mf.elec_power_w, infeasible=infeasible, shape=shape)
        rl, wh, br, fd, gb, mf = take((rl, wh, br, fd, gb, mf), idx, shape)
        gear = idx + 1
    else:
        a, b = shape_of(mf.elec_power_w), shape_of(rl.total_force_n)
        gear = np.broadcast_to(known + 1, a if a == b else np.broadcast_shapes(a, b))

    acc = acc_stage.electric(veh.accessories, iv.speed_mps)
    aux = aux_stage.evaluate(veh.auxiliaries, iv, wh.torque_nm < 0.0)  # HVAC, lighting, steering, other
    bus_w = mf.elec_power_w + acc.bus_power_w + aux_stage.bus_power(aux)
    return ElectricSide(road=rl, wheel=wh, brakes=br, final_drive=fd, gearbox=gb, motor=mf, accessories=acc,
                        auxiliaries=aux, gear=gear, bus_power_w=bus_w)
