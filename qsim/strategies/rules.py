"""Rule-based supervisory strategies of a series hybrid: ``thermostat`` and ``power_follower``.

Both carry one piece of state, a charge flag with SOC hysteresis: it is raised when the SOC at the
start of an interval is below ``soc_low`` and lowered when it is above ``soc_high``.

* **thermostat** (ADVISOR's series "thermostat" control): the engine runs while the flag is up, at
  ``power_w`` (default: the operating line's best-efficiency point), and is off otherwise.
* **power_follower**: the genset follows the bus demand, ``P_gen = P_bus + flag·P_charge``, within its
  minimum and maximum power; it runs while that request is at least ``on_power_w`` (default: the
  lowest power at which the genset reaches 90 % of its best efficiency) or the flag is up, and is
  off below (the battery then serves the bus alone). The flag is the SOC feedback.

In both, while running the genset output is held inside :func:`qsim.strategies.problem.power_bounds` (the
battery's charge and discharge power limits), and the engine is also on wherever the bus demand
exceeds the battery's discharge limit (the battery alone cannot serve it); the genset's minimum on
and off times apply (:func:`qsim.strategies.problem.enforce_min_times`).

The sequential part is :func:`_hysteresis_run`, a loop over the flag's switching events rather
than over time steps: from the current interval it evaluates the rest of the cycle (in chunks of
``CHUNK`` intervals) with the flag held, computes that SOC trajectory with the chain's own battery
(:func:`qsim.strategies.problem.soc_tracks`, continued from the previous piece's state), finds the first threshold crossing with an array search, keeps
the intervals up to it and flips the flag there. So the SOC the flag reacts to is exactly the SOC the
chain reports afterwards.

When the compiled solver is in use (:mod:`qsim.kernels.choice`: ``QSIM_KERNELS=numba``, or a large sweep
with numba installed) both rules run step by step instead, in the same compiled pass as the pack's
SOC (:func:`qsim.kernels.rint.hysteresis`): the same decisions (one interval's SOC is solved to the
same tolerance either way), faster, and for design variants stacked on a leading axis
too — which is how a sweep evaluates series hybrids in array passes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from qsim.kernels import choice as kernels
from qsim.strategies import rule_formulas as rule
from qsim.strategies.names import POWER_FOLLOWER, THERMOSTAT
from qsim.strategies.problem import Decision, Problem, enforce_min_times, power_bounds, soc_tracks

F64 = NDArray[np.float64]
CHUNK = 1024  # intervals evaluated per look-ahead while searching for the next switching event

# (flag, slice of the cycle) → (genset output if running, engine wanted on)
Planner = Callable[[bool, slice], tuple[F64, NDArray[np.bool_]]]


def thermostat(prob: Problem) -> Decision:
    c = prob.control.thermostat
    line = prob.genset.line
    p_set = float(np.clip(c.power_w if c.power_w is not None else line.best_power_w, 0.0, line.max_power_w))
    bus = prob.bus_power_w

    def plan(flag: bool, sl: slice):
        b = bus[sl]
        lo, hi = power_bounds(prob, b)
        return rule.thermostat(b, flag, p_set, lo, hi, prob.discharge_max_w)

    p, on, events, path = _hysteresis(prob, THERMOSTAT, c.soc_low, c.soc_high, p_set, plan)
    return Decision(genset_power_w=p, engine_on=on, soc_init=prob.soc_init,
                    info={"genset_set_power_w": p_set, "flag_events": events, "battery_path": path})


def follower_levels(prob: Problem) -> tuple[float, float]:
    """(on_power_w, charge_power_w) of the power follower, defaults filled in (module docstring)."""
    c = prob.control.power_follower
    line = prob.genset.line
    if c.on_power_w is not None:
        p_on = c.on_power_w
    else:
        good = np.flatnonzero(line.efficiency >= 0.9 * line.best_efficiency)
        p_on = float(line.power_w[good[0]])
    p_chg = c.charge_power_w if c.charge_power_w is not None else 0.5 * line.best_power_w
    return float(p_on), float(p_chg)


def power_follower(prob: Problem) -> Decision:
    c = prob.control.power_follower
    p_on, p_chg = follower_levels(prob)
    bus = prob.bus_power_w

    def plan(flag: bool, sl: slice):
        b = bus[sl]
        lo, hi = power_bounds(prob, b)
        return rule.power_follower(b, flag, p_chg, p_on, lo, hi, prob.discharge_max_w)

    p, on, events, path = _hysteresis(prob, POWER_FOLLOWER, c.soc_low, c.soc_high, p_chg, plan, p_on)
    return Decision(genset_power_w=p, engine_on=on, soc_init=prob.soc_init,
                    info={"on_power_w": p_on, "charge_power_w": p_chg, "flag_events": events, "battery_path": path})


def compiled(prob: Problem) -> bool:
    """Whether the rule strategies run compiled for ``prob`` (:func:`qsim.kernels.choice.rule_solver`
    gives a solver and the strategies' pack is the chain's Rint model): then the bus demand may
    also carry design variants on a leading axis."""
    return prob.plant is None and kernels.rule_solver() is not None


def _hysteresis(prob: Problem, rule: str, soc_low: float, soc_high: float, level_w: float, plan: Planner,
                on_power_w: float = 0.0):
    """(genset power, engine on, flag events, the pack's solution or None): compiled in one pass
    with the pack's SOC when :func:`compiled`, else by the event loop :func:`_hysteresis_run`. Both implement the same rule
    (the per-interval decisions are the formulas of :mod:`qsim.strategies.rule_formulas` in both;
    the minimum on/off times an event loop here, a step there); ``tests/powertrains/test_series_compiled.py``
    checks that they decide alike."""
    if not compiled(prob):
        return (*_hysteresis_run(prob, soc_low, soc_high, plan), None)
    g, b = prob.genset, prob.battery
    p, on, events, path = kernels.rule_solver()(
        prob.bus_power_w, prob.dt_s, prob.soc_init, b._kernel_rows, b._kernel_tables, rule, level_w=level_w,
        soc_low=soc_low, soc_high=soc_high, discharge_max_w=prob.discharge_max_w, charge_max_w=prob.charge_max_w,
        genset_min_w=g.min_power_w, genset_max_w=g.max_power_w, min_on_s=g.min_on_time_s,
        min_off_s=g.min_off_time_s, on_power_w=on_power_w, initial_flag=prob.initial_flag)
    return p, on, (int(events) if np.ndim(events) == 0 else events), path


def _hysteresis_run(prob: Problem, soc_low: float, soc_high: float, plan: Planner):
    """The charge flag's switching events, and the genset power and engine state they give.

    State: the flag, the SOC, and the engine state with the time it has been in it (for the minimum
    on/off times). Loop: hold the flag, plan a look-ahead chunk, get its SOC from the battery, find
    the first interval whose end SOC crosses the threshold that flips the flag (the flag applies
    from the next interval, which starts at that SOC), keep the chunk up to there. Returns
    (genset power, engine on, number of flag events).
    """
    g = prob.genset
    n = prob.n
    dt = prob.dt_s
    bus = prob.bus_power_w
    p_out = np.zeros(n)
    on_out = np.zeros(n, dtype=bool)
    soc = soc_it = prob.soc_init  # reported SOC, and the one the OCV is evaluated at (qsim.battery.rint)
    flag = (soc < soc_low) if prob.initial_flag is None else bool(prob.initial_flag)
    prev_on, elapsed = False, np.inf
    k, events = 0, 0
    while k < n:
        end = min(n, k + CHUNK)
        sl = slice(k, end)
        p, want = plan(flag, sl)
        on = enforce_min_times(want, dt[sl], g.min_on_time_s, g.min_off_time_s, prev_on, elapsed)
        p = np.where(on, p, 0.0)
        s, s_it = soc_tracks(prob, bus[sl] - p, dt[sl], soc, soc_it)
        cross = rule.flag_flips(s, flag, soc_low, soc_high)
        hit = np.flatnonzero(cross)
        m = int(hit[0]) + 1 if hit.size else end - k  # intervals kept
        p_out[k:k + m] = p[:m]
        on_out[k:k + m] = on[:m]
        soc, soc_it = float(s[m - 1]), float(s_it[m - 1])
        kept = on[:m]
        changes = np.flatnonzero(kept[1:] != kept[:-1])
        if changes.size == 0 and bool(kept[0]) == prev_on:
            elapsed = elapsed + float(np.sum(dt[k:k + m]))
        else:
            first = int(changes[-1]) + 1 if changes.size else 0
            elapsed = float(np.sum(dt[k + first:k + m]))
        prev_on = bool(kept[-1])
        if hit.size:
            flag = not flag
            events += 1
        k += m
    return p_out, on_out, events
