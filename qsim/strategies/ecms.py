"""Equivalent consumption minimisation strategy (ECMS) for a series hybrid.

At every interval the genset output ``u`` — off, or one of the levels of
:meth:`qsim.strategies.problem.Problem.levels_w` — that minimises the equivalent power

    H(u) = P_fuel(u) + s·P_stored(P_bus - u)

where ``P_fuel`` is the operating line's fuel power (0 when off) and ``P_stored`` the battery's
stored-energy release for the terminal power ``P_bus - u`` (``OCV·η·I``, battery losses included;
negative while charging). Infeasible battery powers carry a penalty. Paganelli et al. (2002),
"Equivalent consumption minimization strategy for parallel hybrid powertrains", IEEE VTC; Serrao,
Onori & Rizzoni (2011), "A comparative analysis of energy management strategies for hybrid electric
vehicles", J. Dyn. Sys. Meas. Control 133, 031012 (ECMS as the instantaneous form of Pontryagin's
minimum principle, ``s`` the co-state in fuel units).

**Without the SOC penalty** (default) the decision depends on the SOC only through OCV and R, which
vary little inside a charge-sustaining window: the battery terms are evaluated at ``soc_target`` for
all intervals at once, so one evaluation is a few ``(T × levels)`` array operations and there is no
time loop. The equivalence factor ``s`` is found so that the cycle ends charge-sustaining:
``g(s) = SOC_end(s) - SOC_init = 0``, with ``SOC_end`` from the chain's own battery
(:func:`qsim.strategies.problem.soc_path`); ``g`` rises with ``s`` (dearer battery energy → more charging),
the root is bracketed from ``s₀ = 1/(η_genset,best·η_c)`` and refined by the Illinois variant of
regula falsi. ``g`` is a step function (discrete levels), so the search stops at ``|g| ≤ tol`` or
where the bracket has closed, and the residual is reported. ``equivalence_factor`` fixes ``s``.

**With the SOC penalty** ``s(SOC) = s·(1 - k·((SOC - SOC_target)/(ΔSOC_window/2))³)`` (Onori, Serrao &
Rizzoni 2016, *Hybrid Electric Vehicles: Energy Management Strategies*, §5) the decision needs the
SOC: :func:`_penalised_run` is a loop over time steps (state: SOC, engine timers), each step
vectorised over the levels; slower, and reported separately in the benchmark.

Minimum on/off times: without the penalty the wanted on/off sequence (``H_on < H_off``) is passed
through :func:`qsim.strategies.problem.enforce_min_times`; a forced-on interval runs at its best on-level.
Start fuel is not in the instantaneous cost (it has no memory); it is counted in the result.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from qsim.battery.current import rint_current_a
from qsim.strategies.problem import Decision, Problem, battery_step, enforce_min_times, infeasible_penalty_w, soc_path

F64 = NDArray[np.float64]


def _tables(prob: Problem):
    """Per interval and level, at ``soc_target``: the s-independent part of H and the stored power
    when on, (T, levels) in float32 (decisions only compare them); the SOC drop when on (T, levels);
    the same three for the engine off, (T,). Infeasible battery powers carry
    :func:`qsim.strategies.problem.infeasible_penalty_w`. (The Rint relations of
    :func:`qsim.strategies.problem.battery_step` at one SOC, without its per-interval SOC.)"""
    lv = prob.levels_w()
    fuel = prob.genset.line.fuel_power(lv)
    bus = prob.bus_power_w
    bat = prob.battery
    soc = prob.soc_target
    ocv = float(bat.ocv_v(np.asarray(soc)))
    r_d, r_c = float(bat.resistance_ohm(soc, False)), float(bat.resistance_ohm(soc, True))
    p_dis, p_chg = prob.discharge_max_w, prob.charge_max_w

    def battery(p):
        chg = p < 0.0
        cur, disc = rint_current_a(ocv, np.where(chg, r_c, r_d), p)
        ok = None
        if p.max() > p_dis or p.min() < -p_chg or disc.min() < 0.0:
            ok = (p <= p_dis) & (p >= -p_chg) & (disc >= 0.0)
        cur *= np.where(chg, bat.eta_c, 1.0)  # η·I: the charge into or out of the store
        return cur, ok

    p_on = np.subtract.outer(bus, lv)
    cur_on, ok_on = battery(p_on)
    cur_off, ok_off = battery(bus)
    st_on = np.multiply(cur_on, ocv, dtype=np.float32)
    drop_on = cur_on
    drop_on *= (prob.dt_s / bat.capacity_c)[:, None]
    h_on = np.broadcast_to(fuel.astype(np.float32)[None, :], st_on.shape).copy()
    if ok_on is not None:
        bad = ~ok_on
        h_on[bad] += infeasible_penalty_w(prob, p_on[bad], False).astype(np.float32)
    pen_off = np.zeros(bus.shape) if ok_off is None else infeasible_penalty_w(prob, bus, ok_off)
    return lv, h_on, st_on, drop_on, ocv * cur_off, pen_off, cur_off * (prob.dt_s / bat.capacity_c)


def ecms(prob: Problem) -> Decision:
    c = prob.control.ecms
    if c.soc_penalty > 0.0:
        return _ecms_penalised(prob)
    lv, h_fix, st_on, drop_on, st_off, pen_off, drop_off = _tables(prob)
    g = prob.genset
    rows = np.arange(prob.n)
    timed = g.min_on_time_s > 0.0 or g.min_off_time_s > 0.0

    buf = np.empty_like(h_fix)
    # Each option's H is a line in s, so per interval the chosen option's slope (its stored power)
    # never rises with s: where the decisions at two factors a < b agree, they are the same for every
    # s between. Once the search has such a pair, only the intervals where they differ (a few per
    # cent) are re-decided ("narrow"): most of the search costs almost nothing.
    full: list[tuple[float, NDArray[np.intp], NDArray[np.bool_]]] = []  # decided (s, best, on)
    narrow: list = []  # [a, b, rows that differ, best at a, on at a]

    def raw(s: float):
        if narrow and narrow[0] < s < narrow[1]:
            _, _, d, best_a, on_a = narrow
            h = st_on[d] * np.float32(s) + h_fix[d]
            b = np.argmin(h, axis=1)
            best, on = best_a.copy(), on_a.copy()
            best[d] = b
            on[d] = h[np.arange(d.size), b] < s * st_off[d] + pen_off[d]
            full.append((s, best, on))  # as exact as a full evaluation
            return best, on
        np.multiply(st_on, np.float32(s), out=buf)
        np.add(buf, h_fix, out=buf)
        best = np.argmin(buf, axis=1)
        on = buf[rows, best] < s * st_off + pen_off
        full.append((s, best, on))
        return best, on

    def narrow_to(a: float, b: float) -> None:
        """Re-decide only where the decisions at ``a`` and ``b`` (both evaluated) differ."""
        da = next(t for t in full if t[0] == a)
        db = next(t for t in full if t[0] == b)
        d = np.flatnonzero((da[1] != db[1]) | (da[2] != db[2]))
        narrow[:] = [a, b, d, da[1], da[2]]

    def decide(s: float):
        best, on = raw(s)
        if timed:
            on = enforce_min_times(on, prob.dt_s, g.min_on_time_s, g.min_off_time_s)
        return best, on

    def schedule(s: float):
        best, on = decide(s)
        return np.where(on, lv[best], 0.0), on

    def true_gap(s: float) -> float:
        p, _ = schedule(s)
        return float(soc_path(prob, prob.bus_power_w - p, prob.dt_s, prob.soc_init)[-1]) - prob.soc_init

    if c.equivalence_factor is not None:
        s = c.equivalence_factor
        p, on = schedule(s)
        return Decision(genset_power_w=p, engine_on=on, soc_init=prob.soc_init,
                        info={"equivalence_factor": s, "ecms_evaluations": 1, "ecms_residual_soc": true_gap(s)})
    # root of the nominal SOC change (battery at soc_target: no battery pass per evaluation), then
    # shifted by the difference to the chain's battery at that factor (nearly independent of s)
    tol = 0.1 * prob.control.cs_tolerance_soc
    offset = 0.0

    def nominal_of(best, on) -> float:
        return -float(np.sum(np.where(on, drop_on[rows, best], drop_off))) + offset

    signs: dict[float, float] = {}

    def nominal(s: float):
        n_full = len(full)
        best, on = decide(s)
        val = nominal_of(best, on)
        if len(full) > n_full:  # a new factor: narrow to the tightest bracket known
            signs[s] = val
            lo = [x for x, v in signs.items() if v < 0]
            hi = [x for x, v in signs.items() if v > 0]
            if lo and hi and max(lo) < min(hi):
                narrow_to(max(lo), min(hi))
        return val, (best, on)

    s = initial_factor(prob)
    evals = 0
    for _ in range(3):
        s, (r, (best, on)), n, bracket = find_equivalence_factor(nominal, s, tol=0.5 * tol)
        evals += n
        if abs(r) > 0.5 * tol and bracket is not None and not timed:
            best, on = _mix(decide, bracket, nominal_of, drop_on, drop_off)
        p = np.where(on, lv[best], 0.0)
        gap = float(soc_path(prob, prob.bus_power_w - p, prob.dt_s, prob.soc_init)[-1]) - prob.soc_init
        if abs(gap) <= tol:
            break
        offset += gap - nominal_of(best, on)
    return Decision(genset_power_w=p, engine_on=on, soc_init=prob.soc_init,
                    info={"equivalence_factor": s, "ecms_evaluations": evals, "ecms_residual_soc": gap})


def _mix(decide, bracket, nominal_of, drop_on, drop_off):
    """At a jump of the end SOC in ``s`` (many intervals tie at once), take the decisions of the
    bracket's upper end for the first intervals in which the two ends differ, as many as bring the
    nominal SOC change closest to zero; at a tie both choices cost the same ``H``."""
    (sa, _), (sb, _) = bracket
    ba, oa = decide(sa)
    bb, ob = decide(sb)
    rows = np.arange(ba.size)
    da = np.where(oa, drop_on[rows, ba], drop_off)
    db = np.where(ob, drop_on[rows, bb], drop_off)
    diff = np.flatnonzero((ba != bb) | (oa != ob))
    g_a = nominal_of(ba, oa)
    cum = np.concatenate(([g_a], g_a - np.cumsum(db[diff] - da[diff])))
    k = int(np.argmin(np.abs(cum)))
    best, on = ba.copy(), oa.copy()
    best[diff[:k]] = bb[diff[:k]]
    on[diff[:k]] = ob[diff[:k]]
    return best, on


def initial_factor(prob: Problem) -> float:
    """Start of the search: ``s₀ = 1/(η_genset,best·η_c)``, the fuel per unit of stored energy made at the
    genset's best point (Coulombic loss only: at the margin the ohmic loss is small)."""
    return 1.0 / (prob.genset.line.best_efficiency * prob.battery.eta_c)


