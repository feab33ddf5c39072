"""Fit the ``rc`` (and ``kibam``) cell models to a cycler log, e.g. an HPPC test.

**Log and sign.** :func:`read_cycler_csv` maps a cycler CSV (``Time(s)``, ``Current(A)``,
``Voltage(V)``, optional ``Mode`` and ``Step``) to qsim's names and sign (current positive =
discharge). Cyclers differ in sign; by default it is read off the log itself: the median current
of the ``CHRG`` rows is positive in the ORNL Nissan Leaf log (and the voltage rises during them),
so its ``Current(A)`` is charge-positive and is negated.

**Intervals.** Sample ``k`` closes interval ``(t[k-1], t[k]]``; the current logged at ``t[k]`` is
taken to have flowed over that interval (zero-order hold, the convention of
:func:`qsim.battery.rc.first_order_response`) and the logged voltage is compared with the model's
instantaneous ``end_voltage_v``. The fit starts at the end of the first rest of at least
``min_rest_s`` (cell relaxed, branch voltages zero, SOC ``soc_init`` — 1 for an HPPC test that
starts from a full charge). SOC is counted from the current with Coulombic efficiency 1; the
capacity defaults to the net charge removed from that start to the end of the log, i.e. the log
is assumed to end at the discharge cut-off, as an HPPC test does.

**OCV.** Unless a table is given, OCV(SOC) is the voltage at the end of every rest of at least
``min_rest_s`` (plus the starting point), interpolated by a monotone piecewise-cubic
(PCHIP, Fritsch & Carlson 1980, SIAM J. Numer. Anal. 17(2)) resampled onto a 1 % SOC grid, and
continued linearly with its end slope below the lowest rest point. Samples more than ``soc_margin`` below the lowest
rest point — the final discharge to the cut-off, where the OCV was never measured — are simulated
but not fitted.

**Parameters: global, not per SOC point.** One R0 and one set of branches ``(r_i, τ_i)`` for the
whole SOC range. Reasons: (1) a branch capacitance that varied with SOC would change the stored
``½·C·v²`` at zero current and break the rc model's exact energy balance; (2) the ORNL pulse
analysis of this very log (``maps/nissan_leaf_2013_cell.csv``) shows the 30-s discharge resistance
within 2.47–2.87 mΩ over 0.16–0.90 SOC, i.e. nearly SOC-independent; (3) per-SOC fits of
30-s pulses cannot identify the time constants of minutes that the 1-h rests reveal.

**Method.** The model voltage ``OCV(SOC) - R0·I - Σ r_i·w_i(τ_i)`` is linear in the resistances
for given time constants (``w_i`` is the unit-resistance branch response), so the problem is
separable (variable projection, Golub & Pereyra 1973, SIAM J. Numer. Anal. 10(2)): for each trial
``τ`` the resistances are the non-negative least-squares solution (``scipy.optimize.nnls``), and
``scipy.optimize.least_squares`` searches ``log τ``. The reported RMSE is recomputed by running
:func:`qsim.battery.rc.rc_current` with the fitted :class:`~qsim.battery.rc.RCParams`.
The Rint comparison fits R0 alone on the same samples and OCV.

Command line: ``python3 -m qsim.battery.fit tests/data/nissan_leaf_hppc_25C.csv``.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from qsim.battery.kibam import KibamParams, kibam_current
from qsim.battery.rc import RCParams, first_order_response, rc_current
from qsim.battery.rint import CellTable, RintParams
from qsim.core.errors import QsimError

F64 = NDArray[np.float64]

COLUMNS = {"time_s": "Time(s)", "current_a": "Current(A)", "voltage_v": "Voltage(V)"}
OPTIONAL = {"mode": "Mode", "step": "Step"}


@dataclass(frozen=True)
class CyclerLog:
    """A cycler log in qsim's names and sign (current positive = discharge)."""

    time_s: F64
    current_a: F64
    voltage_v: F64
    mode: tuple[str, ...] | None = None  # CHRG / DCHG / REST per sample, if logged
    source: str = ""


@dataclass(frozen=True)
class RCFit:
    """Result of :func:`fit_rc` (cell level: ``cells_series = cells_parallel = 1``)."""

    params: RCParams
    rmse_v: float  # rc model, over the fitted samples
    rint_rmse_v: float  # best R0-only model on the same samples and OCV
    rint_r0_ohm: float
    residual_v: F64  # model - measured end voltage, every interval of the window (NaN where not fitted)
    time_s: F64  # end of each interval of the window
    soc: F64  # at the end of each interval
    n_fitted: int


