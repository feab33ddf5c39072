"""Supervisory strategies of a series hybrid: the shared problem, the battery interface, the registry.

A strategy decides, per interval, whether the engine runs and how much electric power ``P_gen`` the
genset puts on the bus. The wheel side does not depend on that decision, so the series chain
(:mod:`qsim.powertrains.series_hev`) computes the bus demand ``P_bus`` (traction motor electric power + electric
accessories) once for the whole cycle and hands it to the strategy as a :class:`Problem`; the
battery takes the balance ``P_bat = P_bus - P_gen``.

Strategies (``[control] strategy``): ``thermostat`` and ``power_follower``
(:mod:`qsim.strategies.rules`), ``ecms`` (:mod:`qsim.strategies.ecms`) and ``dp`` (:mod:`qsim.strategies.dp`). Each returns a
:class:`Decision`. The state that makes them sequential (SOC, hysteresis flag, engine on/off timers)
lives in one small function per strategy, documented there; everything else is whole-cycle arrays.

**The battery, seen from a strategy.** Strategies reach the pack only through two functions of this
module, so that another battery model plugs in here:

* :func:`soc_path` — the SOC at the end of every interval for a terminal-power trajectory, exactly as
  the chain's battery will compute it (``rint``: :func:`qsim.battery.rint.rint_soc`, the same solve as
  :func:`qsim.battery.rint.rint` without the bookkeeping it does not need; other models: the chain's
  :func:`qsim.powertrains.common.battery_flow` itself);
* :func:`battery_step` — one interval from a given SOC for many candidate powers at once (ECMS, DP):
  the Rint relations at the interval's starting SOC,
  ``I = 2P/(OCV + √(OCV² - 4RP))``, ``ΔSOC = -η·I·Δt/Q`` (``η = η_c`` while charging), and the
  stored-energy release ``OCV·η·I``. With an ``rc``/``kibam`` plant this Rint view of the same pack
  is the strategies' control model.

:func:`enforce_min_times` applies the genset's minimum on and off times to a wanted on/off sequence
(a loop over its switching events, not over time steps).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from qsim.battery.rint import RintParams, rint_soc, rint_soc_tracks
from qsim.core.errors import OptionError, did_you_mean
from qsim.stages.genset import GensetParams

F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]

NAMES = ("thermostat", "power_follower", "ecms", "dp")
RULE_BASED = ("thermostat", "power_follower")
BIG_W = 1e9  # penalty power (W) on infeasible battery operation in ECMS and DP costs


@dataclass(frozen=True)
class Problem:
    """What a strategy sees: the cycle's bus demand and the components that can serve it."""

    bus_power_w: F64  # (T,) drawn from the bus (motor electric + accessories), positive = demand
    dt_s: F64
    genset: GensetParams
    battery: RintParams  # the strategies' model of the pack
    soc_init: float
    soc_target: float
    control: Any  # qsim.io.schema.Control
    discharge_max_w: float  # battery terminal power limits
    charge_max_w: float
    plant: Callable[[F64, F64, float], F64] | None = None  # exact SOC path when the plant is not rint
    initial_flag: bool | None = None  # rule strategies: charge flag at the start (None: SOC < soc_low)

    @property
    def n(self) -> int:
        return int(self.bus_power_w.shape[-1])

    @property
    def soc_min(self) -> float:
        return self.battery.soc_min

    @property
    def soc_max(self) -> float:
        return self.battery.soc_max

    def levels_w(self) -> F64:
        """Genset power levels (engine on) that ECMS and DP choose from: ``power_levels`` points from
        the genset's minimum to its maximum power, plus the best-efficiency point."""
        g = self.genset
        lv = np.linspace(min(g.min_power_w, g.max_power_w), g.max_power_w, self.control.power_levels)
        return np.unique(np.concatenate((lv, [g.line.best_power_w] if g.line.best_power_w >= g.min_power_w else [])))

    def with_soc_init(self, soc: float, initial_flag: bool | None = None) -> "Problem":
        from dataclasses import replace

        return replace(self, soc_init=float(soc), initial_flag=initial_flag)


@dataclass(frozen=True)
class Decision:
    """A strategy's choice per interval, and what it learnt on the way."""

    genset_power_w: F64
    engine_on: Mask
    soc_init: float  # the initial SOC the decision is for (iterated for rule strategies on request)
    info: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# The battery interface


def soc_path(prob: Problem, power_w: F64, dt_s: F64, soc0: float) -> F64:
    """SOC at the end of each interval for the terminal powers ``power_w``: the chain's own battery
    model (:func:`qsim.battery.rint.rint`, or the vehicle's rc/kibam plant), so that the strategies see
    exactly the SOC the chain will compute for their schedule."""
    if prob.plant is not None:
        return prob.plant(power_w, dt_s, soc0)
    return rint_soc(prob.battery, power_w, dt_s, soc0)


