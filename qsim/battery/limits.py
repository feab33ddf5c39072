"""The pack's SOC window, enforced (a Rint pack): it delivers nothing below ``soc_min`` and accepts
nothing above ``soc_max``.

The window bounds each interval's current: discharge ``I ≤ (SOC_start − soc_min)/c``, charge
``I ≥ (SOC_start − soc_max)/c``, with ``c = η·Δt/Q`` the SOC per ampere of the interval (``η = η_c``
while charging), each bound widened to include zero (a pack that starts outside its window is not
driven the other way). The bound depends on the SOC the earlier intervals left, so the currents
are held inside it interval by interval from the first that leaves the window (a loop over the
intervals, run only when the solved path leaves it: a run inside keeps its numbers bit for bit).

What the pack does not deliver is **unserved** (``terminal demand − terminal power``; the chain
reports the trace miss with the battery as the limit); what it does not accept while charging is
**rejected** (``terminal power − demand``, > 0), which the powertrain books to the friction brakes:
the regeneration the pack cannot take is braked instead. (Booked at the terminals: the machine's
loss on that share stays as computed — a quasi-static approximation that keeps the energy balance
exact.)

The current and terminal-voltage limits (``max_current_a``, the cells' voltage range) are *flags*:
the chain reports a demand beyond them as a trace miss while driving (``battery_current``,
``battery_voltage``), and the pack is evaluated at the demanded current. Holding the current to them
as well would need the series hybrid's strategies to plan with it (their own SOC track would
otherwise part from the pack's); not done yet.

Each round takes the OCV and resistance of the last solved path, the current the full demand asks
of them, holds it inside the window and solves the path again for what the pack then delivers,
until that power stops changing (2–4 rounds). Both SOC solvers (the array fixed point and the
compiled loop) give their path to the same function here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.battery.current import pack_outside, rint_current_a, rint_lines
from qsim.kernels.compile import arrays, masks

F64 = NDArray[np.float64]
Path = tuple[F64, F64, F64, F64, NDArray[np.bool_]]
#: rounds of (clamp, solve again on the delivered powers) at most; 2–4 are taken
ROUNDS = 8


def outside(p: Any, path: Path) -> NDArray[np.bool_]:
    """Per interval: whether the solved ``path`` leaves the SOC window (:func:`pack_outside`)."""
    return masks(pack_outside(path[3], p.soc_min, p.soc_max))


def clamp(p: Any, path: Path, dt_s: F64, soc0: F64, eff: F64) -> tuple[F64, F64, NDArray[np.bool_]]:
    """(current, SOC at the end, clamped) of ``path`` with every interval's current held inside
    its bounds (module docstring); ``soc0`` the start SOC per row."""
    current = path[2]
    c = eff * dt_s / p.capacity_c
    cur = np.asarray(current, dtype=float)
    start = np.asarray(soc0, dtype=float)
    start = start.reshape(start.shape + (1,)) if start.ndim else start.reshape(1)  # (rows, 1) or (1,)
    soc = start - np.add.accumulate(cur * c, axis=-1)
    out = (soc < p.soc_min - 1e-12) | (soc > p.soc_max + 1e-12)
    if out.any():
        k0 = int(np.argmax(out.reshape(-1, out.shape[-1]).any(axis=0)))
        shape = np.broadcast_shapes(cur.shape, soc.shape)
        cur = np.array(np.broadcast_to(cur, shape))
        c_b = np.broadcast_to(c, shape)
        soc = np.array(np.broadcast_to(soc, shape))
        s = np.broadcast_to(start, shape[:-1] + (1,))[..., 0] if k0 == 0 else soc[..., k0 - 1]
        s = np.array(np.broadcast_to(s, shape[:-1]), dtype=float)
        # (the window per variant, time last: a sweep may stack soc_min or soc_max as (N, 1))
        smin, smax = np.broadcast_to(p.soc_min, shape), np.broadcast_to(p.soc_max, shape)
        for k in range(k0, cur.shape[-1]):
            ck, lo, hi = c_b[..., k], smin[..., k], smax[..., k]
            with np.errstate(divide="ignore", invalid="ignore"):
                up = np.maximum((s - lo) / ck, 0.0)
                down = np.minimum((s - hi) / ck, 0.0)
            ik = np.clip(cur[..., k], down, up)
            cur[..., k] = ik
            s = s - ik * ck
            # (a bound met exactly: the SOC at the limit itself, not a rounding away from it)
            s = np.where(ik == up, np.maximum(s, lo), np.where(ik == down, np.minimum(s, hi), s))
            soc[..., k] = s
    return cur, soc, cur != np.broadcast_to(current, cur.shape)


def within_limits(p: Any, power_w: F64, dt_s: F64, soc0: F64, eff: F64, charging: NDArray[np.bool_], path: Path,
                  solve: Callable[[F64], Path], tol: float = 1e-12) -> tuple[Path, F64 | None, F64 | None]:
    """``(path, unserved, rejected)``: ``path`` held inside the pack's limits, the demand it did not
    deliver (W, ≥ 0) and the charge it did not accept (W, ≥ 0) per interval; ``path`` itself and
    ``None, None`` where it stays inside. ``solve(power)`` solves the SOC path for a demand.

    Each round takes the OCV and resistance of the last solved path, the current the full demand
    asks of them, holds it inside its bounds (:func:`clamp`) and solves the path again for what the
    pack then delivers, until that delivered power stops changing (``tol`` of the largest demand)."""
    out0 = outside(p, path)
    if not out0.any():
        return path, None, None
    first = path
    eta_c = p.eta_c
    full: F64 = np.asarray(power_w, dtype=float)
    last: F64 | None = None
    for k in range(ROUNDS + 1):
        ocv, r = path[0], path[1]
        asked, disc = rint_current_a(ocv, r, full)
        infeasible = disc < 0.0
        asked = np.where(infeasible, ocv / (2.0 * r), asked)
        cur, soc, held = clamp(p, (ocv, r, asked, path[3], infeasible), dt_s, soc0, eff)
        terminal = arrays(rint_lines(ocv, r, cur, dt_s, eff, charging, eta_c)[2])
        if k == ROUNDS:
            break
        demand = np.where(held, terminal, np.broadcast_to(full, terminal.shape))
        if last is not None and np.max(np.abs(demand - last), initial=0.0) <= tol * (1.0 + np.max(np.abs(full))):
            break
        last = demand
        path = solve(demand)
    shape = terminal.shape
    full_b = np.broadcast_to(full, shape)
    short = full_b - terminal  # > 0: not delivered; < 0: not accepted (only where held or infeasible:
    # elsewhere it is round-off, and an unserved 1e-12 W would read as a trace miss)
    unserved = np.where((held | infeasible) & (full_b > 0.0), np.maximum(short, 0.0), 0.0)
    rejected = np.where(held & (full_b < 0.0), np.maximum(-short, 0.0), 0.0)
    final: list[Any] = [np.array(np.broadcast_to(x, shape)) for x in (ocv, r, cur, soc, infeasible)]
    if len(shape) > 1:  # stacked rows that never left the window keep their own path, bit for bit
        keep = ~np.broadcast_to(out0, shape).any(axis=-1)
        if keep.any():
            for x, x0 in zip(final, first):
                x[keep] = np.broadcast_to(x0, shape)[keep]
            t0 = np.broadcast_to(arrays(rint_lines(first[0], first[1], first[2], dt_s, eff, charging, eta_c)[2]), shape)
            inf0 = np.broadcast_to(first[4], shape)
            unserved[keep] = np.where(inf0 & (full_b > 0.0), full_b - t0, 0.0)[keep]
            rejected[keep] = 0.0
    held_path: Path = (final[0], final[1], final[2], final[3], final[4].astype(bool))
    return held_path, arrays(unserved), arrays(rejected)