def find_equivalence_factor(fn, s0: float, tol: float, max_eval: int = 40, rel_width: float = 1e-4):
    """Root of the rising function ``fn(s)[0]`` by bracketing from ``s0`` and Illinois regula falsi.

    Stops at ``|fn| ≤ tol`` or when the bracket is narrower than ``rel_width·s``. Returns
    ``(s, fn(s), evaluations, bracket)`` for the ``s`` with the smallest ``|fn(s)[0]|`` seen, where
    ``bracket`` is ``((a, fn(a)), (b, fn(b)))`` with ``fn(a) > 0 > fn(b)``, or ``None``.
    """
    seen: list[tuple[float, tuple]] = []

    def f(s: float) -> float:
        out = fn(s)
        seen.append((s, out))
        return out[0]

    def best():
        s, out = min(seen, key=lambda t: abs(t[1][0]))
        pos = [t for t in seen if t[1][0] > 0]
        neg = [t for t in seen if t[1][0] < 0]
        bracket = None
        if pos and neg:
            bracket = (min(pos, key=lambda t: t[0]), max(neg, key=lambda t: t[0]))  # g rises with s
        return s, out, len(seen), bracket

    a, fa = s0, f(s0)
    if abs(fa) <= tol:
        return best()
    # bracket: g rises with s; step the factor up (if ending low) or down (if ending high)
    step = 1.03
    b, fb = a, fa
    while np.sign(fb) == np.sign(fa) and len(seen) < max_eval:
        b = b * step if fa < 0 else b / step
        fb = f(b)
        if abs(fb) <= tol:
            return best()
        if np.sign(fb) == np.sign(fa):
            a, fa = b, fb
            step = min(step * step, 4.0)
    if np.sign(fb) == np.sign(fa):
        return best()  # no sign change within the search: report the residual
    side = 0
    while len(seen) < max_eval and abs(b - a) > rel_width * abs(a):
        m = (a * fb - b * fa) / (fb - fa)
        if not (min(a, b) < m < max(a, b)):
            m = 0.5 * (a + b)
        fm = f(m)
        if abs(fm) <= tol:
            break
        if np.sign(fm) == np.sign(fb):
            b, fb = m, fm
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = m, fm
            if side == 1:
                fb *= 0.5
            side = 1
    return best()


