"""Continuously variable transmission: a ratio per interval within a range, and its efficiency.

The ratio range ``[i_min, i_max]`` is represented by a fine geometric grid of candidate ratios (the
gear candidates of :mod:`qsim.stages.gearbox`; ``ratio_steps`` of them, a step of
``(i_max/i_min)^(1/(n−1))``, 4.7 % for the default 41 steps over 0.4–2.5), so the ratio is chosen
per interval by the same machinery as a stepped box's gear:

* ``min_fuel`` — on the engine's optimal line: the feasible ratio of least fuel per interval;
* ``schedule`` — an engine-speed schedule over vehicle speed, ``ω_e(v)`` (linear between its points):
  the grid ratio nearest (in log) to ``ω_e(v)·r/(v·i_fd)``, clipped to the range (at a stop: ``i_max``).

Efficiency: a constant, or a map over ratio × gearbox input torque (``|T_o|/i``, the torque the
belt or chain carries), bilinear between its points and held at its edges; power flowing back
(engine braking) takes the same efficiency (``T_i = T_o·η/i``, :mod:`qsim.stages.driveline`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qsim.core.maps import Map2D

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class CvtParams:
    efficiency_map: Map2D | None = None  # efficiency over ratio × input torque (None: the gearbox's constant)
    schedule_speeds_mps: F64 | None = None  # schedule: vehicle speeds …
    schedule_engine_speeds_radps: F64 | None = None  # … and the engine speeds there


def ratio_grid(ratio_min: float, ratio_max: float, steps: int) -> F64:
    """The candidate ratios, highest first (like a stepped box's first gear)."""
    return np.geomspace(ratio_max, ratio_min, steps)


def schedule_index(p: CvtParams, ratios: F64, speed_mps: F64, wheel_radius_m: float,
                   final_drive_ratio: float) -> NDArray[np.intp]:
    """The index of the grid ratio nearest (in log) to the schedule's ratio per interval."""
    assert p.schedule_speeds_mps is not None and p.schedule_engine_speeds_radps is not None
    v = np.asarray(speed_mps, dtype=float)
    w_e = np.interp(v, p.schedule_speeds_mps, p.schedule_engine_speeds_radps)
    with np.errstate(divide="ignore"):
        target = np.where(v > 0.0, w_e * wheel_radius_m / (np.where(v > 0.0, v, 1.0) * final_drive_ratio), np.inf)
    target = np.clip(target, ratios[-1], ratios[0])
    log_r = np.log(ratios).reshape((-1,) + (1,) * v.ndim)
    index: NDArray[np.intp] = np.argmin(np.abs(log_r - np.log(target)), axis=0)
    return index


def efficiency(p: CvtParams, ratio: F64 | float, output_torque_nm: F64) -> F64:
    """The CVT's efficiency at each candidate ratio and the torque it carries (``|T_o|/i``)."""
    assert p.efficiency_map is not None
    r = np.asarray(ratio, dtype=float)
    t_in = np.abs(np.asarray(output_torque_nm, dtype=float)) / r
    shape = np.broadcast_shapes(r.shape, t_in.shape)
    return p.efficiency_map(np.broadcast_to(r, shape), np.broadcast_to(t_in, shape))
