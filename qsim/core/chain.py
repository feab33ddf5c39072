"""The backward chain: sequences the stages, contains no physics of its own.

``evaluate(vehicle, intervals, soc_init)`` runs wheel → final drive → gearbox → machine/engine →
bus → battery on whole-cycle arrays and returns a :class:`Flows` (every stage's flow, the
feasibility masks and the audit's power lines). Gear choice evaluates all gears at once on a leading
candidate axis and keeps one per interval (:mod:`qsim.core.select`); a gear known before the run (a gear
column, a shift schedule) is evaluated alone (:func:`in_gear`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from qsim.stages import accessories as acc_stage
from qsim.stages import auxiliaries as aux_stage
from qsim.stages import brakes as brake_stage
from qsim.stages import gearbox as gearbox_stage
from qsim.kernels import choice as kernels
from qsim.stages import motor as motor_stage
from qsim.battery.rint import BatteryFlow, rint
from qsim.core.cycle import Intervals
from qsim.stages.driveline import gear_stage, wheel_torque_limit
from qsim.core.errors import OptionError
from qsim.core.feasibility import Limits, limits_bev, limits_conventional
from qsim.stages.roadload import RoadLoad, road_load
from qsim.core.select import take, with_fields
from qsim.io.vehicle import Vehicle
from qsim.stages.wheel import WheelFlow, wheel

if TYPE_CHECKING:  # (the engine and clutch stages load with the first conventional run)
    from qsim.stages import clutch as clutch_stage
    from qsim.stages import engine as engine_stage

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Flows:
    """Everything a run computed, per interval (time on the last axis)."""

    intervals: Intervals
    road: RoadLoad
    wheel: WheelFlow
    brakes: brake_stage.BrakeFlow
    final_drive: Any
    gearbox: Any
    gear: NDArray[np.int64]
    accessories: acc_stage.AccessoryFlow
    limits: Limits
    power_w: dict[str, F64]
    motor: motor_stage.MotorFlow | None = None
    battery: BatteryFlow | None = None
    engine: engine_stage.EngineFlow | None = None
    clutch: clutch_stage.ClutchFlow | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    generator: motor_stage.MotorFlow | None = None  # series_hev: the genset's generator


def evaluate(vehicle: Vehicle, iv: Intervals, soc_init: float | F64 | None = None) -> Flows:
    """Run the backward chain for ``vehicle`` over the operating points ``iv``."""
    if vehicle.powertrain == "bev":
        return _bev(vehicle, iv, vehicle.soc_init if soc_init is None else soc_init)
    if vehicle.powertrain == "conventional":
        if getattr(vehicle, "power_net", None) is not None:  # alternator map, LV battery (qsim.powertrains.power_net)
            from qsim.powertrains.power_net import evaluate_conventional

            return evaluate_conventional(vehicle, iv, _conventional)
        return _conventional(vehicle, iv)
    if vehicle.powertrain == "series_hev":
        from qsim.powertrains.series_hev import evaluate_series

        return evaluate_series(vehicle, iv, soc_init)
    raise OptionError(f"powertrain {vehicle.powertrain!r} is not supported by this chain")


def battery_flow(veh: Vehicle, power_w: F64, dt_s: F64, soc_init, path=None) -> BatteryFlow:
    """The vehicle's battery model (``rint``, ``rc`` or ``kibam``) for a terminal power demand
    (``path``: the Rint pack's SOC solution for it, when already solved; :func:`qsim.battery.rint.rint`)."""
    model = veh.battery_model
    if model is None:
        return rint(veh.battery, power_w, dt_s, soc_init, path=path)
    from qsim.battery.kibam import KibamParams, kibam
    from qsim.battery.rc import RCParams, rc

    if isinstance(model, RCParams):
        return rc(model, power_w, dt_s, soc_init)
    if isinstance(model, KibamParams):
        return kibam(model, power_w, dt_s, soc_init)
    raise OptionError(f"unknown battery model {type(model).__name__}")


def candidates(veh: Vehicle, iv: Intervals, axis: bool = True):
    """Per-gear parameters on a leading candidate axis: (gear ratios, road params, gearbox params).

    The candidate axis is axis 0 of every flow; the operating points keep their own shape
    (``(T,)`` for one vehicle, ``(N, T)`` or ``(1, T)`` for N design variants) behind it.
    ``axis=False`` (one gear only): the same parameters without that axis, so the flows come out
    in the operating points' shape and no gear has to be picked.
    """
    nd = np.ndim(iv.speed_mps) if axis else -1
    # remembered on the vehicle (immutable) per layout: the same for every run of it
    memo = veh.__dict__.setdefault("_candidates", {})
    got = memo.get(nd)
    if got is None:
        shape = (veh.gear_ratios.size,) + (1,) * nd if axis else ()
        ratio = veh.gear_ratios.reshape(shape)
        road = replace(veh.road, rotating_mass_kg=np.reshape(veh.road.rotating_mass_kg, shape))
        eff = veh.gearbox.efficiency
        gearbox = replace(veh.gearbox, efficiency=np.reshape(eff, shape)) if np.ndim(eff) else veh.gearbox
        got = memo[nd] = (ratio, road, gearbox)
    return got


def in_gear(veh: Vehicle, gear_index: NDArray[np.intp]):
    """The per-gear parameters of :func:`candidates` in the gear used per interval (``gear_index``,
    known before the run: :func:`qsim.stages.gearbox.prescribed`), in the operating points' shape: one
    evaluation instead of one per gear. The same numbers in the same operations as the gear's row of
    the candidate pass, so the same bits."""
    ratio = veh.gear_ratios[gear_index]
    rot = veh.road.rotating_mass_kg
    road = with_fields(veh.road, rotating_mass_kg=np.asarray(rot)[gear_index]) if np.ndim(rot) else veh.road
    eff = np.asarray(veh.gearbox.efficiency)
    if eff.ndim and np.all(eff == eff.flat[0]):  # one efficiency for every gear: the same quotients
        gearbox = with_fields(veh.gearbox, efficiency=float(eff.flat[0]))
    else:
        gearbox = with_fields(veh.gearbox, efficiency=eff[gear_index]) if eff.ndim else veh.gearbox
    return ratio, road, gearbox


def _gears(veh: Vehicle, iv: Intervals):
    """(gear index known before the run or None, gear ratio, road params, gearbox params): the gear's
    parameters per interval when it is known (a gear column, a shift schedule, one gear), else every
    gear's on a leading candidate axis, to choose from after the run."""
    known = gearbox_stage.prescribed(veh, iv)
    if known is None:
        return (None, *candidates(veh, iv))
    if veh.gear_ratios.size == 1:
        return (known, *candidates(veh, iv, axis=False))
    return (known, *in_gear(veh, known))


def _road_and_wheel(veh: Vehicle, road, iv: Intervals) -> tuple[RoadLoad, WheelFlow]:
    rl = road_load(road, iv.speed_mps, iv.accel_mps2, iv.grade_rad, iv.wind_mps)
    return rl, wheel(veh.wheel, rl.total_force_n, iv.speed_mps)


def _full_shape(veh: Vehicle, *arrays) -> tuple[int, ...]:
    return np.broadcast_shapes((veh.gear_ratios.size,) + (1,) * (np.ndim(arrays[0]) - 1), *(np.shape(a) for a in arrays))


def electric_drive(veh: Vehicle, iv: Intervals) -> dict[str, Any]:
    """The electric traction side (battery-electric and series-hybrid): road load, wheel, brakes with
    regeneration, final drive, gearbox (gear chosen per interval), traction motor, electric
    accessories and auxiliaries, and the bus demand they put on the battery (and genset)."""
    m = veh.motor
    known, gear_ratio, road, gearbox = _gears(veh, iv)  # known: None when the gears are candidates
    rl, wh = _road_and_wheel(veh, road, iv)
    w_motor = wh.speed_radps * veh.final_drive_ratio * gear_ratio
    cells = motor_stage.locate(m, w_motor)  # (also the speeds gb.input_speed_radps has: the same products)
    t_max, t_min = motor_stage.torque_limits(m, w_motor, cells)
    # regeneration is limited by the machine, the brake settings and the battery's charge power
    # (plus what the accessories take from the bus; machine losses neglected, which is conservative)
    p_charge = veh.battery.max_charge_power_w + veh.accessories.electrical_power_w
    turning = w_motor > 0
    t_regen = np.maximum(np.maximum(t_min, -veh.regen_max_torque_nm),
                         np.where(turning, -p_charge / np.where(turning, w_motor, 1.0), 0.0))
    t_lim = wheel_torque_limit(veh.final_drive, veh.final_drive_ratio,
                               wheel_torque_limit(gearbox, gear_ratio, t_regen))
    br = brake_stage.split(veh.brakes, wh.torque_nm, wh.speed_radps, iv.speed_mps, t_lim)
    fd = gear_stage(veh.final_drive, veh.final_drive_ratio, br.drive_torque_nm, wh.speed_radps)
    gb = gear_stage(gearbox, gear_ratio, fd.input_torque_nm, fd.input_speed_radps)
    mf = motor_stage.motor(m, gb.input_torque_nm, gb.input_speed_radps, limits=(t_max, t_min), cells=cells)

    if known is None:
        shape = _full_shape(veh, mf.elec_power_w, rl.total_force_n)
        infeasible = mf.over_torque | mf.over_power | mf.over_speed | wh.over_adhesion
        idx = gearbox_stage.choose(cost=mf.elec_power_w, infeasible=infeasible, shape=shape)
        rl, wh, br, fd, gb, mf = take((rl, wh, br, fd, gb, mf), idx, shape)
        gear = idx + 1
    else:
        a, b = np.shape(mf.elec_power_w), np.shape(rl.total_force_n)
        gear = np.broadcast_to(known + 1, a if a == b else np.broadcast_shapes(a, b))

    acc = acc_stage.electric(veh.accessories, iv.speed_mps)
    aux = aux_stage.evaluate(veh.auxiliaries, iv, wh.torque_nm < 0.0)  # HVAC, lighting, steering, other
    bus_w = mf.elec_power_w + acc.bus_power_w + aux_stage.bus_power(aux)
    return {"road": rl, "wheel": wh, "brakes": br, "final_drive": fd, "gearbox": gb, "motor": mf,
            "accessories": acc, "auxiliaries": aux, "gear": gear, "bus_power_w": bus_w}


def _bev(veh: Vehicle, iv: Intervals, soc_init) -> Flows:
    side = electric_drive(veh, iv)
    rl, wh, br, fd, gb, mf = (side[k] for k in ("road", "wheel", "brakes", "final_drive", "gearbox", "motor"))
    acc, aux, bus_w = side["accessories"], side["auxiliaries"], side["bus_power_w"]
    bat = battery_flow(veh, bus_w, iv.dt_s, soc_init)
    limits = limits_bev(wh, mf, bat)
    power = {
        "aero": rl.aero_power_w, "rolling": rl.rolling_power_w, "grade": rl.grade_power_w,
        "kinetic": rl.inertia_power_w, "friction_brakes": br.friction_loss_w, "final_drive": fd.loss_w,
        "gearbox": gb.loss_w, "motor": mf.loss_w, "accessories": acc.load_w,
        "battery_internal": bat.internal_loss_w, "battery_coulombic": bat.coulombic_loss_w,
        "battery_stored": bat.stored_power_w, "unserved": bat.unserved_w,
    }
    if hasattr(bat, "polarisation_power_w"):
        power["battery_polarisation"] = bat.polarisation_power_w
    power.update(aux_stage.audit_lines(aux))
    if np.size(veh.gear_ratios) > 1:  # rotating parts behind a gearbox of several gears: their own line
        power["geared_inertia"] = rl.geared_inertia_power_w  # (qsim.stages.roadload; the kinetic line excludes them)
    return Flows(intervals=iv, road=rl, wheel=wh, brakes=br, final_drive=fd, gearbox=gb, gear=side["gear"],
                 accessories=acc, limits=limits, power_w=power, motor=mf, battery=bat,
                 extra={"auxiliaries": aux} if aux is not None else {})


def _conventional(veh: Vehicle, iv: Intervals, lv_shaft_w=None) -> Flows:
    """``lv_shaft_w(engine_speed_radps)``: a power net's alternator shaft power (qsim.powertrains.power_net), W."""
    from qsim.stages import clutch as clutch_stage
    from qsim.stages import engine as engine_stage

    e = veh.engine
    lv = (lambda w: 0.0) if lv_shaft_w is None else lv_shaft_w
    known, gear_ratio, road, gearbox = _gears(veh, iv)  # known: None when the gears are candidates
    if known is None and lv_shaft_w is None:  # min_fuel: the compiled choice, if on, fixes the gears first
        chooser = kernels.gear_chooser()
        chosen = None if chooser is None else chooser(veh, iv)
        if chosen is not None:
            known, (gear_ratio, road, gearbox) = chosen, in_gear(veh, chosen)
    rl, wh = _road_and_wheel(veh, road, iv)
    w_gb = wh.speed_radps * veh.final_drive_ratio * gear_ratio
    standstill = iv.speed_mps <= 0.0
    # engine braking: with the clutch closed the engine absorbs down to its closed-throttle drag
    # (less the accessory torque it still drives); the friction brakes take the rest. The clutch
    # is closed only where qsim.stages.clutch closes it: in gear and at or above the launch (idle) speed
    neutral = gearbox_stage.neutral(veh, iv)
    w_launch = e.idle_speed_radps if e.launch_speed_radps is None else e.launch_speed_radps
    closed = (w_gb >= max(e.idle_speed_radps, w_launch)) & ~neutral
    engine_on = ~(standstill & e.stop_at_standstill)
    acc = acc_stage.engine_driven(veh.accessories, engine_on)  # the same for every gear
    # auxiliary subsystems: fed through the alternator while the engine runs
    aux = aux_stage.switched(aux_stage.evaluate(veh.auxiliaries, iv, wh.torque_nm < 0.0), engine_on)
    aux_shaft_w, _ = aux_stage.engine_fed(aux, veh.accessories.alternator_efficiency)
    safe_w = np.where(closed, w_gb, 1.0)
    t_drag_gb = np.where(closed, engine_stage.drag_torque(e, w_gb)
                         - (acc.shaft_power_w + aux_shaft_w + lv(safe_w)) / safe_w, 0.0)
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
        shape = _full_shape(veh, ef.fuel_rate_gps, rl.total_force_n)
        stall = gearbox_stage.stall(cl, shape)  # below idle in a gear other than first
        infeasible = ef.over_torque | ef.over_speed | stall | wh.over_adhesion
        idx = gearbox_stage.choose(cost=ef.fuel_rate_gps + 1e-9 * ef.speed_radps, infeasible=infeasible,
                                   shape=shape)
        rl, wh, br, fd, gb, cl, ef, acc, aux = take((rl, wh, br, fd, gb, cl, ef, acc, aux), idx, shape)
    else:
        full = np.broadcast_shapes(np.shape(ef.fuel_rate_gps), np.shape(rl.total_force_n))
        idx = known if np.shape(known) == full else np.broadcast_to(known, full)
    stall = gearbox_stage.stalled(cl, idx)  # below idle in a gear other than first, in the gears kept
    _, aux_alternator_w = aux_stage.engine_fed(aux, veh.accessories.alternator_efficiency)
    # with the clutch open the wheels still turn the driveline: its losses are covered first by the
    # braking the friction brakes would otherwise do; a positive demand left over is unserved
    open_demand = np.where(cl.open, gb.input_torque_nm * gb.input_speed_radps, 0.0)
    covered = np.minimum(np.maximum(open_demand, 0.0), br.friction_loss_w)
    friction = br.friction_loss_w - covered
    unserved = np.maximum(open_demand, 0.0) - covered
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
                 power_w=power, engine=ef, clutch=cl, extra={"auxiliaries": aux} if aux is not None else {})