@dataclass(frozen=True)
class KibamFit:
    """Result of :func:`fit_kibam` (cell level)."""

    params: KibamParams
    rmse_v: float
    rint_rmse_v: float
    n_fitted: int


def read_cycler_csv(path: str | Path, charge_positive: bool | None = None) -> CyclerLog:
    """Read a cycler CSV; ``charge_positive=None`` infers the sign from the ``Mode`` column."""
    path = Path(path)
    if not path.is_file():
        raise QsimError("no such cycler log", file=str(path), fix="give the path of a CSV file")
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise QsimError("empty cycler log", file=str(path))
    header = [h.strip() for h in rows[0]]
    idx = {}
    for key, name in {**COLUMNS, **OPTIONAL}.items():
        if name in header:
            idx[key] = header.index(name)
        elif key in COLUMNS:
            found = ", ".join(h for h in header if h)
            raise QsimError(f"column '{name}' missing", file=str(path), fix=f"columns found: {found}")
    body = [r for r in rows[1:] if len(r) > max(idx.values())]
    try:
        cols = {k: np.array([float(r[idx[k]]) for r in body]) for k in COLUMNS}
    except ValueError as exc:
        raise QsimError(f"non-numeric value ({exc})", file=str(path)) from None
    mode = tuple(r[idx["mode"]].strip().upper() for r in body) if "mode" in idx else None
    if charge_positive is None:
        if mode is None:
            raise QsimError("cannot tell the current's sign: no Mode column", file=str(path),
                            fix="pass charge_positive=True or False")
        chrg = np.array([m == "CHRG" for m in mode])
        dchg = np.array([m == "DCHG" for m in mode])
        if not chrg.any() and not dchg.any():
            raise QsimError("cannot tell the current's sign: no CHRG or DCHG rows", file=str(path),
                            fix="pass charge_positive=True or False")
        med_c = np.median(cols["current_a"][chrg]) if chrg.any() else -np.median(cols["current_a"][dchg])
        charge_positive = bool(med_c > 0.0)
    sign = -1.0 if charge_positive else 1.0
    if np.any(np.diff(cols["time_s"]) <= 0.0):
        raise QsimError("Time(s) must increase strictly", file=str(path))
    return CyclerLog(cols["time_s"], sign * cols["current_a"], cols["voltage_v"], mode, str(path))


def _rests(current: F64, dt: F64, min_rest_s: float, threshold_a: float = 0.05) -> list[int]:
    """Indices of the last interval of every run of |I| < threshold lasting ≥ min_rest_s."""
    rest = np.abs(current) < threshold_a
    edges = np.flatnonzero(np.diff(np.concatenate([[0], rest.astype(np.int8), [0]])))
    ends = []
    for a, b in edges.reshape(-1, 2):
        if dt[a:b].sum() >= min_rest_s:
            ends.append(b - 1)
    return ends


@dataclass(frozen=True)
class _Window:
    dt: F64
    current: F64
    voltage: F64
    time: F64
    soc: F64  # end of interval
    capacity_ah: float
    v_start: float  # voltage at the window start (rested)


def _window(log: CyclerLog, soc_init: float, capacity_ah: float | None, min_rest_s: float) -> _Window:
    dt_all = np.diff(log.time_s)
    ends = _rests(log.current_a[1:], dt_all, min_rest_s)
    if not ends:
        raise QsimError(f"no rest of at least {min_rest_s:g} s in the log", file=log.source,
                        fix="lower min_rest_s")
    i0 = ends[0] + 1  # sample index at the end of the first long rest
    dt = dt_all[i0:]
    current = log.current_a[i0 + 1:]
    removed = np.cumsum(current * dt)
    if capacity_ah is None:
        capacity_ah = float(removed[-1]) / 3600.0 / soc_init
        if capacity_ah <= 0.0:
            raise QsimError("the log does not end discharged", file=log.source, fix="give capacity_ah")
    soc = soc_init - removed / (capacity_ah * 3600.0)
    return _Window(dt, current, log.voltage_v[i0 + 1:], log.time_s[i0 + 1:], soc, capacity_ah,
                   float(log.voltage_v[i0]))


def _rest_points(w: _Window, soc_init: float, min_rest_s: float) -> tuple[F64, F64]:
    ends = _rests(w.current, w.dt, min_rest_s)
    soc = np.concatenate([[soc_init], w.soc[ends]])
    ocv = np.concatenate([[w.v_start], w.voltage[ends]])
    order = np.argsort(soc)
    return soc[order], ocv[order]


