"""Braking: the split of a braking torque between regeneration and the friction brakes.

A braking wheel torque ``T_w < 0`` is shared by axle: the driven axle takes ``s_regen·T_w`` (the
braking share of the driven axle, set by the brake balance), which the powertrain may recover up to
its own limit ``T_lim ≤ 0`` (machine generating envelope, regeneration power and torque limits mapped
to the wheel). Below ``v_min`` no energy is recovered. The friction brakes take the rest::

    T_drive = max(s·T_w, T_lim)     (v ≥ v_min)     T_fric = T_w - T_drive ≤ 0
    P_fric  = -T_fric·ω_w ≥ 0

Traction (``T_w ≥ 0``) passes unchanged.

A conventional car's engine braking is split with :data:`ENGINE_BRAKING` (share 1, from standstill
on): its limit ``T_lim`` is the wheel torque at which the engine sits at its closed-throttle drag less
the shaft loads, the driveline's losses (efficiency, spin) covered first, so the friction brakes
act only where the engine is at its drag (fuel cut off) or declutched (idling).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qsim.kernels.compile import BoolOrArray, FloatOrArray, arrays, formula, maximum, select

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class BrakeParams:
    regen_share: float | F64 = 1.0  # share of the braking torque on the driven axle
    regen_min_speed_mps: float = 0.0


@dataclass(frozen=True)
class BrakeFlow:
    drive_torque_nm: F64  # torque left for the powertrain at the wheel
    friction_torque_nm: F64  # ≤ 0
    friction_loss_w: F64  # ≥ 0


#: the split of a conventional car's braking: the engine's closed-throttle drag is not blended by the
#: brake balance (it brakes the driven axle whenever the clutch is closed, at any speed), so the
#: driveline takes the whole braking torque down to its limit and the friction brakes the rest
ENGINE_BRAKING = BrakeParams(regen_share=1.0, regen_min_speed_mps=0.0)


@formula
def recovers(t_wheel: FloatOrArray, v: FloatOrArray, v_min: FloatOrArray) -> BoolOrArray:
    """Whether the powertrain takes part of the wheel torque back: braking at or above ``v_min``
    (elsewhere its limit is not needed)."""
    return (t_wheel < 0.0) & (v >= v_min)


@formula
def drive_torque(t_wheel: FloatOrArray, v: FloatOrArray, share: FloatOrArray, v_min: FloatOrArray,
                 limit: FloatOrArray) -> FloatOrArray:
    """The powertrain's part of the wheel torque: a braking torque's share down to the limit
    ``limit`` (≤ 0) from ``v_min`` on, none below it; traction unchanged (N·m)."""
    return select(t_wheel < 0.0, select(v >= v_min, maximum(share * t_wheel, limit), 0.0), t_wheel)


@formula
def friction_brakes(t_wheel: FloatOrArray, drive: FloatOrArray,
                    w_wheel: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """(friction torque ``T_w − T_drive`` ≤ 0, its loss ``−T_fric·ω`` ≥ 0)."""
    fric = t_wheel - drive
    # −T_fric·ω written T_fric·(−ω): the same number (IEEE products are sign-symmetric), the negation
    # on the speeds, which stacked variants share, (1, T), instead of on every variant's torques
    return fric, fric * -w_wheel


def split(p: BrakeParams, wheel_torque_nm: F64, wheel_speed_radps: F64, speed_mps: F64,
          regen_limit_nm: F64 | float) -> BrakeFlow:
    """Share the wheel torque between the powertrain and the friction brakes."""
    drive = drive_torque(wheel_torque_nm, speed_mps, p.regen_share, p.regen_min_speed_mps, regen_limit_nm)
    fric, loss = friction_brakes(wheel_torque_nm, drive, np.asarray(wheel_speed_radps))
    return BrakeFlow(drive_torque_nm=arrays(drive), friction_torque_nm=arrays(fric), friction_loss_w=arrays(loss))
