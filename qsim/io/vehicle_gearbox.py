"""The gearbox parts of a vehicle file built into their parameters: a CVT's ratio grid, an automatic's
torque converter and pump, a shift map's lines (the rest of the vehicle: :mod:`qsim.io.vehicle`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from qsim.core.errors import VehicleError
from qsim.io import map_files, schema


def cvt(gb: schema.Gearbox, base: Path):  # -> (ratios, CvtParams)
    from qsim.stages.cvt import CvtParams, ratio_grid

    assert gb.ratio_min is not None and gb.ratio_max is not None  # (the schema requires them for a CVT)
    eff_map = None
    if gb.efficiency_map:
        p, m = map_files.file_ref(gb.efficiency_map, base, "gearbox.efficiency_map")
        eff_map = map_files.cvt_efficiency(p, m)
    v = np.asarray(gb.schedule_speeds_mps, dtype=float) if gb.schedule_speeds_mps else None
    w = np.asarray(gb.schedule_engine_speeds_radps, dtype=float) if gb.schedule_engine_speeds_radps else None
    return ratio_grid(gb.ratio_min, gb.ratio_max, gb.ratio_steps), CvtParams(
        efficiency_map=eff_map, schedule_speeds_mps=v, schedule_engine_speeds_radps=w)


def automatic(t: schema.TorqueConverter, gb: schema.Gearbox | None, base: Path):  # -> AutomaticParams
    from qsim.stages.converter import AutomaticParams

    p, m = map_files.file_ref(t.curve, base, "torque_converter.curve")
    curves = map_files.converter_curves(p, m)
    gear, speed = float(t.lockup_min_gear), float(t.lockup_min_speed_mps)
    if t.lockup == "always":
        gear, speed = 1.0, 0.0
    elif t.lockup == "never":
        speed = float("inf")
    return AutomaticParams(curves=curves, k_scale=t.k_factor_scale, lockup_min_gear=gear, lockup_min_speed_mps=speed,
                           slip_band_mps=t.slip_band_mps, slip_radps=t.slip_radps, neutral_at_stop=t.neutral_at_stop,
                           pump_c0_w=gb.pump_loss_w if gb else 0.0, pump_c1_wspradps=gb.pump_loss_w_per_radps if gb else 0.0,
                           pump_c2_ws2prad2=gb.pump_loss_w_per_radps2 if gb else 0.0)


def shift_map(gb: schema.Gearbox, ratios: np.ndarray, final_drive_ratio: float, radius_m: float):  # -> ShiftMapParams
    from qsim.stages.shift_map import ShiftMapParams, crossing, lines_from_engine_speeds

    s = gb.shift_map
    assert s is not None  # (the schema requires it with shift = 'shift_map')
    if s.upshift_speeds_mps is not None and s.downshift_speeds_mps is not None:
        up, down = np.asarray(s.upshift_speeds_mps, dtype=float), np.asarray(s.downshift_speeds_mps, dtype=float)
        keys = "gearbox.shift_map.upshift_speeds_mps / downshift_speeds_mps"
    else:
        up, down = lines_from_engine_speeds(np.asarray(s.upshift_engine_speeds_radps, dtype=float),
                                            np.asarray(s.downshift_engine_speeds_radps, dtype=float), ratios,
                                            final_drive_ratio, radius_m)
        keys = "gearbox.shift_map.upshift_engine_speeds_radps / downshift_engine_speeds_radps"
    why = crossing(up, down)
    if why is not None:
        raise VehicleError(f"{keys}: {why}",
                           fix="keep every downshift line below its upshift line and the lines of higher gears higher")
    return ShiftMapParams(demand=np.asarray(s.demand_fractions, dtype=float), upshift_speeds_mps=up,
                          downshift_speeds_mps=down, min_time_in_gear_s=s.min_time_in_gear_s, speed_scale=s.speed_scale)
