"""Vectorised root finding shared by the stages' inverse problems (forward mode, the alternator)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def solve_increasing(f: Callable[[F64], F64], target: F64, lo: F64, hi: F64, iters: int = 50, rtol: float = 1e-12) -> F64:
    """``x`` in ``[lo, hi]`` with ``f(x) = target`` for ``f`` increasing (vectorised secant steps,
    safeguarded by the bracket: a step leaving it is replaced by bisection). Where ``target`` lies
    outside ``[f(lo), f(hi)]`` the nearer end is returned."""
    lo, hi, target = (np.array(a, dtype=float) for a in np.broadcast_arrays(lo, hi, target))
    flo, fhi = f(lo) - target, f(hi) - target
    below, above = flo >= 0, fhi <= 0  # target not bracketed
    x = np.where(below, lo, hi)
    scale = np.abs(target) + np.abs(fhi) + np.abs(flo) + 1e-30
    active = ~(below | above)
    x0, f0, x1, f1 = lo.copy(), flo, hi.copy(), fhi
    for _ in range(iters):
        if not active.any():
            break
        den = f1 - f0
        with np.errstate(divide="ignore", invalid="ignore"):
            xs = x1 - f1 * (x1 - x0) / den
        inside = np.isfinite(xs) & (xs > lo) & (xs < hi)
        xn = np.where(active, np.where(inside, xs, 0.5 * (lo + hi)), x)
        fn = f(xn) - target
        neg = fn < 0
        lo = np.where(active & neg, xn, lo)
        hi = np.where(active & ~neg, xn, hi)
        x0, f0 = np.where(active, x1, x0), np.where(active, f1, f0)
        x1, f1 = np.where(active, xn, x1), np.where(active, fn, f1)
        x = np.where(active, xn, x)
        active &= (np.abs(fn) > rtol * scale) & ((hi - lo) > rtol * (np.abs(x) + 1e-30))
    return x
