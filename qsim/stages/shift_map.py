"""Shift map of an automatic gearbox: upshift and downshift lines over vehicle speed × demand.

The demand is the accelerator pedal: the power the wheels ask for over the engine's full-load
power at the speed the gear gives it, ``d_g = P_wheel/(T_max(ω_g)·ω_g)`` clipped to [0, 1]
(:func:`demand_fraction`; zero while braking or coasting, 1 where the gear cannot deliver the
demand — which puts a kick-down on the full-load line). For each
pair of adjacent gears ``g → g+1`` the map holds an upshift speed ``v_up,g(d)`` and a downshift
speed ``v_down,g(d) < v_up,g(d)`` (the hysteresis band), linear in the demand between its points.
Given as engine speeds (``ω_up(d)``, ``ω_down(d)``), the lines are
``v_up,g = ω_up·r/(i_fd·i_g)`` (leave gear g when the engine reaches ``ω_up`` in it) and
``v_down,g = ω_down·r/(i_fd·i_g)`` (return to gear g from g+1 where the engine would turn at less
than ``ω_down`` in gear g: the engine speed after the downshift), so ``ω_down < ω_up`` is the
hysteresis whatever the ratio steps.

The gear is a state (:func:`sequence`, one small sequential function, compiled when numba is in use:
:mod:`qsim.kernels.shift`), stepped per interval: at a stop the box is in first gear; otherwise,
once the gear has been held for the minimum time, it shifts up one gear where the speed is at or
above the upshift line, down one gear where it is below the downshift line; at full demand in the
current gear (it cannot deliver) a kick-down does not wait for the minimum time and skips gears
until one can deliver (or the downshift line of the next is not reached). The lines are evaluated
for every interval in array passes (:func:`thresholds`) before the loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ShiftMapParams:
    demand: F64  # (D,) demand points, increasing in [0, 1]
    upshift_speeds_mps: F64  # (G-1, D)
    downshift_speeds_mps: F64  # (G-1, D)
    min_time_in_gear_s: float = 2.0
    speed_scale: float | F64 = 1.0  # every line's speed × this


def lines_from_engine_speeds(up_radps: F64, down_radps: F64, ratios: F64, final_drive_ratio: float,
                             wheel_radius_m: float) -> tuple[F64, F64]:
    """(upshift, downshift) vehicle-speed lines (G-1, D) from engine-speed lines (D,) and the ratios."""
    r = np.asarray(ratios, dtype=float)
    k = wheel_radius_m / final_drive_ratio
    up = np.asarray(up_radps, dtype=float)[None, :] * k / r[:-1, None]
    down = np.asarray(down_radps, dtype=float)[None, :] * k / r[:-1, None]
    return up, down


def crossing(up: F64, down: F64) -> str | None:
    """What is wrong with the lines, or None: each downshift line below its upshift line at every
    demand (hysteresis), the lines of higher gears at higher speeds."""
    if np.any(down >= up):
        g, d = np.argwhere(down >= up)[0]
        return (f"the downshift line {g + 2}→{g + 1} crosses the upshift line {g + 1}→{g + 2} at demand point "
                f"{d + 1} ({down[g, d]:g} ≥ {up[g, d]:g} m/s)")
    for name, lines in (("upshift", up), ("downshift", down)):
        if lines.shape[0] > 1 and np.any(np.diff(lines, axis=0) <= 0.0):
            g, d = np.argwhere(np.diff(lines, axis=0) <= 0.0)[0]
            return (f"the {name} lines of gears {g + 1}/{g + 2} and {g + 2}/{g + 3} cross at demand point {d + 1}")
    return None


def demand_fraction(wheel_power_w: F64, full_load_power_w: F64) -> F64:
    """The accelerator demand: positive wheel power over the engine's full-load power at the gear's
    engine speed, clipped to [0, 1] (1 where there is no full-load power)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(full_load_power_w > 0.0, np.asarray(wheel_power_w, dtype=float) / full_load_power_w, 1.0)
    return np.clip(d, 0.0, 1.0)


