"""The Rint current and the pack's energy lines: one definition, for the array solvers, the
strategies and the compiled kernels.

A source of open-circuit voltage ``E`` behind a resistance ``R`` delivers the terminal power
``P = E·I − R·I²`` at the current that solves ``R·I² − E·I + P = 0``; the root nearest zero is
``I = (E − √(E² − 4RP)) / 2R``, which cancels catastrophically for small ``|P|`` (at ``P = 1 mW``
from 400 V behind 0.1 Ω it is 3e-9 off, about half the digits lost). Multiplied out by its conjugate it is

    I = 2P / (E + √(E² − 4RP)),

exact to round-off for every ``P`` up to the pack's maximum ``E²/4R``.

:func:`rint_current_a` is written with element-wise operations only (``np.maximum``, ``np.sqrt``,
arithmetic), so it takes scalars and arrays alike and numba compiles this same function for the
step-by-step solver (:mod:`qsim.kernels.rint`; :mod:`qsim.kernels.compile`). What a caller does beyond ``E²/4R`` differs (the
current of maximum power, a penalty, a flag) and stays with the caller, decided on the returned
discriminant. :func:`rint_lines` and :func:`rint_unserved` are the energy lines of an interval once
its current is solved, for :func:`qsim.battery.rint.rint` and the compiled BEV totals pass alike.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from qsim.kernels.compile import BoolOrArray, FloatOrArray, formula, select

F64 = NDArray[np.float64]


@formula
def rint_current_a(e_v: F64, r_ohm: F64 | float, power_w: F64) -> tuple[F64, F64]:
    """``(current, discriminant)`` for the terminal power ``power_w`` from ``e_v`` behind ``r_ohm``
    (scalars or arrays, broadcast): ``2P / (E + √max(E² − 4RP, 0))`` and ``E² − 4RP``. (Annotated
    for the array callers; the compiled kernel's scalar calls are numba's, which reads no annotations.)

    A negative discriminant means no current delivers ``P``; the current returned there is
    ``2P/E`` (the root at a zero discriminant continued), which callers replace or penalise.
    """
    # (4P first: one array pass less where R is per element)
    return rint_current_from(e_v, r_ohm, 2.0 * power_w, 4.0 * power_w)


@formula
def rint_current_from(e_v: F64, r_ohm: F64 | float, two_p_w: F64, four_p_w: F64) -> tuple[F64, F64]:
    """:func:`rint_current_a` from ``2P`` and ``4P`` (an iteration over one power computes them once)."""
    disc = e_v * e_v - r_ohm * four_p_w
    return two_p_w / (e_v + np.sqrt(np.maximum(disc, 0.0))), disc


@formula
def rint_lines(ocv_v: FloatOrArray, r_ohm: FloatOrArray, current_a: FloatOrArray, dt_s: FloatOrArray,
               eff: FloatOrArray, charging: BoolOrArray, eta_c: FloatOrArray) -> tuple[FloatOrArray, ...]:
    """An interval's powers from its OCV, resistance and current (W; ``eff`` the Coulombic
    efficiency applied, ``η_c`` while charging, else 1): ``(chemical OCV·I, internal I²R, terminal
    OCV·I − I²R, Coulombic OCV·(η_c − 1)·I while charging, stored OCV·ΔQ/Δt, terminal voltage
    OCV − R·I)``."""
    dq = eff * current_a * dt_s
    chem = ocv_v * current_a
    internal = current_a * current_a * r_ohm
    terminal = chem - internal
    coulombic = select(charging, ocv_v * (eta_c - 1.0) * current_a, 0.0)  # = ocv·(1 − η)·(−I), bit for bit
    return chem, internal, terminal, coulombic, ocv_v * dq / dt_s, ocv_v - r_ohm * current_a


@formula
def rint_unserved(power_w: FloatOrArray, terminal_w: FloatOrArray, infeasible: BoolOrArray) -> FloatOrArray:
    """The demanded terminal power the pack could not deliver (W): the rest where it is infeasible."""
    return select(infeasible, power_w - terminal_w, 0.0)


@formula
def pack_outside(soc: FloatOrArray, soc_min: FloatOrArray, soc_max: FloatOrArray) -> BoolOrArray:
    """Whether an interval's SOC at the end lies outside ``[soc_min, soc_max]`` beyond round-off
    (1e-12): :mod:`qsim.battery.limits` then holds the current inside the window; the compiled
    totals pass hands such variants to the array passes."""
    return (soc < soc_min - 1e-12) | (soc > soc_max + 1e-12)
