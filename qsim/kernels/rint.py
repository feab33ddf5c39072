"""Compiled solver of the Rint pack's SOC path (optional: needs ``numba``, the ``qsim-vehicle[fast]`` extra).

The state of a battery is truly sequential: the OCV and resistance of an interval are taken at its
mid-point SOC, which depends on every current before it *and* on its own current. Without a
compiler, :func:`qsim.battery.rint.rint` solves this as a fixed point over the whole array (about six
vectorised passes). This module solves the same equations step by step, which is exact in one
sweep of the trace:

    SOC_mid,k = SOC_{k-1} − ½·c_k·I_k,      c_k = η_k·Δt_k / Q      (η_k = η_c while charging, else 1)
    I_k       = 2·P_k / (OCV(SOC_mid,k) + √(OCV² − 4·R(SOC_mid,k)·P_k))
    SOC_k     = SOC_{k-1} − c_k·I_k

Within an interval the equation for ``I_k`` is again a fixed point, but its contraction factor is
the SOC change of half an interval times dOCV/dSOC / OCV (≈ 1e-5 for a car pack), so one to three
evaluations reach round-off. The iteration starts from the Rint current at the previous interval's
OCV and resistance (the SOC moves little in an interval), and each interval stops when its error
is below ``tol`` of its current (1e-10 by default: the array solver's tolerance, which it applies
relative to the largest current of the trajectory): after the first evaluation the error is bounded
from the tables' slopes (the derivative of the Rint quadratic's root), after later ones it is
estimated from the last two changes.

Infeasible intervals (``OCV² < 4·R·P``, more power than the pack can give) follow the array solver
exactly: the SOC the OCV is evaluated at carries the current ``2·P/OCV`` the iteration uses there,
while the reported SOC carries the current of maximum power ``OCV/2R`` — so both solvers return
the same numbers within the array solver's tolerance (``tests/battery/test_battery_rint.py`` checks it).

Interpolation is ``numpy.interp``'s: linear between table points, clamped at the ends; the search
starts from the previous interval's table segment. Variants (rows) are independent and solved one
after the other (its speed against the array solver's five or six passes: docs/internals.md,
"Measured speeds").
"""

from __future__ import annotations

import numba
import numpy as np

from qsim.battery.current import rint_current_a
from qsim.kernels.compile import kernel
from qsim.strategies.names import POWER_FOLLOWER, THERMOSTAT
from qsim.strategies.rule_formulas import flag_flips, genset_bounds_w
from qsim.strategies.rule_formulas import power_follower as follower_rule
from qsim.strategies.rule_formulas import thermostat as thermostat_rule


@numba.njit(cache=True, nogil=True)
def _interp(x, xp, fp, slope, j):
    """``numpy.interp(x, xp, fp)`` searching from index ``j`` (the previous step's); returns (y, j)."""
    n = xp.shape[0]
    if x <= xp[0]:
        return fp[0], j
    if x >= xp[n - 1]:
        return fp[n - 1], j
    while j > 0 and x < xp[j]:
        j -= 1
    while j < n - 2 and x >= xp[j + 1]:
        j += 1
    return fp[j] + slope[j] * (x - xp[j]), j