def thresholds(p: ShiftMapParams, demand: F64) -> tuple[F64, F64]:
    """(upshift, downshift) speeds per gear pair and interval, shape ``(G-1,) + demand.shape[1:]``,
    from the demand in each gear (``demand``: ``(G, …)``): the upshift out of gear g at gear g's
    demand, the downshift out of gear g+1 at gear g+1's."""
    d = np.asarray(demand, dtype=float)
    up = np.stack([np.interp(d[g], p.demand, line) for g, line in enumerate(p.upshift_speeds_mps)])
    down = np.stack([np.interp(d[g + 1], p.demand, line) for g, line in enumerate(p.downshift_speeds_mps)])
    return up * p.speed_scale, down * p.speed_scale


def sequence(up: Any, down: Any, kick: Any, speed: Any, dt: Any, min_time: float, n_gears: int, out: Any) -> None:
    """The shift state machine over one row of intervals: ``out[k]`` = gear index (0-based) of interval
    k (the module text). ``up``/``down``: ``[pair][k]`` thresholds, ``kick``: ``[gear][k]`` full demand
    (a kick-down may come before the minimum time); plain Python lists on the array path (fast to
    index), arrays when compiled (the same source, :mod:`qsim.kernels.shift`)."""
    g = 0
    held = min_time  # a start from rest may shift at once
    for k in range(len(speed)):
        v = speed[k]
        if v <= 0.0:
            if g != 0:
                held = 0.0
            g = 0
        elif held >= min_time and g < n_gears - 1 and v >= up[g][k]:
            g += 1
            held = 0.0
        elif kick[g][k] and g > 0 and v < down[g - 1][k]:
            while kick[g][k] and g > 0 and v < down[g - 1][k]:  # a kick-down skips gears
                g -= 1
            held = 0.0
        elif held >= min_time and g > 0 and v < down[g - 1][k]:
            g -= 1
            held = 0.0
        out[k] = g
        held += dt[k]


def gears(p: ShiftMapParams, speed_mps: F64, dt_s: F64, demand: F64, n_gears: int,
          compiled: Any = None) -> NDArray[np.intp]:
    """The gear index per interval (rows of stacked variants each on their own) from the demand in
    each gear (``(G, …, T)``); ``compiled``: the compiled :func:`sequence`
    (:func:`qsim.kernels.choice.shift_sequencer`) or None."""
    shape = np.broadcast_shapes(np.shape(speed_mps), np.shape(demand)[1:])
    v = np.broadcast_to(np.asarray(speed_mps, dtype=float), shape)
    up, down = thresholds(p, np.broadcast_to(demand, (np.shape(demand)[0],) + shape))
    up, down = np.broadcast_to(up, (up.shape[0],) + shape), np.broadcast_to(down, (down.shape[0],) + shape)
    kick = np.broadcast_to(np.asarray(demand) >= 1.0, (np.shape(demand)[0],) + shape)
    out = np.empty(shape, dtype=np.intp)
    rows = int(np.prod(shape[:-1])) if len(shape) > 1 else 1
    v2, up2, down2 = v.reshape(rows, -1), up.reshape(up.shape[0], rows, -1), down.reshape(down.shape[0], rows, -1)
    kick2 = kick.reshape(kick.shape[0], rows, -1)
    dt2 = np.broadcast_to(np.asarray(dt_s, dtype=float), shape).reshape(rows, -1)
    o2 = out.reshape(rows, -1)
    for r in range(rows):
        if compiled is not None:
            row = np.empty(shape[-1], dtype=np.intp)
            compiled(np.ascontiguousarray(up2[:, r]), np.ascontiguousarray(down2[:, r]),
                     np.ascontiguousarray(kick2[:, r]), np.ascontiguousarray(v2[r]),
                     np.ascontiguousarray(dt2[r]), float(p.min_time_in_gear_s), n_gears, row)
            o2[r] = row
        else:
            row_l = [0] * shape[-1]
            sequence(up2[:, r].tolist(), down2[:, r].tolist(), kick2[:, r].tolist(), v2[r].tolist(), dt2[r].tolist(),
                     float(p.min_time_in_gear_s), n_gears, row_l)
            o2[r] = row_l
    return out
