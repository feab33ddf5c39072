"""Dynamic programming: the fuel-optimal genset schedule of a series hybrid over a known cycle.

Bellman's recursion on a uniform SOC grid (``soc_grid_points`` nodes over the battery window, the
initial SOC on a node), backwards in time, vectorised over the grid and the controls at each step::

    J_T(s) = 0 for s ≥ SOC_init,  K·(SOC_init - s) below         (charge-sustaining end constraint)
    J_t(m, s) = min over controls u allowed in engine mode m of
                 P_fuel(u)·Δt_t + [start]·m_start·LHV + J_{t+1}(m'(m, u), s'(s, u)) + penalties

Controls: engine off, or on at one of :meth:`qsim.strategies.problem.Problem.levels_w` (the genset minimum to
maximum power plus the best-efficiency point). ``s'`` is one interval of the Rint pack from ``s``
(:func:`qsim.strategies.problem.battery_step`); ``J_{t+1}`` is interpolated linearly between grid nodes.
Battery powers beyond the pack's limits cost ``BIG`` plus ``BIG`` per kW of excess
(:func:`qsim.strategies.problem.infeasible_penalty_w`) and SOCs leaving the grid ``BIG`` per cell: where
nothing is feasible the control closest to feasible is taken (the genset at full power) and the
chain flags the unserved power. The end constraint is an exact
penalty: ``K`` is 3 times the fuel value of stored energy (:func:`qsim.strategies.cs_correction.cs_factor`,
itself above the optimum's marginal value of charge, the co-state), so ending below ``SOC_init``
never pays and the optimum ends on it whenever it is reachable. A steeper ``K`` would not be
stricter, only worse: linear interpolation across the kink at ``SOC_init`` overestimates ``J`` in
that cell by up to ``K·ΔSOC_grid/2``, which pushes the schedule into a needless margin above it
(Sundström & Guzzella (2009), "A generic dynamic programming Matlab function", IEEE CCA, for the
formulation and the boundary issue; Bellman (1957)).

**Engine state.** With a start penalty or minimum on/off times (or ``engine_state = true``), the
state is (engine mode, SOC): the engine is off or on and has been so for ``c`` intervals
(``c`` capped at the minimum time in steps, ``ceil(t_min/Δt)`` with the cycle's median ``Δt`` —
exact for the usual 1 s cycles). Off for at least the minimum off time it may start (paying the
start fuel); on for at least the minimum on time it may stop. The cost grows with the number of
on-modes (about ``max(1, t_on,min/Δt)`` times the plain DP).

The forward pass starts at ``SOC_init`` (engine off) and, at every step, re-evaluates the
one-step-ahead costs at the actual SOC with the stored ``J_{t+1}`` (not the nearest node's
decision), so the trajectory is the one the grid model optimises. The chain then evaluates that
schedule with the plant battery; the difference between the DP's own fuel (``dp_model_fuel_g``)
and the chain's corrected fuel is the grid and the battery-model error.

Error from the grid: the value function is interpolated linearly between nodes ``ΔSOC_grid`` apart
while at low load the SOC moves a fraction of a cell per interval, so the interpolation error
diffuses along the cycle and shrinks only slowly with the grid. Measured on the bundled vehicle: the
500-node optimum is 0.01–0.02 % above the 2000-node one on UDDS, HWFET and US06, 0.07 % on NYCC
(tests/strategies/test_strategies.py states the tolerance it implies).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from qsim.battery.current import rint_current_a
from qsim.core.errors import OptionError
from qsim.strategies.cs_correction import cs_factor
from qsim.strategies.problem import BIG_W, Decision, Problem, battery_step, infeasible_penalty_w

F64 = NDArray[np.float64]


def soc_grid(lo: float, hi: float, points: int, anchor: float) -> F64:
    """Uniform grid of about ``points`` nodes on [lo, hi] with ``anchor`` exactly on a node."""
    ds = (hi - lo) / (points - 1)
    k = math.floor((anchor - lo) / ds + 1e-9)
    start = anchor - k * ds
    m = math.floor((hi - start) / ds + 1e-9) + 1
    return start + ds * np.arange(m)


def dp(prob: Problem) -> Decision:
    c = prob.control.dp
    g = prob.genset
    bat = prob.battery
    lo = c.soc_min if c.soc_min is not None else prob.soc_min
    hi = c.soc_max if c.soc_max is not None else prob.soc_max
    margin = min(1e-3, 0.01 * (hi - lo))  # keep the plant's SOC (mid-point model) inside the window
    lo, hi = lo + margin, hi - margin
    s0 = prob.soc_init
    if not lo <= s0 <= hi:
        raise OptionError(f"dp: initial SOC {s0:.4f} lies outside the DP grid [{lo:.4f}, {hi:.4f}]",
                          fix="start inside the battery's SOC window (control.dp.soc_min/soc_max)")
    grid = soc_grid(lo, hi, c.soc_grid_points, s0)
    n_grid = grid.size
    ds = grid[1] - grid[0]
    i0 = round((s0 - grid[0]) / ds)
    carry = c.engine_state if c.engine_state is not None else g.carries_engine_state

    lv = prob.levels_w()
    fuel_lv = g.line.fuel_power(lv)
    k_cs = cs_factor(bat, g.line, prob.soc_target, prob.charge_max_w)
    e_cell = ds * bat.capacity_c * float(bat.ocv_v(np.asarray(s0)))
    terminal_slope = 3.0 * k_cs * e_cell  # J per grid cell below SOC_init (exact penalty)
    j_end = terminal_slope * np.maximum(i0 - np.arange(n_grid), 0).astype(float)
    start_j = g.start_fuel_g * 1e-3 * g.engine.lhv_jpkg

    model = _GridModel(prob, grid)
    if carry:
        modes = _Modes(prob)
        decide = _Backward(model, modes, lv, fuel_lv, start_j)
        J = decide.run(j_end)
        p, on, soc, fuel_j = decide.forward(J, i0)
    else:
        J = _backward_free(model, lv, fuel_lv, j_end)
        p, on, soc, fuel_j = _forward_free(model, J, lv, fuel_lv, s0)
    info = {"dp_model_fuel_j": fuel_j, "dp_soc_grid_points": int(n_grid), "dp_soc_grid_step": float(ds),
            "dp_engine_state": bool(carry), "dp_levels": int(lv.size), "dp_soc": soc}
    return Decision(genset_power_w=p, engine_on=on, soc_init=s0, info=info)


class _GridModel:
    """One Rint interval from every grid node for a row of battery powers (the DP's inner kernel).

    ``J_{t+1}`` is looked up on a padded copy of the grid: ``pad`` cells on each side whose values
    rise by ``BIG_W·1 s`` per cell, so leaving the window costs a continuous, prohibitive penalty
    without a per-element test; ``pad`` covers the largest SOC step the pack can make in one interval.
    """

    def __init__(self, prob: Problem, grid: F64):
        bat = prob.battery
        self.prob = prob
        self.grid = grid
        self.n = grid.size
        self.ds = float(grid[1] - grid[0])
        ocv = bat.ocv_v(grid)
        self.ocv = ocv[:, None]
        r_d = bat.resistance_ohm(grid, np.zeros(grid.size, dtype=bool))
        r_c = bat.resistance_ohm(grid, np.ones(grid.size, dtype=bool))
        self.r_d, self.r_c = r_d[:, None], r_c[:, None]
        self.i_short = self.ocv / (2.0 * self.r_d)  # the current of maximum power, OCV/2R
        self.p_cap = float(np.min(ocv * ocv / (4.0 * r_d)))  # deliverable everywhere below this power
        self.scale = 1.0 / (bat.capacity_c * self.ds)  # SOC cells per coulomb
        self.eta_c = bat.eta_c
        i_max = float(np.max(ocv / (2.0 * np.minimum(r_d, r_c))))  # the largest current the pack can carry
        self.pad = math.ceil(i_max * float(np.max(prob.dt_s)) * self.scale) + 2
        self.node = (np.arange(grid.size, dtype=float) + self.pad)[:, None]
        self.top = self.n + 2 * self.pad - 1 - 1e-9
        self._r: dict[tuple[int, int], F64] = {}

    def padded(self, j: F64) -> tuple[F64, F64]:
        """(values, forward differences) of ``j`` on the padded grid."""
        ramp = BIG_W * (1.0 + np.arange(1, self.pad + 1))
        jp = np.concatenate((j[0] + ramp[::-1], j, j[-1] + ramp, [j[-1] + ramp[-1] + BIG_W]))
        return jp, np.diff(jp)

    def next_value(self, jp: tuple[F64, F64], power_w: F64, dt: float) -> F64:
        """``J_{t+1}(s'(s, P))`` (+ penalties) for every node × power, shape (N, U). The powers must
        be sorted in decreasing order (discharging columns first)."""
        u = power_w.size
        k = int(np.count_nonzero(power_w >= 0.0))
        r = self._r.get((k, u))
        if r is None:  # discharge resistance in the first k columns, charge resistance after
            r = self._r[k, u] = np.where(np.arange(u) < k, self.r_d, self.r_c)
        buf, disc = rint_current_a(self.ocv, r, power_w[None, :])
        risky = power_w[0] > self.p_cap
        if risky:  # beyond OCV²/4R the pack delivers what it can, OCV/2R (as the chain's battery)
            short = disc < 0.0
            np.copyto(buf, np.broadcast_to(self.i_short, buf.shape), where=short)
        a = np.where(power_w < 0.0, self.eta_c, 1.0) * (dt * self.scale)
        buf *= a[None, :]
        np.subtract(self.node, buf, out=buf)  # next position on the padded grid
        np.clip(buf, 0.0, self.top, out=buf)
        i = buf.astype(np.intp)
        buf -= i
        jv, dj = jp
        buf *= dj[i]
        buf += jv[i]
        p = self.prob
        bad = (power_w > p.discharge_max_w) | (-power_w > p.charge_max_w)
        if bad.any():  # graded: the least bad option is the closest to feasible
            buf += (infeasible_penalty_w(p, power_w, ~bad) * dt)[None, :]
        if risky:
            buf += np.where(short, BIG_W * dt, 0.0)
        return buf


def _backward_free(m: _GridModel, lv: F64, fuel_lv: F64, j_end: F64) -> F64:
    """Plain DP (no engine state): control 0 = off, 1… = levels (ascending). Returns J (T+1, N)."""
    p = m.prob
    n_t = p.n
    opts = np.concatenate(([0.0], lv))
    fuel = np.concatenate(([0.0], fuel_lv))
    J = np.empty((n_t + 1, m.n))
    J[n_t] = j_end
    bus, dt = p.bus_power_w, p.dt_s
    for t in range(n_t - 1, -1, -1):
        cost = m.next_value(m.padded(J[t + 1]), bus[t] - opts, dt[t])
        cost += (fuel * dt[t])[None, :]
        cost.min(axis=1, out=J[t])
    return J


def _one_step(m: _GridModel, soc: float, jp: tuple[F64, F64], power_w: F64, dt: float) -> tuple[F64, F64]:
    """``J_{t+1}(s')`` + penalties at one actual SOC for a row of battery powers (forward pass), on
    the same padded table as the backward pass."""
    p = m.prob
    nxt, _, ok = battery_step(p.battery, soc, power_w, dt, p.discharge_max_w, p.charge_max_w)
    pos = np.clip((nxt - m.grid[0]) / m.ds + m.pad, 0.0, m.top)
    i = pos.astype(np.intp)
    val = jp[0][i] + (pos - i) * jp[1][i]
    return val + infeasible_penalty_w(p, power_w, ok) * dt, nxt


def _forward_free(m: _GridModel, J: F64, lv: F64, fuel_lv: F64, s0: float):
    p = m.prob
    opts = np.concatenate(([0.0], lv))
    fuel = np.concatenate(([0.0], fuel_lv))
    n_t = p.n
    p_out = np.zeros(n_t)
    on = np.zeros(n_t, dtype=bool)
    soc = np.empty(n_t)
    s = s0
    fuel_j = 0.0
    bus, dt = p.bus_power_w, p.dt_s
    for t in range(n_t):
        val, nxt = _one_step(m, s, m.padded(J[t + 1]), bus[t] - opts, dt[t])
        i = int(np.argmin(val + fuel * dt[t]))
        p_out[t] = opts[i]
        on[t] = i > 0
        fuel_j += fuel[i] * dt[t]
        s = float(nxt[i])
        soc[t] = s
    return p_out, on, soc, fuel_j


class _Modes:
    """Engine modes (off for c intervals, on for c intervals; c capped at the minimum time in steps)."""

    def __init__(self, prob: Problem):
        g = prob.genset
        dt_ref = float(np.median(prob.dt_s))
        self.n_off = math.ceil(g.min_off_time_s / dt_ref - 1e-9) if g.min_off_time_s > 0 else 0
        self.n_on = math.ceil(g.min_on_time_s / dt_ref - 1e-9) if g.min_on_time_s > 0 else 0
        self.k = self.n_off + 1 + self.n_on + 1

    def off(self, c: int) -> int:
        return min(c, self.n_off)

    def on(self, c: int) -> int:
        return self.n_off + 1 + min(c, self.n_on)


class _Backward:
    """DP with the engine mode in the state; J has shape (T+1, K, N)."""

    def __init__(self, m: _GridModel, modes: _Modes, lv: F64, fuel_lv: F64, start_j: float):
        self.m, self.modes, self.lv, self.fuel_lv, self.start_j = m, modes, lv, fuel_lv, start_j

    def run(self, j_end: F64) -> F64:
        m, md = self.m, self.modes
        p = m.prob
        n_t, k = p.n, md.k
        dtype = np.float64 if k <= 4 else np.float32
        J = np.empty((n_t + 1, k, m.n), dtype=dtype)
        J[n_t] = j_end[None, :]
        bus, dt = p.bus_power_w, p.dt_s
        on_targets = sorted({md.on(c + 1) for c in range(md.n_on + 1)} | {md.on(1)})
        for t in range(n_t - 1, -1, -1):
            jn = J[t + 1].astype(np.float64, copy=False)
            pad = {mo: m.padded(jn[mo]) for mo in range(k)}
            v_off = {mo: m.next_value(pad[mo], np.array([bus[t]]), dt[t])[:, 0].copy() for mo in
                     sorted({md.off(c + 1) for c in range(md.n_off + 1)} | {md.off(1)})}
            v_on = {}
            for mo in on_targets:
                cost = m.next_value(pad[mo], bus[t] - self.lv, dt[t])
                cost += (self.fuel_lv * dt[t])[None, :]
                v_on[mo] = cost.min(axis=1)
            Jt = J[t]
            for c in range(md.n_off + 1):  # off modes
                stay = v_off[md.off(c + 1)]
                Jt[md.off(c)] = np.minimum(stay, v_on[md.on(1)] + self.start_j) if c >= md.n_off else stay
            for c in range(md.n_on + 1):  # on modes
                stay = v_on[md.on(c + 1)]
                Jt[md.on(c)] = np.minimum(stay, v_off[md.off(1)]) if c >= md.n_on else stay
        return J

    def forward(self, J: F64, i0: int):
        m, md = self.m, self.modes
        p = m.prob
        n_t = p.n
        bus, dt = p.bus_power_w, p.dt_s
        p_out = np.zeros(n_t)
        on_out = np.zeros(n_t, dtype=bool)
        soc = np.empty(n_t)
        s = float(m.grid[i0])
        state, c = False, md.n_off
        fuel_j = 0.0
        for t in range(n_t):
            jn = J[t + 1].astype(np.float64, copy=False)
            best = (np.inf, None)
            can_switch = c >= (md.n_on if state else md.n_off)
            # option: engine off next
            if not state or can_switch:
                mo = md.off(c + 1) if not state else md.off(1)
                val, nxt = _one_step(m, s, m.padded(jn[mo]), np.array([bus[t]]), dt[t])
                if val[0] < best[0]:
                    best = (float(val[0]), (False, 0.0, float(nxt[0]), 0.0))
            if state or can_switch:
                mo = md.on(c + 1) if state else md.on(1)
                val, nxt = _one_step(m, s, m.padded(jn[mo]), bus[t] - self.lv, dt[t])
                tot = val + self.fuel_lv * dt[t] + (0.0 if state else self.start_j)
                i = int(np.argmin(tot))
                if tot[i] < best[0]:
                    best = (float(tot[i]), (True, float(self.lv[i]), float(nxt[i]),
                                            self.fuel_lv[i] * dt[t] + (0.0 if state else self.start_j)))
            new_state, p_gen, s, f = best[1]
            c = c + 1 if new_state == state else 1
            state = new_state
            p_out[t], on_out[t], soc[t] = p_gen, state, s
            fuel_j += f
        return p_out, on_out, soc, fuel_j