# numpy's error model: a row's first guess, from no pack yet (OCV and R 0), divides by zero and is
# discarded, instead of raising; the cache entry is keyed on the Rint current's source (kernel())
@kernel(nogil=True, error_model="numpy")
def soc_path(power, dt, soc0, rows, tol, xs, ocv_t, ocv_s, xr, r_t, r_s, out, infeasible_out,
             ctl, par, gen_out, on_out, events_out):
    """Solve the rows of ``power`` (M, T) in place into ``out`` (4, M, T: OCV, R, current, SOC at
    the end) and ``infeasible_out`` (M, T) (see the module text).

    ``dt`` (M, T) or (1, T) interval lengths; ``soc0`` (M,) or (1,) initial SOC; ``rows`` (M, 4) or
    (1, 4) the pack per row (:func:`row_params`): SOC change per coulomb on discharge ``1/Q`` and
    on charge ``η_c/Q``, cells in series, series/parallel; ``tol`` the error allowed in each
    current, relative to it; ``xs, ocv_t, ocv_s`` the OCV table (SOC, volts, slopes);
    ``xr, r_t, r_s`` the resistance table with the charge branch shifted by +2 in SOC.

    Per interval the iteration starts from the Rint current at the previous interval's OCV and
    resistance (or, where that pack cannot give the power, the current its terminal voltage would
    give, ``P/V``); the error after the first evaluation is bounded as ``|∂I/∂I₀|·d`` from the
    tables' slopes, after later ones estimated as ``d²/d_prev`` (the last two changes), and the
    interval stops when that is below ``tol`` of its current — one to three evaluations on a car pack.

    ``ctl`` 0: ``power`` is the pack's terminal power (``par``, ``gen_out``, ``on_out``,
    ``events_out`` unused). ``ctl`` 1 (thermostat) or 2 (power follower): ``power`` is a series
    hybrid's bus demand and the genset's share is decided in the same pass from the SOC at the
    start of each interval (:func:`hysteresis`, which gives ``par`` (M or 1, 11));
    the pack then carries the rest, and the genset output, engine state and number of charge-flag
    events go to ``gen_out`` (M, T), ``on_out`` (M, T) and ``events_out`` (M,). One loop for
    both, as the interval's solution is the same: an inlined helper doubled the time per interval.
    """
    m, t = power.shape
    for i in range(m):
        j = i if rows.shape[0] > 1 else 0
        d_row = i if dt.shape[0] > 1 else 0
        s_iter = soc0[i if soc0.shape[0] > 1 else 0]
        s_rep = s_iter
        a = 0
        ar = 0
        kv = rows[j, 2]
        kr = rows[j, 3]
        v_prev = 0.0
        o_prev = 0.0
        r_prev = 0.0
        # controller state: charge flag, engine state, start time of that state, time, events
        q = i if par.shape[0] > 1 else 0
        flag = False
        if ctl:
            flag = s_rep < par[q, 1] if par[q, 10] < 0.0 else par[q, 10] > 0.0
        state = False
        since = -np.inf
        now = 0.0
        events = 0
        for k in range(t):
            if ctl:
                b = power[i, k]
                lo, hi = genset_bounds_w(b, par[q, 4], par[q, 3], par[q, 5], par[q, 6])
                if ctl == 1:
                    pg, want = thermostat_rule(b, flag, par[q, 0], lo, hi, par[q, 3])
                else:
                    pg, want = follower_rule(b, flag, par[q, 0], par[q, 9], lo, hi, par[q, 3])
                if want != state and now >= since + (par[q, 7] if state else par[q, 8]) - 1e-9:
                    state = want
                    since = now
                if not state:
                    pg = 0.0
                gen_out[i, k] = pg
                on_out[i, k] = state
                now += dt[d_row, k]
                p = b - pg
            else:
                p = power[i, k]
            charging = p < 0.0
            c = rows[j, 1 if charging else 0] * dt[d_row, k]
            shift = 2.0 if charging else 0.0
            # first guess: the previous interval's OCV and resistance at this power (the SOC moves
            # little in one interval), else the current its terminal voltage would give
            cur, disc0 = rint_current_a(o_prev, r_prev, p)
            if not disc0 > 0.0:
                cur = p / v_prev if v_prev > 0.0 else 0.0
            d_old = -1.0  # no change measured yet
            o = 0.0
            r = 0.0
            disc = 0.0
            for _ in range(100):
                sm = s_iter - 0.5 * c * cur
                o, a = _interp(sm, xs, ocv_t, ocv_s, a)
                o *= kv
                r, ar = _interp(sm + shift, xr, r_t, r_s, ar)
                r *= kr
                new, disc = rint_current_a(o, r, p)
                d = abs(new - cur)
                cur = new
                if d * d <= tol * (1.0 + abs(new)) * d_old or d == 0.0:
                    break
                if d_old < 0.0 and disc > 0.0:
                    # after the first evaluation the contraction is not measured yet: bound it from the
                    # tables' slopes, |∂I/∂I₀| ≤ ½c·|I|·(|OCV'| + |I|·|R'|)/√(OCV² − 4RP) (the Rint
                    # quadratic differentiated; the slope of the located segment, which at a clamped
                    # end overstates it), and stop if the error it implies is already below tol
                    grow = 0.5 * c * abs(new) * (abs(ocv_s[a]) * kv + abs(new) * abs(r_s[ar]) * kr) / np.sqrt(disc)
                    if grow * d <= tol * (1.0 + abs(new)):
                        break
                d_old = d
            s_iter -= c * cur
            infeasible = disc < 0.0
            if infeasible:
                cur = o / (2.0 * r)
            s_rep -= c * cur
            v_prev = o - r * cur
            o_prev = o
            r_prev = r
            out[0, i, k] = o
            out[1, i, k] = r
            out[2, i, k] = cur
            out[3, i, k] = s_rep
            infeasible_out[i, k] = infeasible
            if ctl and flag_flips(s_rep, flag, par[q, 1], par[q, 2]):
                flag = not flag
                events += 1
        if ctl:
            events_out[i] = events