def soc_tracks(prob: Problem, power_w: F64, dt_s: F64, soc0: float, soc_iterated0: float) -> tuple[F64, F64]:
    """:func:`soc_path` for a piece of a trajectory that continues an earlier piece: (reported SOC,
    the SOC the pack's OCV is evaluated at), from both at the piece's start
    (:func:`qsim.battery.rint.rint_soc_tracks`; they differ only after an interval the pack cannot
    deliver). A plant model has one SOC."""
    if prob.plant is not None:
        s = prob.plant(power_w, dt_s, soc0)
        return s, s
    return rint_soc_tracks(prob.battery, power_w, dt_s, soc0, soc_iterated0)


def battery_step(p: RintParams, soc: F64 | float, power_w: F64, dt_s: F64 | float,
                 discharge_max_w: float = np.inf, charge_max_w: float = np.inf) -> tuple[F64, F64, Mask]:
    """One interval of the Rint pack from ``soc`` (broadcast with ``power_w``).

    Returns the SOC at the interval's end, the stored-energy release power ``OCV·η·I`` (W, positive =
    discharge) and whether the power is deliverable (``P ≤ OCV²/4R`` and within the power limits).
    """
    charging = power_w < 0.0
    ocv = p.ocv_v(soc)
    if np.ndim(soc) == 0:  # one SOC: two resistances, picked by the sign of each power
        r = np.where(charging, p.resistance_ohm(soc, True), p.resistance_ohm(soc, False))
    else:
        r = p.resistance_ohm(soc, charging)
    disc = ocv * ocv - 4.0 * r * power_w
    ok = (disc >= 0.0) & (power_w <= discharge_max_w) & (-power_w <= charge_max_w)
    cur = 2.0 * power_w / (ocv + np.sqrt(np.maximum(disc, 0.0)))
    if not ok.all():
        cur = np.where(disc >= 0.0, cur, ocv / (2.0 * r))
    eta = np.where(charging, p.eta_c, 1.0)
    stored = ocv * eta * cur
    return soc - eta * cur * dt_s / p.capacity_c, stored, ok


def infeasible_penalty_w(prob: Problem, power_w: F64, ok: Mask) -> F64:
    """Penalty power on battery terminal powers ``power_w`` that are not deliverable (``~ok``):
    ``BIG_W`` plus ``BIG_W`` per kW beyond the pack's power limits. The grading matters where no
    option is feasible (a bus demand above genset maximum + battery discharge limit): the least
    bad option is then the closest to feasible (the genset at full power), not the cheapest in fuel."""
    exc = np.maximum(power_w - prob.discharge_max_w, 0.0) + np.maximum(-power_w - prob.charge_max_w, 0.0)
    return np.where(ok, 0.0, BIG_W * (1.0 + 1e-3 * exc))


def enforce_min_times(want: Mask, dt_s: F64, min_on_s: float, min_off_s: float, prev_on: bool = False,
                      elapsed_s: float = np.inf) -> Mask:
    """The on/off sequence closest to ``want`` in which every on run lasts ≥ ``min_on_s`` and every
    off run ≥ ``min_off_s`` (a run in progress at the start has lasted ``elapsed_s`` already).

    A switch that comes too early is postponed until the minimum time has passed, then taken only if
    still wanted. State: the current engine state and when it began; one iteration per switching
    event of ``want`` (searchsorted on the interval start times), not per time step.
    """
    want = np.asarray(want, dtype=bool)
    if (min_on_s <= 0.0 and min_off_s <= 0.0) or want.size == 0:
        return want
    t_start = np.concatenate(([0.0], np.cumsum(dt_s)[:-1]))  # start time of each interval
    out = np.empty_like(want)
    state = bool(prev_on)
    since = -float(elapsed_s)  # time at which the current state began
    i, n = 0, want.size
    while i < n:
        # next interval from i where the wanted state differs from the current one
        diff = np.flatnonzero(want[i:] != state)
        if diff.size == 0:
            out[i:] = state
            break
        j = i + int(diff[0])
        earliest = since + (min_on_s if state else min_off_s)
        if t_start[j] < earliest - 1e-9:
            k = int(np.searchsorted(t_start, earliest - 1e-9, side="left"))
            out[i:min(k, n)] = state
            i = k
            continue  # re-examine the wish at the first allowed interval
        out[i:j] = state
        state = not state
        since = t_start[j]
        out[j] = state
        i = j + 1
    return out


