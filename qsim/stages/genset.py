"""Engine–generator set (genset) of a series hybrid, and its least-fuel operating line.

The engine drives the generator through a fixed speed ratio ``r`` (an ideal coupling): generator
speed ``ω_g = r·ω_e`` and, in the machine sign convention of :mod:`qsim.stages.motor` (generating torque
negative), generator torque ``T_g = -T_e/r``. Per operating point

    shaft power      P_shaft = T_e·ω_e
    electric output  P_el    = P_shaft - P_loss,g(ω_g, T_g)             (into the bus, ≥ 0)
    fuel             ṁ_f     = fuel_map(ω_e, T_e)   (qsim.stages.engine.fuel_rate),  P_fuel = ṁ_f·LHV

and the two audit lines ``generator = P_shaft - P_el`` and ``engine = P_fuel - P_shaft``, so
``P_fuel = P_el + generator + engine`` holds exactly at every point.

**Operating line.** For every electric power ``P`` on a grid ``0 … P_max`` the engine point with the
least fuel among all points of the joint envelope that deliver ``P``::

    ṁ*(P) = min over ω_e of ṁ_f(ω_e, T_e(ω_e, P)),   T_e(ω_e, P): the torque with P_el(ω_e, T_e) = P

The joint envelope is ``ω_e`` within the engine's speed range (idle to maximum) and — through the
ratio — within the generator's, and ``0 ≤ T_e ≤ min(T_e,max(ω_e), r·|T_g,min(r·ω_e)|)``. The maps
are resampled on a fine speed × torque grid; along each speed row ``P_el`` increases with torque,
so ``T_e(ω_e, P)`` is found for all rows and all powers at once with one sorted search over the
rows laid end to end (vectorised over the maps), and the fuel map is evaluated exactly there. The
line stores, per power, the best speed, torque, fuel rate and the two losses; between its nodes
every quantity is interpolated linearly in ``P`` (the line has ``line_points`` nodes, 401 by default:
about 0.1 kW apart for a 40 kW genset), which keeps the per-interval identities above exact. The
best-efficiency point is the node with the largest ``P_el/P_fuel``.

Two treatments of the data, both on by default (keyword arguments of :func:`operating_line`):

* the fuel map's rows above the full-load curve — fill values in ADVISOR's maps, not measurements —
  are continued as the Willans line of the rows below (:func:`willans_above_curve`); otherwise
  bilinear interpolation reads an almost free band of torque just under the curve and the line
  chases it (an artefact of the data);
* among the near-ties of a piecewise-bilinear map the line keeps a speed that never falls as the
  power rises (:func:`_monotone_rows`; ≤ 0.12 % more fuel than the pointwise least for the
  bundled genset), instead of jumping back and forth in speed.

At the top, the line leaves the engine's torque curve where the generator's constant-power limit
binds (the bundled 40 kW generator near 3900 rpm): a real constraint, kept.

Engine state: ``on`` per interval; a start is an interval that is on after one that is off (the
cycle starts with the engine off). An optional fuel penalty per start (``start_fuel_g``) is burnt in
the start interval (it is fuel not turned into work: it goes to the ``engine`` line). Minimum on and
off times are enforced by the strategies (:func:`qsim.strategies.problem.enforce_min_times`, and in the DP
state space).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.stages import engine as engine_stage
from qsim.stages import motor as motor_stage
from qsim.stages.engine import EngineFlow, EngineParams
from qsim.stages.motor import MotorFlow, MotorParams

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class OperatingLine:
    """Least-fuel genset points per electric power (one value per node, power increasing from 0)."""

    power_w: F64  # electric output
    fuel_rate_gps: F64
    fuel_power_w: F64
    shaft_power_w: F64
    engine_speed_radps: F64
    engine_torque_nm: F64
    generator_loss_w: F64
    engine_loss_w: F64
    efficiency: F64  # P_el / P_fuel (fuel at LHV)
    best_index: int

    @property
    def max_power_w(self) -> float:
        return float(self.power_w[-1])

    @property
    def best_power_w(self) -> float:
        return float(self.power_w[self.best_index])

    @property
    def best_efficiency(self) -> float:
        return float(self.efficiency[self.best_index])

    def fuel_power(self, power_w: F64) -> F64:
        """Fuel power (W) of the running genset at electric output ``power_w`` (linear between nodes)."""
        return np.interp(power_w, self.power_w, self.fuel_power_w)

    def as_dict(self) -> dict[str, F64]:
        """The line as columns (for plots and tables)."""
        return {k: getattr(self, k) for k in ("power_w", "fuel_rate_gps", "fuel_power_w", "shaft_power_w",
                                              "engine_speed_radps", "engine_torque_nm", "generator_loss_w",
                                              "engine_loss_w", "efficiency")}


@dataclass(frozen=True)
class GensetParams:
    engine: EngineParams
    generator: MotorParams
    speed_ratio: float
    line: OperatingLine
    min_power_w: float = 0.0  # lowest electric output while running (strategies' lower bound)
    min_on_time_s: float = 0.0
    min_off_time_s: float = 0.0
    start_fuel_g: float = 0.0

    @property
    def max_power_w(self) -> float:
        return self.line.max_power_w

    @property
    def carries_engine_state(self) -> bool:
        """Whether a start costs something or switching is constrained (DP then tracks the engine state)."""
        return self.start_fuel_g > 0.0 or self.min_on_time_s > 0.0 or self.min_off_time_s > 0.0


@dataclass(frozen=True)
class GensetFlow:
    on: NDArray[np.bool_]
    starts: NDArray[np.bool_]
    electric_power_w: F64
    shaft_power_w: F64
    fuel_rate_gps: F64  # including the start penalty
    fuel_power_w: F64
    generator_loss_w: F64
    engine_loss_w: F64
    engine: EngineFlow
    generator: MotorFlow


class EmptyEnvelope(ValueError):
    """The engine and generator envelopes have no operating point in common."""


def willans_above_curve(engine: EngineParams) -> EngineParams:
    """The engine with its fuel map continued linearly in torque above the torque curve.

    Map rows above an engine's full-load curve hold no measurement: ADVISOR fills them with the value
    of the last attainable row, or with a value barely above it (``FC_PRIUS_JPN``: identical values at
    1000, 1750, 2000 rpm; a quarter to a half of the measured slope at 1250, 1500 rpm). Bilinear
    interpolation in the cell that straddles the curve then reads a fuel rate that hardly rises with
    torque just below the curve, i.e. a spuriously efficient band of up to 8 N·m that the least-fuel
    search would seek out (the line zig-zagged in speed between 1100 and 1300 rpm chasing it). Below
    the curve the map is a Willans line at every speed (fuel linear in torque: constant increments
    per row, to 4 digits), so each map speed's rows above its curve are replaced by the straight line
    through its two highest rows at or below the curve; rows below the curve are untouched. Fuel is
    never lowered by this (the fill values lie below the continuation), and a map whose rows above
    the curve already rise at the measured slope is unchanged.
    """
    fm = engine.fuel_map
    z = np.array(fm.z, dtype=float)
    t_curve = engine.max_torque(fm.x)  # the unscaled curve at the map's speeds (the map is unscaled)
    y = fm.y
    for i in range(fm.x.size):  # a dozen map speeds: a loop over the table, not over time
        below = np.flatnonzero(y <= t_curve[i] * (1.0 + 1e-9))
        if below.size < 2 or below[-1] == y.size - 1:
            continue
        j1, j0 = below[-1], below[-2]
        slope = (z[i, j1] - z[i, j0]) / (y[j1] - y[j0])
        above = slice(j1 + 1, None)
        z[i, above] = np.maximum(z[i, above], z[i, j1] + slope * (y[above] - y[j1]))
    if np.array_equal(z, fm.z):
        return engine
    return replace(engine, fuel_map=replace(fm, z=z))


def _digest(obj: object, h: hashlib._Hash) -> None:
    """Feed everything ``obj`` is made of (dataclasses, arrays, scalars) into the hash ``h``."""
    if isinstance(obj, np.ndarray):
        h.update(str((obj.dtype, obj.shape)).encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif dataclasses.is_dataclass(obj):
        h.update(type(obj).__name__.encode())
        for f in dataclasses.fields(obj):
            if not f.init:  # (derived from the other fields, or a cache: not what the object is made of)
                continue
            h.update(f.name.encode())
            _digest(getattr(obj, f.name), h)
    else:
        h.update(repr(obj).encode())


_LINES: OrderedDict[bytes, OperatingLine] = OrderedDict()


def cached_operating_line(engine: EngineParams, generator: MotorParams, speed_ratio: float,
                          **options: Any) -> OperatingLine:
    """:func:`operating_line`, remembered by the content of its inputs (maps, envelopes, scalings,
    options): a design sweep that varies the chassis or the motor builds every variant's vehicle, and
    the genset line — the most expensive part of building a series hybrid — is then derived once."""
    h = hashlib.sha256()
    for part in (engine, generator, float(speed_ratio), tuple(sorted(options.items()))):
        _digest(part, h)
    key = h.digest()
    line = _LINES.get(key)
    if line is None:
        line = operating_line(engine, generator, speed_ratio, **options)
        for f in dataclasses.fields(line):
            v = getattr(line, f.name)
            if isinstance(v, np.ndarray):
                v.flags.writeable = False  # shared by every vehicle built with the same genset
        _LINES[key] = line
        if len(_LINES) > 64:
            _LINES.popitem(last=False)
    else:
        _LINES.move_to_end(key)
    return line


def operating_line(engine: EngineParams, generator: MotorParams, speed_ratio: float, *,
                   max_power_w: float | None = None, points: int = 401, n_speed: int = 160,
                   n_torque: int = 160, willans_top: bool = True, monotone_speed: bool = True) -> OperatingLine:
    """The least-fuel operating line (module docstring), vectorised over a resampled map grid.

    ``willans_top``: evaluate the fuel on :func:`willans_above_curve` (default), not on the map's
    fill values above the torque curve. ``monotone_speed``: the engine speed never falls as the
    power rises (:func:`_monotone_rows`, default); otherwise the pointwise least fuel."""
    r = float(speed_ratio)
    w_lo = engine.idle_speed_radps
    w_hi = engine.max_speed_radps
    if np.isfinite(generator.max_speed_radps):
        w_hi = min(w_hi, generator.max_speed_radps / r)
    if generator.max_torque is not None:  # a map envelope: stay on its speed axis
        w_hi = min(w_hi, float(motor_stage.envelope(generator)[1].x[-1]) / r)
    if not w_hi > w_lo:
        raise EmptyEnvelope(f"engine speeds {engine.idle_speed_radps:g}…{engine.max_speed_radps:g} rad/s × speed "
                            f"ratio {r:g} lie outside the generator's speed range")
    w = np.linspace(w_lo, w_hi, n_speed)
    t_eng = engine.max_torque(w) * engine.torque_scale
    _, t_gen_min = motor_stage.torque_limits(generator, r * w)
    t_top = np.minimum(t_eng, -t_gen_min * r)  # (n_speed,)
    if not np.any(t_top > 0.0):
        raise EmptyEnvelope("the generator cannot absorb any engine torque (its generating limit is 0)")
    frac = np.linspace(0.0, 1.0, n_torque)
    T = np.maximum(t_top, 0.0)[:, None] * frac[None, :]  # (n_speed, n_torque) engine torque
    W = np.broadcast_to(w[:, None], T.shape)
    shaft = T * W
    gen_loss = motor_stage.loss_power(generator, r * W, -T / r)
    p_el = shaft - gen_loss
    # P_el rises with torque along each row; enforce it (map noise) and lay the rows end to end
    p_el = np.maximum.accumulate(p_el, axis=1) + 1e-9 * np.arange(n_torque)[None, :]
    row_top = p_el[:, -1]
    p_reach = float(row_top.max())
    if not p_reach > 0.0:
        raise EmptyEnvelope("the genset cannot deliver electric power anywhere on its envelope")
    p_max = min(p_reach, max_power_w) if max_power_w is not None else p_reach
    power = np.linspace(0.0, p_max, points)
    span = float(p_el.max() - p_el.min()) + 1.0
    offset = span * np.arange(n_speed)[:, None]
    flat = (p_el + offset).ravel()
    q = power[None, :] + offset  # (n_speed, points)
    idx = np.searchsorted(flat, q.ravel()).reshape(q.shape) - np.arange(n_speed)[:, None] * n_torque
    ok = (idx >= 1) & (idx <= n_torque - 1) & (power[None, :] >= p_el[:, :1])
    j = np.clip(idx, 1, n_torque - 1)
    rows = np.arange(n_speed)[:, None]
    p0, p1 = p_el[rows, j - 1], p_el[rows, j]
    f = np.clip((power[None, :] - p0) / (p1 - p0), 0.0, 1.0)
    t_at = T[rows, j - 1] + f * (T[rows, j] - T[rows, j - 1])
    w_at = np.broadcast_to(w[:, None], t_at.shape)
    fuel = engine_stage.fuel_rate(willans_above_curve(engine) if willans_top else engine, w_at, t_at)
    fuel = np.where(ok, fuel, np.inf)
    cols = np.arange(power.size)
    best_w = _monotone_rows(fuel) if monotone_speed else np.argmin(fuel, axis=0)  # (points,)
    if not np.all(np.isfinite(fuel[best_w, cols])):
        raise EmptyEnvelope("no engine point delivers the genset's lowest powers")
    t_line = t_at[best_w, cols]
    w_line = w[best_w]
    rate = fuel[best_w, cols]
    shaft_line = t_line * w_line
    fuel_power = rate * 1e-3 * engine.lhv_jpkg
    gen_loss_line = shaft_line - power
    eff = np.where(fuel_power > 0.0, power / np.where(fuel_power > 0.0, fuel_power, 1.0), 0.0)
    return OperatingLine(power_w=power, fuel_rate_gps=rate, fuel_power_w=fuel_power, shaft_power_w=shaft_line,
                         engine_speed_radps=w_line, engine_torque_nm=t_line, generator_loss_w=gen_loss_line,
                         engine_loss_w=fuel_power - shaft_line, efficiency=eff, best_index=int(np.argmax(eff)))


def _monotone_rows(fuel: F64) -> NDArray[np.intp]:
    """Per power node (column) the speed row with the least fuel, subject to a speed that never
    falls as the power rises: minimise ``Σ_k ṁ(row_k, k)/ṁ*_k`` (the fuel relative to the pointwise
    least ``ṁ*_k``) over non-decreasing row sequences. A shortest path over the line's nodes (a loop
    over power nodes, vectorised over the speeds: the prefix minimum gives the best predecessor).

    Why: the least-fuel point is found over a piecewise-bilinear map, on which the fuel at fixed
    power is nearly flat along a ridge; the pointwise argmin then jumps back and forth in speed
    between near-ties (FC_PRIUS_JPN: 1100–1300, 1600–1750 and 1950–2200 rpm). The monotone line costs
    at most 0.12 % more fuel than the pointwise least at any power (mean 0.003 %) for the bundled
    genset — below the map's own resolution — and gives a speed schedule a genset controller can
    follow (tests/stages/test_genset.py).
    """
    n_s, n_p = fuel.shape
    f_min = np.min(fuel, axis=0)
    rel = fuel / np.where(f_min > 0.0, f_min, 1.0)
    rows = np.arange(n_s)
    cost = rel[:, 0].copy()
    pred = np.zeros((n_p, n_s), dtype=np.intp)
    for k in range(1, n_p):
        pm = np.minimum.accumulate(cost)  # best predecessor cost over rows ≤ i
        pred[k] = np.maximum.accumulate(np.where(cost <= pm, rows, 0))  # where that minimum sits
        cost = rel[:, k] + pm
    path = np.empty(n_p, dtype=np.intp)
    path[-1] = int(np.argmin(cost))
    for k in range(n_p - 1, 0, -1):
        path[k - 1] = pred[k, path[k]]
    return path


def starts_of(on: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Intervals in which the engine starts (on after off; the cycle begins with the engine off)."""
    on = np.asarray(on, dtype=bool)
    prev = np.zeros_like(on)
    prev[..., 1:] = on[..., :-1]
    return on & ~prev


