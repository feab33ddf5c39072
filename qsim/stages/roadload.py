"""Road load: the tractive force the wheels must deliver for the prescribed motion.

Physical model (``model = "physical"``)::

    F_aero  = ½·ρ·C_d·A·(v + v_w)·|v + v_w|          (v_w: head wind, positive against the car)
    F_roll  = m·g·cos θ·(c_r0 + c_r1·v)   for v > 0, else 0
    F_grade = m·g·sin θ
    F_inert = (m + m_rot)·a

Coast-down model (``model = "coastdown"``): the EPA target road-load curve
``F_rl = A + B·v + C·v²`` (A, B, C in N, N/(m/s), N/(m/s)²) replaces aero and rolling drag; its
``C·v²`` part is reported as the aerodynamic line (with wind ``C·(v+v_w)·|v+v_w|``) and
``A + B·v`` as the rolling line (it also holds the driveline drag of the coast-down test). Grade and
inertia forces are added as above. EPA measures coast-down with the test mass; qsim uses the
equivalent test weight as mass unless a mass is given.

Powers are force × mean speed, so each line integrates to its own energy. With a multi-speed
gearbox the engine-side rotating parts (engine, gearbox input) appear at the wheel as
``J·(i_g·i_fd/r)²``, which changes with the gear: their inertial power is its own line
(``geared_inertia``). Over a cycle that starts and ends at rest the kinetic line sums to zero and the
geared line to the energy lost synchronising the engine-side inertia at gear shifts.
References: Guzzella & Sciarretta, *Vehicle Propulsion Systems*, 3rd ed., ch. 2; US EPA, "Coastdown
testing and dynamometer load" (40 CFR 1066.301).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class RoadLoadParams:
    model: str  # "physical" | "coastdown"
    mass_kg: float | F64  # test mass (vehicle + payload)
    rotating_mass_kg: float | F64 = 0.0  # equivalent mass of all rotating parts (per gear candidate)
    fixed_rotating_mass_kg: float | F64 | None = None  # its gear-independent part (None: all of it)
    drag_coefficient: float | F64 = 0.0
    frontal_area_m2: float | F64 = 0.0
    air_density_kgpm3: float = 1.2
    rolling_coefficient: float | F64 = 0.0
    rolling_coefficient_spm: float | F64 = 0.0  # c_r1, per (m/s)
    coastdown_a_n: float | F64 = 0.0
    coastdown_b_nspm: float | F64 = 0.0
    coastdown_c_ns2pm2: float | F64 = 0.0
    gravity_mps2: float = GRAVITY_MPS2


@dataclass(frozen=True)
class RoadLoad:
    aero_force_n: F64
    rolling_force_n: F64
    grade_force_n: F64
    inertia_force_n: F64
    total_force_n: F64
    aero_power_w: F64
    rolling_power_w: F64
    grade_power_w: F64
    inertia_power_w: F64  # translating mass and gear-independent rotating parts: the kinetic line
    geared_inertia_power_w: F64 | float = 0.0  # rotating parts behind the gearbox, seen through the gear


def road_load(p: RoadLoadParams, speed_mps: F64, accel_mps2: F64, grade_rad: F64, wind_mps: F64) -> RoadLoad:
    """Forces and powers of the road load per interval (see the module docstring)."""
    v = speed_mps
    v_air = v + wind_mps
    moving = v > 0.0
    # a level road (most cycles): cos θ = 1 and sin θ = 0 exactly, so the trigonometry is skipped
    level = not (grade_rad.any() if isinstance(grade_rad, np.ndarray) else np.any(grade_rad))
    cos_g = 1.0 if level else np.cos(grade_rad)
    sin_g = None if level else np.sin(grade_rad)
    if p.model == "coastdown":
        aero = p.coastdown_c_ns2pm2 * v_air * np.abs(v_air)
        # A + B·v is measured on the level; it scales with the tyres' normal load (cos θ)
        rolling = np.where(moving, (p.coastdown_a_n + p.coastdown_b_nspm * v) * cos_g, 0.0)
    else:
        aero = 0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2 * v_air * np.abs(v_air)
        # (m·g·cosθ)·(c_r0 + c_r1·v), zero at standstill: masked before the mass multiplies in, so
        # stacked variants' masses take one pass (the same product where moving, +0 elsewhere)
        rolling = (p.mass_kg * p.gravity_mps2 * cos_g) * np.where(
            moving, p.rolling_coefficient + p.rolling_coefficient_spm * v, 0.0)
    inertia = (p.mass_kg + p.rotating_mass_kg) * accel_mps2
    if level:  # no grade force: one zero array (a read-only view for stacked variants) for it and its power
        m_shape, shape = np.shape(p.mass_kg), np.shape(v)
        if m_shape and m_shape != shape:  # (stacked variants' masses)
            shape = np.broadcast_shapes(m_shape, shape)
        grade = grade_power = np.zeros(shape) if len(shape) <= 1 else np.broadcast_to(0.0, shape)
        total = aero + rolling + inertia  # (aero + rolling is never −0, so adding the zero changes no bit)
    else:
        grade = p.mass_kg * p.gravity_mps2 * sin_g
        grade_power = grade * v
        total = aero + rolling + grade + inertia
    inertia_power = inertia * v
    if p.fixed_rotating_mass_kg is None:
        geared = 0.0
    else:
        geared_mass = p.rotating_mass_kg - p.fixed_rotating_mass_kg
        geared = geared_mass * accel_mps2 * v
        # (one gear: nothing is geared, geared is ±0, and subtracting it changes no nonzero power)
        if np.ndim(geared_mass) or geared_mass != 0.0:
            inertia_power = inertia_power - geared
    return RoadLoad(aero_force_n=aero, rolling_force_n=rolling, grade_force_n=grade, inertia_force_n=inertia,
                    total_force_n=total, aero_power_w=aero * v, rolling_power_w=rolling * v,
                    grade_power_w=grade_power, inertia_power_w=inertia_power, geared_inertia_power_w=geared)