def tables(soc, ocv_v, r_x, r_ohm) -> tuple[np.ndarray, ...]:
    """The OCV and resistance tables as the kernel takes them: contiguous, with per-segment slopes
    (a repeated table point gives slope 0; np.interp never uses that empty segment), writable."""
    out = []
    for x, y in ((soc, ocv_v), (r_x, r_ohm)):
        x, y = _writable(x), _writable(y)  # a map's read-only arrays would compile a second version
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.diff(y) / np.diff(x)
        out += [x, y, np.where(np.isfinite(slope), slope, 0.0)]
    return tuple(out)


def row_params(q_c, eta_c, cells_series, series_per_parallel) -> np.ndarray:
    """The pack per row for :func:`soc_path`: (K, 4) of ``1/Q, η_c/Q, cells in series,
    series/parallel``; K = 1 when every parameter is a scalar, else the number of design variants
    (parameters shaped like the leading axes, with a trailing 1 as variants are stacked)."""
    cols = [np.asarray(v, dtype=np.float64) for v in (1.0 / np.asarray(q_c, dtype=np.float64),
                                                       np.divide(eta_c, q_c), cells_series, series_per_parallel)]
    cols = [c[..., 0] if c.ndim and c.shape[-1] == 1 else c for c in cols]
    lead = np.broadcast_shapes(*(c.shape for c in cols))
    return np.ascontiguousarray(np.stack([np.broadcast_to(c, lead).reshape(-1) for c in cols], axis=-1))


