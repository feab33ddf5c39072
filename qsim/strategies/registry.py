"""The supervisory strategies of a series hybrid by name, and running one.

``[control] strategy`` (names declared in :mod:`qsim.strategies.names`): ``thermostat`` and
``power_follower`` (:mod:`qsim.strategies.rules`), ``ecms`` (:mod:`qsim.strategies.ecms`) and ``dp``
(:mod:`qsim.strategies.dp`). Each takes the shared :class:`qsim.strategies.problem.Problem` and
returns a :class:`qsim.strategies.problem.Decision`. The state that makes them sequential (SOC,
hysteresis flag, engine on/off timers) lives in one small function per strategy, documented there;
everything else is whole-cycle arrays.

Imports flow one way: this module imports the strategies, they import only
:mod:`qsim.strategies.problem` (and :mod:`qsim.strategies.names`). :func:`run` adds the
initial-SOC iteration of the rule strategies on request (:func:`iterate_soc`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from qsim.core.errors import OptionError, did_you_mean
from qsim.strategies.dp import dp
from qsim.strategies.ecms import ecms
from qsim.strategies.names import DP, ECMS, NAMES, POWER_FOLLOWER, RULE_BASED, THERMOSTAT
from qsim.strategies.problem import Decision, Problem, soc_path
from qsim.strategies.rules import power_follower, thermostat

__all__ = ["NAMES", "RULE_BASED", "STRATEGIES", "check_name", "iterate_soc", "run"]

STRATEGIES: dict[str, Callable[[Problem], Decision]] = {
    THERMOSTAT: thermostat, POWER_FOLLOWER: power_follower, ECMS: ecms, DP: dp}


def check_name(name: str) -> str:
    if name not in NAMES:
        hint = did_you_mean(name, NAMES)
        raise OptionError(f"unknown strategy {name!r}", fix=hint or f"use one of {', '.join(NAMES)}")
    return name


def run(prob: Problem, name: str) -> Decision:
    """Run strategy ``name`` (with the initial-SOC iteration for rule strategies if requested)."""
    check_name(name)
    if name in RULE_BASED and prob.control.soc_iteration:
        return iterate_soc(prob, name)
    return STRATEGIES[name](prob)


def iterate_soc(prob: Problem, name: str, samples: int = 16, max_iter: int = 12) -> Decision:
    """The initial state at which the rule strategy ``name`` ends the cycle at its initial SOC.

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
    fn = STRATEGIES[name]
    c = prob.control.thermostat if name == THERMOSTAT else prob.control.power_follower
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
