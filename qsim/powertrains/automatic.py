"""An automatic gearbox in the conventional chain: the shift map's gears, the lock-up schedule, and
the torque converter with the hydraulic pump in place of the clutch; a CVT's ratio schedule and
efficiency.

Sequencing only: the physics is in :mod:`qsim.stages.converter` and :mod:`qsim.stages.shift_map`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Intervals
from qsim.core.select import with_fields
from qsim.core.vehicle import Vehicle, required
from qsim.kernels import choice as kernels
from qsim.kernels.compile import arrays, masks
from qsim.powertrains.common import candidates
from qsim.stages import converter as tc
from qsim.stages import cvt as cvt_stage_module
from qsim.stages import shift_map as sm
from qsim.stages.clutch import ClutchFlow
from qsim.stages.converter import AutomaticParams, ConverterFlow
from qsim.stages.cvt import CvtParams
from qsim.stages.driveline import GearStageParams
from qsim.stages.roadload import road_load
from qsim.stages.wheel import wheel

F64 = NDArray[np.float64]


def demand(veh: Vehicle, iv: Intervals) -> F64:
    """The accelerator demand in every gear, ``(G, …, T)`` (:func:`qsim.stages.shift_map.demand_fraction`):
    the wheel power of the road load in that gear (its rotating inertia included), over the constant
    efficiencies of final drive and gear (a loss map's losses are left out), over the engine's
    full-load power at the speed the gear gives it (between idle and the maximum speed)."""
    e = required(veh, veh.engine, "engine")
    ratios, road, gearbox = candidates(veh, iv)
    rl = road_load(road, iv.speed_mps, iv.accel_mps2, iv.grade_rad, iv.wind_mps)
    wh = wheel(veh.wheel, rl.total_force_n, iv.speed_mps)
    w = np.clip(wh.speed_radps * veh.final_drive_ratio * ratios, e.idle_speed_radps, e.max_speed_radps)
    full = e.max_torque(w) * e.torque_scale * w
    eta = np.asarray(veh.final_drive.efficiency) * np.asarray(gearbox.efficiency)
    return sm.demand_fraction(wh.torque_nm * wh.speed_radps / eta, full)


def shift_gears(veh: Vehicle, iv: Intervals) -> tuple[NDArray[np.intp], F64]:
    """The shift map's gear index per interval (:func:`qsim.stages.shift_map.gears`) and the demand in
    that gear."""
    p = required(veh, veh.shift_map, "gearbox.shift_map")
    d = demand(veh, iv)
    gear = sm.gears(p, iv.speed_mps, iv.dt_s, d, veh.gear_ratios.size, kernels.shift_sequencer())
    full = np.broadcast_shapes(np.shape(gear), np.shape(d)[1:])
    return gear, np.take_along_axis(np.broadcast_to(d, (d.shape[0],) + full), np.broadcast_to(gear, full)[None], 0)[0]


def cvt_schedule(veh: Vehicle, iv: Intervals) -> NDArray[np.intp]:
    """A CVT's ratio index per interval from its engine-speed schedule (:func:`qsim.stages.cvt.schedule_index`)."""
    p = required(veh, veh.cvt, "gearbox (cvt)")
    return cvt_stage_module.schedule_index(p, veh.gear_ratios, iv.speed_mps, float(veh.wheel.radius_m),
                                           float(veh.final_drive_ratio))


def cvt_stage(p: CvtParams, gearbox: GearStageParams, ratio: F64, output_torque_nm: F64) -> GearStageParams:
    """The gearbox stage with the CVT's efficiency at each ratio and the torque it carries."""
    return with_fields(gearbox, efficiency=cvt_stage_module.efficiency(p, ratio, output_torque_nm))


def gear_index(veh: Vehicle, iv: Intervals, known: NDArray[np.intp] | None) -> NDArray[np.intp]:
    """The gear index per interval, or every gear's on the leading candidate axis (``known`` None)."""
    if known is not None:
        return known
    return np.arange(veh.gear_ratios.size).reshape((-1,) + (1,) * np.ndim(iv.speed_mps))


def oil_pump(a: AutomaticParams, on: NDArray[np.bool_]) -> Callable[[F64], F64]:
    """The hydraulic pump's power (W) at the engine speed ``w`` (:func:`qsim.stages.converter.pump_loss`)."""
    def power(w: F64) -> F64:
        return arrays(tc.pump_loss(w, a.pump_c0_w, a.pump_c1_wspradps, a.pump_c2_ws2prad2, on))
    return power


def locked(a: AutomaticParams, gear_index: NDArray[np.intp], iv: Intervals, turbine_speed_radps: F64,
           idle_speed_radps: float) -> NDArray[np.bool_]:
    """Where the lock-up clutch is engaged (:func:`qsim.stages.converter.locks`)."""
    return masks(tc.locks(gear_index, iv.speed_mps, turbine_speed_radps, a.lockup_min_gear, a.lockup_min_speed_mps,
                          idle_speed_radps))


def couple(veh: Vehicle, a: AutomaticParams, iv: Intervals, gearbox_torque_nm: F64, gearbox_speed_radps: F64,
           lock: NDArray[np.bool_], neutral: NDArray[np.bool_]) -> tuple[ClutchFlow, ConverterFlow]:
    """The converter between engine and gearbox, and its pump (with the hydraulic pump's power), as
    the clutch-like flow the rest of the chain reads (engine speed, torque the engine gives, decoupled
    where the clutch would be open) and the converter's own flow."""
    e = required(veh, veh.engine, "engine")
    idle = e.idle_speed_radps
    standstill = iv.speed_mps <= 0.0
    stop = standstill & (a.neutral_at_stop or e.stop_at_standstill)
    decoupled = neutral | stop
    lock = lock & ~decoupled
    slip = (arrays(tc.slip_in_band(lock, iv.speed_mps, a.slip_band_mps, a.slip_radps))
            if np.any(np.asarray(a.slip_radps) > 0) else 0.0)
    cf = tc.converter(a.curves, gearbox_torque_nm, gearbox_speed_radps, idle, lock, decoupled, slip, a.k_scale)
    pump = np.broadcast_to(oil_pump(a, ~(standstill & e.stop_at_standstill))(cf.pump_speed_radps),
                           np.shape(cf.pump_speed_radps))
    cf = with_fields(cf, oil_pump_w=pump)
    shape = np.shape(cf.pump_speed_radps)
    no = np.zeros(shape, dtype=bool)
    unmet = np.where(neutral & (gearbox_torque_nm > 0.0), gearbox_torque_nm, 0.0)
    cl = ClutchFlow(engine_speed_radps=cf.pump_speed_radps, torque_nm=cf.pump_torque_nm, slip_loss_w=np.zeros(shape),
                    open=np.broadcast_to(decoupled, shape), slipping=no, unmet_torque_nm=np.broadcast_to(unmet, shape))
    return cl, cf

