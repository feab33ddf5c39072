"""Braking: the split of a braking torque between regeneration and the friction brakes.

A braking wheel torque ``T_w < 0`` is shared by axle: the driven axle takes ``s_regen·T_w`` (the
braking share of the driven axle, set by the brake balance), which the powertrain may recover up to
its own limit ``T_lim ≤ 0`` (machine generating envelope, regeneration power and torque limits mapped
to the wheel). Below ``v_min`` no energy is recovered. The friction brakes take the rest::

    T_drive = max(s·T_w, T_lim)     (v ≥ v_min)     T_fric = T_w - T_drive ≤ 0
    P_fric  = -T_fric·ω_w ≥ 0

Traction (``T_w ≥ 0``) passes unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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


def split(p: BrakeParams, wheel_torque_nm: F64, wheel_speed_radps: F64, speed_mps: F64,
          regen_limit_nm: F64 | float) -> BrakeFlow:
    """Share the wheel torque between the powertrain and the friction brakes."""
    braking = wheel_torque_nm < 0.0
    regen_ok = speed_mps >= p.regen_min_speed_mps
    recoverable = np.maximum(p.regen_share * wheel_torque_nm, regen_limit_nm)
    drive = np.where(braking, np.where(regen_ok, recoverable, 0.0), wheel_torque_nm)
    fric = wheel_torque_nm - drive
    # −T_fric·ω written T_fric·(−ω): the same number (IEEE products are sign-symmetric), the negation
    # on the speeds, which stacked variants share, (1, T), instead of on every variant's torques
    return BrakeFlow(drive_torque_nm=drive, friction_torque_nm=fric, friction_loss_w=fric * -np.asarray(wheel_speed_radps))
