"""The Rint current: the one definition, for the array solvers, the strategies and the compiled kernel.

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
discriminant.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from qsim.kernels.compile import formula

F64 = NDArray[np.float64]


@formula
def rint_current_a(e_v: F64, r_ohm: F64 | float, power_w: F64) -> tuple[F64, F64]:
    """``(current, discriminant)`` for the terminal power ``power_w`` from ``e_v`` behind ``r_ohm``
    (scalars or arrays, broadcast): ``2P / (E + √max(E² − 4RP, 0))`` and ``E² − 4RP``. (Annotated
    for the array callers; the compiled kernel's scalar calls are numba's, which reads no annotations.)

    A negative discriminant means no current delivers ``P``; the current returned there is
    ``2P/E`` (the root at a zero discriminant continued), which callers replace or penalise.
    """
    disc = e_v * e_v - r_ohm * (4.0 * power_w)  # (4P first: one array pass less where R is per element)
    return 2.0 * power_w / (e_v + np.sqrt(np.maximum(disc, 0.0))), disc
