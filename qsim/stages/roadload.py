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

from qsim.core.shapes import ndim_of, shape_of
from qsim.kernels.compile import FloatOrArray, FloatOrArrayT, arrays, formula, select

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


@formula
def aero_force(k_aero: FloatOrArray, v_air: FloatOrArrayT) -> FloatOrArray:
    """Aerodynamic drag ``k·v_air·|v_air|`` (``k``: ½ρC_dA, or the coast-down C), N."""
    return k_aero * v_air * abs(v_air)


@formula
def rolling_force(mg: FloatOrArray, cos_g: FloatOrArray, c_r0: FloatOrArray, c_r1: FloatOrArray,
                  v: FloatOrArray) -> FloatOrArray:
    """Rolling resistance ``(m·g·cos θ)·(c_r0 + c_r1·v)`` while moving, else 0, N. (Masked before the
    mass multiplies in, so stacked variants' masses take one pass: +0 where at rest.)"""
    return (mg * cos_g) * select(v > 0.0, c_r0 + c_r1 * v, 0.0)


@formula
def coastdown_rolling_force(a: FloatOrArray, b: FloatOrArray, cos_g: FloatOrArray, v: FloatOrArray) -> FloatOrArray:
    """The coast-down curve's ``(A + B·v)·cos θ`` while moving, else 0, N (measured on the level, it
    scales with the tyres' normal load)."""
    return select(v > 0.0, (a + b * v) * cos_g, 0.0)


@formula
def grade_force(mg: FloatOrArray, sin_g: FloatOrArray) -> FloatOrArray:
    """The slope's force ``(m·g)·sin θ``, N."""
    return mg * sin_g


@formula
def inertia_force(mass: FloatOrArray, rotating_mass: FloatOrArray, accel: FloatOrArray) -> FloatOrArray:
    """Inertia of the translating and rotating masses ``(m + m_rot)·a``, N."""
    return (mass + rotating_mass) * accel


@formula
def tractive_force(aero: FloatOrArray, rolling: FloatOrArray, grade: FloatOrArray,
                   inertia: FloatOrArray) -> FloatOrArray:
    """The wheels' tractive force, N (aero + rolling is never −0, so a grade of +0 changes no bit)."""
    return aero + rolling + grade + inertia


@formula
def line_power(force: FloatOrArray, v: FloatOrArray) -> FloatOrArray:
    """A road-load line's power, force × mean speed, W."""
    return force * v


@formula
def kinetic_power(inertia: FloatOrArray, v: FloatOrArray, geared: FloatOrArray) -> FloatOrArray:
    """The kinetic line: the inertial power less that of the geared rotating parts (``geared``), W."""
    return inertia * v - geared


@formula
def geared_inertia_power(geared_mass: FloatOrArray, accel: FloatOrArray, v: FloatOrArray) -> FloatOrArray:
    """Inertial power of the rotating parts seen through the gear, W."""
    return geared_mass * accel * v


def road_load(p: RoadLoadParams, speed_mps: F64, accel_mps2: F64, grade_rad: F64, wind_mps: F64) -> RoadLoad:
    """Forces and powers of the road load per interval (see the module docstring)."""
    v = speed_mps
    v_air = v + wind_mps
    # a level road (most cycles): cos θ = 1 and sin θ = 0 exactly, so the trigonometry is skipped
    level = not (grade_rad.any() if isinstance(grade_rad, np.ndarray) else np.any(grade_rad))
    cos_g = 1.0 if level else np.cos(grade_rad)
    mg = p.mass_kg * p.gravity_mps2
    if p.model == "coastdown":
        aero = aero_force(p.coastdown_c_ns2pm2, v_air)
        rolling = coastdown_rolling_force(p.coastdown_a_n, p.coastdown_b_nspm, cos_g, v)
    else:
        aero = aero_force(0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2, v_air)
        rolling = rolling_force(mg, cos_g, p.rolling_coefficient, p.rolling_coefficient_spm, v)
    inertia = inertia_force(p.mass_kg, p.rotating_mass_kg, accel_mps2)
    grade: FloatOrArray
    grade_power: FloatOrArray
    if level:  # no grade force: one zero array (a read-only view for stacked variants) for it and its power
        m_shape, shape = shape_of(p.mass_kg), shape_of(v)
        if m_shape and m_shape != shape:  # (stacked variants' masses)
            shape = np.broadcast_shapes(m_shape, shape)
        grade = grade_power = np.zeros(shape) if len(shape) <= 1 else np.broadcast_to(0.0, shape)
        total = tractive_force(aero, rolling, 0.0, inertia)
    else:
        grade = grade_force(mg, np.sin(grade_rad))
        grade_power = line_power(grade, v)
        total = tractive_force(aero, rolling, grade, inertia)
    inertia_power = line_power(inertia, v)
    geared: FloatOrArray
    if p.fixed_rotating_mass_kg is None:
        geared = 0.0
    else:
        geared_mass = p.rotating_mass_kg - p.fixed_rotating_mass_kg
        geared = geared_inertia_power(geared_mass, accel_mps2, v)
        # (one gear: nothing is geared, geared is ±0, and subtracting it changes no nonzero power)
        if ndim_of(geared_mass) or geared_mass != 0.0:
            inertia_power = kinetic_power(inertia, v, geared)
    return RoadLoad(aero_force_n=arrays(aero), rolling_force_n=arrays(rolling), grade_force_n=arrays(grade),
                    inertia_force_n=arrays(inertia), total_force_n=arrays(total),
                    aero_power_w=arrays(line_power(aero, v)), rolling_power_w=arrays(line_power(rolling, v)),
                    grade_power_w=arrays(grade_power), inertia_power_w=arrays(inertia_power),
                    geared_inertia_power_w=geared)