def _writable(a) -> np.ndarray:
    """A C-contiguous, writable float64 array (the one array type the kernel is compiled for; a
    read-only view, e.g. from ``broadcast_to``, would make numba compile a second version)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def solve(power_w, dt_s, soc_start, rows, table, tol=1e-10):
    """Run :func:`soc_path` on ``power_w`` (leading axes flattened to rows); ``rows`` from
    :func:`row_params` (one row, or one per variant), ``table`` from :func:`tables`.

    Returns ``(ocv_v, resistance_ohm, current_a, soc_end, infeasible)`` shaped like ``power_w``; the
    current is already the current of maximum power on infeasible intervals.
    """
    shape = power_w.shape
    t = shape[-1]
    p = _writable(power_w).reshape(-1, t)
    m = p.shape[0]
    if rows.shape[0] not in (1, m):
        raise ValueError(f"{rows.shape[0]} pack rows for {m} power rows")
    dt = np.asarray(dt_s, dtype=np.float64)
    # one time grid for every row (stacked variants: (1, T)) stays one row: no (M, T) copy of it
    dt = _writable(dt.reshape(1, t) if dt.size == t else np.broadcast_to(dt, shape).reshape(m, t))
    soc0 = _writable(soc_start).reshape(-1)
    if soc0.size not in (1, m):
        raise ValueError(f"{soc0.size} initial SOCs for {m} power rows")
    out = np.empty((4, m, t))
    infeasible = np.empty((m, t), dtype=np.bool_)
    soc_path(p, dt, soc0, rows, tol, *table, out, infeasible, 0, _NO_PAR, _NO_GEN, _NO_ON, _NO_EVENTS)
    ocv, r, cur, soc = (o.reshape(shape) for o in out)
    return ocv, r, cur, soc, infeasible.reshape(shape)


RULES = {THERMOSTAT: 1, POWER_FOLLOWER: 2}  # the controller codes of soc_path


def hysteresis(bus_w, dt_s, soc_start, rows, table, rule, *, level_w, soc_low, soc_high, discharge_max_w,
               charge_max_w, genset_min_w, genset_max_w, min_on_s, min_off_s, on_power_w=0.0,
               initial_flag=None, tol=1e-10):
    """A rule strategy of a series hybrid (``rule`` ``"thermostat"`` or ``"power_follower"``) over
    the bus demand ``bus_w`` (T,) or (M, T), decided step by step with the pack's SOC (the
    controller of :func:`soc_path`; :mod:`qsim.strategies.rules` for the rules).

    ``level_w`` is the thermostat's set power or the follower's charge power (added while the flag
    is up); the limits are the battery's terminal power limits and the genset's electric power
    range; ``initial_flag`` ``None`` starts the flag as ``SOC < soc_low``. Each value is a scalar
    or one per row (``(M,)`` or ``(M, 1)``, as stacked design variants are).

    Returns ``(genset_power_w, engine_on, flag_events, path)``: the first two shaped like the
    rows of ``bus_w``, the events per row, and the pack's solution the decisions saw for the battery
    power ``bus_w − genset_power_w`` — ``(OCV, R, current, SOC at the end, infeasible)`` as
    :func:`solve` returns it (so the chain's battery stage need not solve it again).
    """
    flag = -1.0 if initial_flag is None else float(bool(initial_flag))
    cols = [np.asarray(v, dtype=np.float64).reshape(-1) for v in
            (level_w, soc_low, soc_high, discharge_max_w, charge_max_w, genset_min_w, genset_max_w,
             min_on_s, min_off_s, on_power_w, flag)]
    k = max(c.size for c in cols)
    par = np.ascontiguousarray(np.stack([np.broadcast_to(c, (k,)) for c in cols], axis=-1))
    bus = _writable(bus_w)
    shape = bus.shape
    t = shape[-1]
    bus = bus.reshape(-1, t)
    m = max(bus.shape[0], rows.shape[0], par.shape[0], np.size(soc_start))
    if bus.shape[0] != m:
        bus = np.ascontiguousarray(np.broadcast_to(bus, (m, t)))
    for what, k in (("pack rows", rows.shape[0]), ("controller rows", par.shape[0]),
                    ("initial SOCs", np.size(soc_start))):
        if k not in (1, m):
            raise ValueError(f"{k} {what} for {m} bus rows")
    dt = np.asarray(dt_s, dtype=np.float64)
    dt = _writable(np.broadcast_to(dt, (m, t)) if dt.ndim > 1 and dt.shape[0] != 1 else dt.reshape(1, t))
    soc0 = _writable(soc_start).reshape(-1)
    out = np.empty((4, m, t))
    infeasible = np.empty((m, t), dtype=np.bool_)
    gen = np.empty((m, t))
    on = np.empty((m, t), dtype=np.bool_)
    events = np.zeros(m, dtype=np.int64)
    soc_path(bus, dt, soc0, rows, tol, *table, out, infeasible, RULES[rule], par, gen, on, events)
    lead = shape[:-1] if m == int(np.prod(shape[:-1])) else (m,)
    ocv, r, cur, soc = (o.reshape(lead + (t,)) for o in out)
    path = (ocv, r, cur, soc, infeasible.reshape(lead + (t,)))
    return gen.reshape(lead + (t,)), on.reshape(lead + (t,)), events.reshape(lead), path


# placeholders for the controller's arguments when there is none (ctl = 0)
_NO_PAR = np.zeros((1, 11))
_NO_GEN = np.zeros((1, 1))
_NO_ON = np.zeros((1, 1), dtype=np.bool_)
_NO_EVENTS = np.zeros(1, dtype=np.int64)


def _warm() -> None:
    """Load (or compile, the first time) the kernel now, at import: a sweep's worker server imports
    this module before it forks its workers, so they start with the machine code in memory."""
    one = np.ones((1, 1))
    tab = tables(np.array([0.0, 1.0]), np.array([3.0, 4.0]), np.array([0.0, 1.0, 2.0, 3.0]), np.full(4, 0.01))
    rows = row_params(3600.0, 1.0, 1.0, 1.0)
    solve(one, np.ones(1), 0.5, rows, tab)
    hysteresis(one, np.ones(1), 0.5, rows, tab, THERMOSTAT, level_w=1.0, soc_low=0.4, soc_high=0.6,
               discharge_max_w=1e3, charge_max_w=1e3, genset_min_w=0.0, genset_max_w=2.0, min_on_s=0.0,
               min_off_s=0.0)


_warm()