def _ecms_penalised(prob: Problem) -> Decision:
    c = prob.control.ecms
    s0 = c.equivalence_factor
    if s0 is not None:
        p, on, soc_end = _penalised_run(prob, s0)
        return Decision(genset_power_w=p, engine_on=on, soc_init=prob.soc_init,
                        info={"equivalence_factor": s0, "ecms_evaluations": 1,
                              "ecms_residual_soc": soc_end - prob.soc_init})

    def end_gap(s: float):
        p, on, _ = _penalised_run(prob, s)
        soc = soc_path(prob, prob.bus_power_w - p, prob.dt_s, prob.soc_init)
        return float(soc[-1]) - prob.soc_init, p, on

    start = initial_factor(prob)
    s, (gap, p, on), evals, _ = find_equivalence_factor(end_gap, start, tol=0.1 * prob.control.cs_tolerance_soc)
    return Decision(genset_power_w=p, engine_on=on, soc_init=prob.soc_init,
                    info={"equivalence_factor": s, "ecms_evaluations": evals, "ecms_residual_soc": gap,
                          "ecms_soc_penalty": c.soc_penalty})


def _penalised_run(prob: Problem, s: float):
    """ECMS with the SOC-dependent factor: the one time loop (state: SOC, engine state and its age)."""
    c = prob.control.ecms
    g = prob.genset
    lv = prob.levels_w()
    fuel = np.concatenate(([0.0], g.line.fuel_power(lv)))  # option 0 = engine off
    opts = np.concatenate(([0.0], lv))
    half = 0.5 * (prob.soc_max - prob.soc_min)
    n = prob.n
    p_out = np.zeros(n)
    on_out = np.zeros(n, dtype=bool)
    soc = prob.soc_init
    state, age = False, np.inf
    bus, dt = prob.bus_power_w, prob.dt_s
    for t in range(n):
        se = s * (1.0 - c.soc_penalty * ((soc - prob.soc_target) / half) ** 3)
        nxt, st, ok = battery_step(prob.battery, soc, bus[t] - opts, dt[t], prob.discharge_max_w, prob.charge_max_w)
        h = fuel + se * st + infeasible_penalty_w(prob, bus[t] - opts, ok)
        i_on = 1 + int(np.argmin(h[1:]))
        want = h[i_on] < h[0]
        if want != state and age < (g.min_on_time_s if state else g.min_off_time_s) - 1e-9:
            want = state
        i = i_on if want else 0
        if want != state:
            state, age = want, 0.0
        age += dt[t]
        p_out[t] = opts[i]
        on_out[t] = want
        soc = float(nxt[i])
    return p_out, on_out, soc
