"""Wheel: tractive force to torque and speed, and the adhesion limit.

``T_w = F·r``, ``ω_w = v/r``. Adhesion (optional): the driven wheels can transmit at most
``μ·m_driven·g`` (static axle load; load transfer is neglected, which is conservative for rear-driven
and optimistic for front-driven cars under acceleration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qsim.core.shapes import shape_of
from qsim.kernels.compile import BoolOrArray, FloatOrArray, arrays, formula, masks
from qsim.stages.roadload import GRAVITY_MPS2

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class WheelParams:
    radius_m: float | F64
    adhesion_coefficient: float | None = None
    driven_mass_kg: float | F64 = 0.0  # static mass on the driven axle(s)
    gravity_mps2: float = GRAVITY_MPS2  # the vehicle's gravitational acceleration (chassis.gravity_mps2)


@dataclass(frozen=True)
class WheelFlow:
    force_n: F64
    torque_nm: F64
    speed_radps: F64
    power_w: F64
    adhesion_limit_n: F64 | float
    over_adhesion: NDArray[np.bool_]


@formula
def wheel_state(force: FloatOrArray, v: FloatOrArray,
                radius: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
    """(torque ``F·r``, speed ``v/r``, power) at the wheel."""
    torque = force * radius
    speed = v / radius
    return torque, speed, torque * speed


@formula
def adhesion_limit(mu: FloatOrArray, driven_mass: FloatOrArray, g: FloatOrArray) -> FloatOrArray:
    """The most tractive force the driven wheels transmit, ``μ·m_driven·g``, N."""
    return mu * driven_mass * g


@formula
def over_adhesion(force: FloatOrArray, limit: FloatOrArray) -> BoolOrArray:
    """Whether the tractive force exceeds the adhesion limit."""
    return force > limit


def wheel(p: WheelParams, force_n: F64, speed_mps: F64) -> WheelFlow:
    torque, speed, power = wheel_state(force_n, speed_mps, p.radius_m)
    if p.adhesion_coefficient is None:
        limit: F64 | float = np.inf
        over = np.zeros(shape_of(force_n), dtype=bool)
    else:
        limit = adhesion_limit(p.adhesion_coefficient, p.driven_mass_kg, p.gravity_mps2)
        over = masks(over_adhesion(force_n, limit))
    return WheelFlow(force_n=force_n, torque_nm=arrays(torque), speed_radps=arrays(speed), power_w=arrays(power),
                     adhesion_limit_n=limit, over_adhesion=over)