def power_bounds(prob: Problem, bus_w: F64) -> tuple[F64, F64]:
    """Genset output bounds while running that keep the battery within its power limits:
    ``max(P_min, P_bus - P_dis) ≤ P_gen ≤ min(P_max, P_bus + P_chg)`` (the charge bound wins)."""
    g = prob.genset
    hi = np.clip(bus_w + prob.charge_max_w, 0.0, g.max_power_w)
    lo = np.minimum(np.maximum(g.min_power_w, bus_w - prob.discharge_max_w), hi)
    return lo, hi


# --------------------------------------------------------------------------------------------
# Registry


def check_name(name: str) -> str:
    if name not in NAMES:
        hint = did_you_mean(name, NAMES)
        raise OptionError(f"unknown strategy {name!r}", fix=hint or f"use one of {', '.join(NAMES)}")
    return name


def run(prob: Problem, name: str) -> Decision:
    """Run strategy ``name`` (with the initial-SOC iteration for rule strategies if requested)."""
    check_name(name)
    if name == "thermostat":
        from qsim.strategies.rules import thermostat as fn
    elif name == "power_follower":
        from qsim.strategies.rules import power_follower as fn
    elif name == "ecms":
        from qsim.strategies.ecms import ecms as fn
    else:
        from qsim.strategies.dp import dp as fn
    if name in RULE_BASED and prob.control.soc_iteration:
        return iterate_soc(prob, fn)
    return fn(prob)


def iterate_soc(prob: Problem, fn: Callable[[Problem], Decision], samples: int = 16, max_iter: int = 12) -> Decision:
    """The initial state at which a rule strategy ends the cycle at its initial SOC.

    A hysteresis strategy's state is (SOC, charge flag). Its periodic behaviour is a loop: flag down
    while the SOC falls from ``soc_high`` to ``soc_low``, up while it rises back. The initial state is
    parametrised by the position ``φ ∈ [0, 2)`` on that loop (``φ < 1``: flag down at
    ``soc_high - φ·Δ``; ``φ ≥ 1``: flag up at ``soc_low + (φ - 1)·Δ``), on which
    ``g(φ) = SOC_end(φ) - SOC_init(φ)`` is continuous and periodic with a sign change whatever the
    cycle (a cycle that advances the loop by any amount returns to an equal SOC somewhere), where a
    search over the SOC alone meets jumps (one switching event more or less). ``g`` is sampled at
    ``samples`` points, then bisected on each sign change until one meets the tolerance (a sign
    change across a jump converges to the jump and is left). Switching happens at interval boundaries, so
    ``g`` still moves in small steps (one interval of charging); the closest decision is kept and
    its residual ``ΔSOC`` reported (the fuel is charge-sustaining-corrected as for every strategy).
    """
    tol = prob.control.cs_tolerance_soc * 0.1
    c = prob.control.thermostat if fn.__name__ == "thermostat" else prob.control.power_follower
    lo, hi = c.soc_low, c.soc_high
    span = hi - lo
    tried: list[tuple[float, float, Decision]] = []

    def state(phi: float) -> tuple[float, bool]:
        phi = phi % 2.0
        return (hi - phi * span, False) if phi < 1.0 else (lo + (phi - 1.0) * span, True)

    def g(phi: float) -> float:
        s, flag = state(phi)
        d = fn(prob.with_soc_init(s, flag))
        end = float(soc_path(prob, prob.bus_power_w - d.genset_power_w, prob.dt_s, s)[-1])
        d.info["initial_flag"] = flag
        tried.append((phi, end - s, d))
        return end - s

    phis = np.linspace(0.0, 2.0, samples, endpoint=False)
    vals = [g(x) for x in phis]
    # bisect every sign change (a jump also changes sign; the continuous one reaches |g| ≤ tol)
    for i in range(samples):
        if min(abs(t[1]) for t in tried) <= tol:
            break
        a, b = phis[i], phis[i] + 2.0 / samples
        fa, fb = vals[i], vals[(i + 1) % samples]
        if fa * fb >= 0:
            continue
        for _ in range(max_iter):
            m = 0.5 * (a + b)
            fm = g(m)
            if abs(fm) <= tol or b - a < 1e-5:
                break
            if fm * fa > 0:
                a, fa = m, fm
            else:
                b = m
    _, r_best, d_best = min(tried, key=lambda t: abs(t[1]))
    info = dict(d_best.info)
    info.update(soc_iterated=True, soc_iteration_runs=len(tried), soc_iteration_residual=r_best)
    return Decision(genset_power_w=d_best.genset_power_w, engine_on=d_best.engine_on, soc_init=d_best.soc_init,
                    info=info)
