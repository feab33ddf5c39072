"""Trace-miss ``follow`` mode: the speed trace the vehicle can actually achieve.

Where the prescribed trace is infeasible, the vehicle drives at its limits and rejoins the trace
as soon as it can reach the prescribed speed again; elsewhere it follows the trace. The achieved
speed at the end of a limited interval is the highest end speed whose interval (from the achieved
start speed) the chain evaluates as feasible: candidates are evaluated all at once on a leading axis
of the ordinary backward chain (so every limit — torque, power, adhesion, battery, gears — is
respected exactly as in a normal run), then the bracket is refined (3 passes of 16 sub-intervals,
a resolution of v/4096).

This is sequential by nature (each interval starts from the speed the previous one achieved), so
it is confined to this one function and only loops over the intervals from the first miss until
the trace is rejoined; the final evaluation of the achieved trace is a normal vectorised run.

Reported: ``distance_lost_m`` (prescribed minus achieved distance) and ``time_lost_s``, how far
behind schedule the vehicle is when it rejoins the trace: ``t_r - t_p(d_a(t_r))`` at each rejoin
instant ``t_r`` (or the cycle's end if it never rejoins), with ``t_p(d)`` the time at which the
prescribed trace reaches distance ``d``; the largest value is reported. (Measured at rejoin, when
both move at the same speed, rather than during later stops, where a metre short of the stop line
would read as the seconds the trace spent creeping over that metre.)
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.chain import evaluate
from qsim.core.cycle import Cycle, Intervals, discretise, with_speed
from qsim.core.flows import Flows
from qsim.core.vehicle import Vehicle

F64 = NDArray[np.float64]

PASSES = 3
POINTS = 17


def _cumulative_distance(t: F64, v: F64) -> F64:
    return np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))


def follow(vehicle: Vehicle, cycle: Cycle, flows: Flows,
           soc_init: float | None) -> tuple[Cycle, Flows, dict[str, Any]]:
    iv = flows.intervals
    missed = np.asarray(flows.limits.missed)
    v_target = cycle.speed_mps
    v = v_target.copy()
    soc_start: F64 | None = None
    if flows.battery is not None:
        soc0 = float(flows.battery.soc_start)
        soc_start = np.concatenate(([soc0], np.asarray(flows.battery.soc)[:-1]))
    n = iv.n
    tol = 1e-9
    i = int(np.argmax(missed)) if missed.any() else n
    behind = False
    rejoins: list[int] = []
    while i < n:
        if not behind and not missed[i]:
            nxt = np.flatnonzero(missed[i:])
            if nxt.size == 0:
                break
            i += int(nxt[0])
            continue
        v0 = v[i]
        lo, hi = 0.0, v_target[i + 1]
        best = lo
        if _feasible(vehicle, iv, i, v0, np.array([hi]), soc_start)[0]:
            best = hi
        else:
            for _ in range(PASSES):
                cands = np.linspace(lo, hi, POINTS)
                ok = _feasible(vehicle, iv, i, v0, cands, soc_start)
                good = np.flatnonzero(ok)
                if good.size == 0:
                    best = lo
                    break
                j = int(good[-1])
                best = float(cands[j])
                if j == POINTS - 1:
                    break
                lo, hi = cands[j], cands[j + 1]
        v[i + 1] = best
        was_behind = behind
        behind = best < v_target[i + 1] - tol
        if was_behind and not behind:
            rejoins.append(i + 1)
        i += 1
    if behind:
        rejoins.append(n)
    achieved = with_speed(cycle, v)
    new_flows = evaluate(vehicle, discretise(achieved), soc_init)
    d_p = _cumulative_distance(cycle.time_s, v_target)
    d_a = _cumulative_distance(cycle.time_s, v)
    # time at which the prescribed trace first reaches each achieved distance
    idx = np.searchsorted(d_p, d_a, side="left").clip(0, d_p.size - 1)
    prev = (idx - 1).clip(0)
    span = d_p[idx] - d_p[prev]
    frac = np.where(span > 0, (d_a - d_p[prev]) / np.where(span > 0, span, 1.0), 0.0)
    t_p = cycle.time_s[prev] + frac * (cycle.time_s[idx] - cycle.time_s[prev])
    lag = (cycle.time_s - t_p)[rejoins] if rejoins else np.zeros(1)
    slower = (v[1:] < v_target[1:] - 1e-6) | missed
    lim = flows.limits
    first = lim.limiting  # (a property: computed once here, not once per name)
    counts = {name: int(np.count_nonzero(first == k)) for k, name in enumerate(lim.names)}
    info: dict[str, Any] = {"distance_lost_m": float(d_p[-1] - d_a[-1]), "time_lost_s": float(max(lag.max(), 0.0)),
            "achieved_distance_m": float(d_a[-1]),
            # the trace-miss figures describe the prescribed trace, which the vehicle could not follow
            "trace_miss_s": float(np.sum(iv.dt_s[slower])),
            "trace_miss_intervals": int(np.count_nonzero(slower)),
            "trace_miss_limit": max(counts, key=counts.__getitem__) if missed.any() else None}
    return achieved, new_flows, info


def _feasible(vehicle: Vehicle, iv: Intervals, i: int, v0: float, v_end: F64,
              soc_start: F64 | None) -> NDArray[np.bool_]:
    """Whether interval ``i`` driven from ``v0`` to each candidate end speed is within all limits.

    The candidates go on a leading axis where the powertrain stacks variants; otherwise (a series
    hybrid whose strategy evaluates one trace at a time) each is evaluated on its own."""
    from qsim.powertrains import registry

    if not registry.of(vehicle).stacks(vehicle):
        return np.array([_feasible_one(vehicle, iv, i, v0, float(v), soc_start) for v in v_end])
    col = v_end[:, None]
    dt = iv.dt_s[i]
    one = Intervals(time_s=np.full_like(col, iv.time_s[i]), dt_s=np.full_like(col, dt),
                    speed_mps=0.5 * (v0 + col), accel_mps2=(col - v0) / dt,
                    grade_rad=np.full_like(col, iv.grade_rad[i]), wind_mps=np.full_like(col, iv.wind_mps[i]),
                    gear=None if iv.gear is None else np.full(col.shape, iv.gear[i]))
    soc = None if soc_start is None else np.full(v_end.shape, soc_start[i])
    fl = evaluate(vehicle, one, soc)
    return ~np.asarray(fl.limits.missed)[:, 0]


def _feasible_one(vehicle: Vehicle, iv: Intervals, i: int, v0: float, v_end: float, soc_start: F64 | None) -> bool:
    """:func:`_feasible` for one candidate, as a one-interval trace (no leading axis)."""
    dt = iv.dt_s[i:i + 1]
    one = Intervals(time_s=iv.time_s[i:i + 1], dt_s=dt, speed_mps=np.array([0.5 * (v0 + v_end)]),
                    accel_mps2=(v_end - v0) / dt, grade_rad=iv.grade_rad[i:i + 1], wind_mps=iv.wind_mps[i:i + 1],
                    gear=None if iv.gear is None else iv.gear[i:i + 1])
    fl = evaluate(vehicle, one, None if soc_start is None else float(soc_start[i]))
    return not bool(np.asarray(fl.limits.missed)[0])


__all__ = ["follow", "replace"]