def ocv_from_rests(log: CyclerLog, soc_init: float = 1.0, capacity_ah: float | None = None,
                   min_rest_s: float = 1800.0) -> tuple[F64, F64]:
    """OCV points ``(soc, ocv_v)``: the window start and the end of every later long rest."""
    return _rest_points(_window(log, soc_init, capacity_ah, min_rest_s), soc_init, min_rest_s)


def ocv_table(soc_pts: F64, ocv_pts: F64, r0_ohm: float, capacity_ah: float, source: str = "") -> CellTable:
    """Cell table: PCHIP through the OCV points on a 1 % grid, continued with its end slope below."""
    from scipy.interpolate import PchipInterpolator  # only needed here

    soc_pts = np.asarray(soc_pts, dtype=float)
    ocv_pts = np.asarray(ocv_pts, dtype=float)
    lo, hi = soc_pts[0], soc_pts[-1]
    grid = np.unique(np.concatenate([np.linspace(0.0, 1.0, 101), soc_pts]))
    grid = grid[grid <= hi]
    inside = np.clip(grid, lo, hi)
    pchip = PchipInterpolator(soc_pts, ocv_pts)
    ocv = np.where(grid < lo, ocv_pts[0] + (grid - lo) * pchip.derivative()(lo), pchip(inside))
    r = np.full_like(grid, r0_ohm)
    return CellTable(grid, ocv, r, r.copy(), capacity_ah, 1.0, source)


def _prepare(log: CyclerLog, soc_init: float, capacity_ah: float | None, ocv: tuple[F64, F64] | None,
             min_rest_s: float, soc_margin: float) -> tuple[_Window, CellTable, NDArray[np.bool_], F64]:
    w = _window(log, soc_init, capacity_ah, min_rest_s)
    if ocv is None:
        ocv = _rest_points(w, soc_init, min_rest_s)
    soc_pts, ocv_pts = (np.asarray(a, dtype=float) for a in ocv)
    table = ocv_table(soc_pts, ocv_pts, 0.0, w.capacity_ah, source=f"fitted to {log.source}")
    mask = w.soc >= soc_pts[0] - soc_margin
    ocv_end = np.interp(w.soc, table.soc, table.ocv_v)
    return w, table, mask, ocv_end


def _rint_fit(i_fit: F64, y: F64) -> tuple[float, float]:
    """Best non-negative R0 for ``y = OCV - V = R0·I`` and its RMSE."""
    from scipy.optimize import nnls  # only needed here

    r0, _ = nnls(i_fit[:, None], y)
    return float(r0[0]), float(np.sqrt(np.mean((i_fit * r0[0] - y) ** 2)))


def fit_rc(log: CyclerLog, n_branches: int = 2, soc_init: float = 1.0, capacity_ah: float | None = None,
           ocv: tuple[F64, F64] | None = None, min_rest_s: float = 1800.0, soc_margin: float = 0.02,
           tau_init_s: tuple[float, ...] | None = None, tau_bounds_s: tuple[float, float] = (0.05, 2e4)) -> RCFit:
    """Fit R0 and ``n_branches`` RC branches (global) to a cycler log (see the module docstring)."""
    from dataclasses import replace

    from scipy.optimize import least_squares, nnls  # only needed here

    w, table, mask, ocv_end = _prepare(log, soc_init, capacity_ah, ocv, min_rest_s, soc_margin)
    y = (ocv_end - w.voltage)[mask]  # = R0·I + Σ r_i·w_i

    def design(log_tau: F64) -> F64:
        cols = [w.current] + [first_order_response(w.current, w.dt, float(np.exp(lt))) for lt in log_tau]
        a: F64 = np.stack(cols, axis=1)[mask]
        return a

    def residual(log_tau: F64) -> F64:
        a = design(log_tau)
        coef, _ = nnls(a, y)
        r: F64 = a @ coef - y
        return r

    rint_r0, rint_rmse = _rint_fit(w.current[mask], y)
    if n_branches:
        if tau_init_s is None:  # one branch: a minute; two: seconds and a minute and a half
            tau_init_s = (60.0,) if n_branches == 1 else tuple(np.geomspace(5.0, 100.0, n_branches))
        tau0 = np.asarray(tau_init_s, dtype=float)
        lb, ub = np.log(tau_bounds_s[0]), np.log(tau_bounds_s[1])
        sol = least_squares(residual, np.log(tau0), bounds=(lb, ub))
        log_tau = np.sort(sol.x)
    else:
        log_tau = np.zeros(0)
    coef, _ = nnls(design(log_tau), y)
    cell = replace(table, r_discharge_ohm=np.full_like(table.soc, coef[0]),
                   r_charge_ohm=np.full_like(table.soc, coef[0]))
    params = RCParams(RintParams(cell, 1, 1), tuple(coef[1:]), tuple(np.exp(log_tau)))
    flow = rc_current(params, w.current, w.dt, soc_init)
    resid = np.where(mask, flow.end_voltage_v - w.voltage, np.nan)
    return RCFit(params, float(np.sqrt(np.nanmean(resid ** 2))), rint_rmse, rint_r0, resid,
                 w.time, w.soc, int(mask.sum()))