def genset_flow(g: GensetParams, power_w: F64, on: NDArray[np.bool_], dt_s: F64) -> GensetFlow:
    """Genset quantities per interval for electric output ``power_w`` (used only where ``on``)."""
    line = g.line
    on = np.asarray(on, dtype=bool)
    p = np.where(on, np.clip(power_w, 0.0, line.max_power_w), 0.0)
    x = line.power_w
    shaft = np.where(on, np.interp(p, x, line.shaft_power_w), 0.0)
    speed = np.where(on, np.interp(p, x, line.engine_speed_radps), 0.0)
    rate = np.where(on, np.interp(p, x, line.fuel_rate_gps), 0.0)
    starts = starts_of(on)
    if np.any(np.asarray(g.start_fuel_g) > 0.0):  # a scalar, or one per design variant
        rate = rate + np.where(starts, g.start_fuel_g / dt_s, 0.0)
    fuel_power = rate * 1e-3 * g.engine.lhv_jpkg
    torque = np.where(speed > 0.0, shaft / np.where(speed > 0.0, speed, 1.0), 0.0)
    gen_loss = shaft - p
    eng_loss = fuel_power - shaft
    t_max = g.engine.max_torque(speed) * g.engine.torque_scale
    false = np.zeros(p.shape, dtype=bool)
    ef = EngineFlow(torque_nm=torque, speed_radps=speed, fuel_rate_gps=rate, fuel_power_w=fuel_power,
                    loss_w=eng_loss, max_torque_nm=t_max, over_torque=false, over_speed=false, on=on)
    w_g = g.speed_ratio * speed
    g_max, g_min = motor_stage.torque_limits(g.generator, w_g)
    mf = MotorFlow(torque_nm=-torque / g.speed_ratio, speed_radps=w_g, mech_power_w=-shaft, elec_power_w=-p,
                   loss_w=gen_loss, max_torque_nm=g_max, min_torque_nm=g_min, over_torque=false, over_power=false,
                   over_speed=false)
    return GensetFlow(on=on, starts=starts, electric_power_w=p, shaft_power_w=shaft, fuel_rate_gps=rate,
                      fuel_power_w=fuel_power, generator_loss_w=gen_loss, engine_loss_w=eng_loss, engine=ef,
                      generator=mf)