def fit_kibam(log: CyclerLog, soc_init: float = 1.0, capacity_ah: float | None = None,
              ocv: tuple[F64, F64] | None = None, min_rest_s: float = 1800.0, soc_margin: float = 0.02,
              c_init: float = 0.5, k_init_per_s: float = 1.0 / 300.0) -> KibamFit:
    """Fit the kibam ``c``, ``k`` and a global R0 to a cycler log (same log, OCV and window as fit_rc).

    The voltage model is the one of :mod:`qsim.battery.kibam` (OCV at the available SOC minus
    R0·I), so the fit attributes the whole voltage relaxation to the redistribution of charge
    between the wells; R0 is linear and solved by NNLS for each trial ``(logit c, log k)``.
    """
    from dataclasses import replace

    from scipy.optimize import least_squares, nnls  # only needed here

    w, table, mask, ocv_end = _prepare(log, soc_init, capacity_ah, ocv, min_rest_s, soc_margin)
    q = w.capacity_ah * 3600.0
    i_fit = w.current[mask][:, None]

    def unpack(x: F64) -> tuple[float, float]:
        return float(1.0 / (1.0 + np.exp(-x[0]))), float(np.exp(x[1]))

    def target(x: F64) -> F64:  # OCV(available SOC) - V on the fitted samples, = R0·I
        c, k = unpack(x)
        delta = first_order_response(w.current, w.dt, 1.0 / k, gain=1.0 / (c * k))
        avail = w.soc - (1.0 - c) * delta / q
        y = (np.interp(avail, table.soc, table.ocv_v, left=np.nan) - w.voltage)[mask]
        return np.where(np.isfinite(y), y, 1.0)  # available SOC below the table: a large penalty

    def residual(x: F64) -> F64:
        y = target(x)
        coef, _ = nnls(i_fit, y)
        r: F64 = i_fit @ coef - y
        return r

    x0 = np.array([np.log(c_init / (1.0 - c_init)), np.log(k_init_per_s)])
    sol = least_squares(residual, x0)
    c, k = unpack(sol.x)
    r0 = float(nnls(i_fit, target(sol.x))[0][0])
    cell = replace(table, r_discharge_ohm=np.full_like(table.soc, r0), r_charge_ohm=np.full_like(table.soc, r0))
    params = KibamParams(RintParams(cell, 1, 1), c, k)
    flow = kibam_current(params, w.current, w.dt, soc_init)
    rmse = float(np.sqrt(np.mean((flow.end_voltage_v - w.voltage)[mask] ** 2)))
    _, rint_rmse = _rint_fit(w.current[mask], (ocv_end - w.voltage)[mask])
    return KibamFit(params, rmse, rint_rmse, int(mask.sum()))


def main(argv: list[str] | None = None) -> int:
    """``python3 -m qsim.battery.fit LOG.csv [N_BRANCHES]``: print the fitted per-cell TOML keys."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if not args:
        sys.stderr.write("usage: python3 -m qsim.battery.fit LOG.csv [N_BRANCHES]\n"
                         "example: python3 -m qsim.battery.fit tests/data/nissan_leaf_hppc_25C.csv 2\n")
        return 2
    try:
        log = read_cycler_csv(args[0])
        fit = fit_rc(log, int(args[1]) if len(args) > 1 else 2)
    except QsimError as exc:
        sys.stderr.write(f"Error: {exc.message}\n")
        return 1
    r0 = float(fit.params.rint.cell.r_discharge_ohm[0])
    sys.stdout.write(
        f"# fitted to {log.source}: {fit.n_fitted} samples, voltage RMSE {fit.rmse_v * 1e3:.2f} mV"
        f" (Rint alone {fit.rint_rmse_v * 1e3:.2f} mV), capacity {fit.params.rint.cell.capacity_ah:.3f} Ah\n"
        f"[battery]\nmodel = \"rc\"\n# R0 = {r0:.6g} ohm per cell (global)\n"
        f"rc_r_ohm = [{', '.join(f'{r:.6g}' for r in fit.params.r_ohm)}]\n"
        f"rc_tau_s = [{', '.join(f'{t:.6g}' for t in fit.params.tau_s)}]\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
