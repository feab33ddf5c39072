"""Battery pack, internal-resistance (``rint``) model.

Pack of ``n_s`` cells (or modules) in series × ``n_p`` in parallel:
``OCV_pack = n_s·OCV_cell(SOC)``, ``R_pack = n_s/n_p·R_cell(SOC)`` (discharge or charge table by the
sign of the current), ``Q = n_p·C_cell``.

Terminal power ``P = V·I`` with ``V = OCV - R·I`` gives the current by the exact Rint quadratic
``R·I² - OCV·I + P = 0``, root ``I = 2P / (OCV + √(OCV² - 4RP))`` (the stable form of the smaller
root, :func:`qsim.battery.current.rint_current_a`). Powers above ``OCV²/4R`` cannot be delivered at all; the current is then held at ``OCV/2R``
and the shortfall is reported as ``unserved``.

Charge bookkeeping per interval: ``ΔQ = I·Δt`` on discharge, ``η_c·I·Δt`` on charge (Coulombic
efficiency ``η_c``). Energy lines per interval (all computed from these equations):

* electrochemical power ``OCV·I`` (its integral is ``battery_j``),
* internal (ohmic) loss ``I²·R``,
* Coulombic loss ``OCV·(1 - η_c)·|I|`` while charging,
* stored-energy release ``OCV·ΔQ/Δt`` = terminal power + internal loss + Coulombic loss.

The SOC trajectory must be consistent with the SOC-dependent OCV: OCV and R are evaluated at each
interval's mid-point SOC, which depends on the currents before it. Instead of a per-step loop this
is solved as a fixed point over the whole array — currents from OCV, SOC by a cumulative sum, OCV
again — which converges in a few passes because OCV varies slowly with SOC (the update is a
contraction with factor ≈ (dOCV/dSOC)·ΔSOC/OCV ≪ 1); it stops when the currents are within
1e-10 of their largest value: when a pass moves them by less, or when the error left after a pass,
estimated from the contraction the last two passes show, is below it. Stacked rows (design
variants) are judged each on its own and keep the pass they converge at, so a variant of a sweep
gets exactly the numbers of its own run. Every pass is fully vectorised. The OCV and R of the last pass
are used for every energy line, so the per-interval identities hold exactly whatever the tolerance.
With numba installed (the ``fast`` extra) a compiled loop can solve the same equations step by
step instead (:mod:`qsim.kernels.rint`; :mod:`qsim.kernels.choice` says when it is used: large sweeps, or
on request), 3–4× faster per interval; the two agree within the fixed point's tolerance.

Reference for the model: Johnson, V. H. (2002), "Battery performance models in ADVISOR",
J. Power Sources 110, 321–329.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.battery.current import rint_current_a, rint_current_from, rint_lines, rint_unserved
from qsim.battery.limits import within_limits
from qsim.core.feasibility import exceeds
from qsim.core.shapes import ndim_of, size_of
from qsim.kernels import choice as kernels
from qsim.kernels.compile import arrays

F64 = NDArray[np.float64]
#: Passes the array solver may take. A car pack converges in 5–6; a pack small for its demand
#: (strong coupling of current and SOC, e.g. a 0.5 Ah module string at tens of kW) needed ~40, and
#: the former cap of 30 returned unconverged SOC paths (3e-7 … 1.7e-6 off): now only a safeguard.
MAX_PASSES = 200
#: A solved SOC path: (OCV, R, current, SOC at the end, infeasible) per interval.
SocPath = tuple[F64, F64, F64, F64, NDArray[np.bool_]]


@dataclass(frozen=True)
class CellTable:
    """Per-cell (or per-module) OCV and resistance against SOC at one temperature."""

    soc: F64
    ocv_v: F64
    r_discharge_ohm: F64
    r_charge_ohm: F64
    capacity_ah: float
    coulombic_efficiency: float
    source: str = ""
    # the stored energy between two SOCs, per pack size (every vehicle built asks twice): not a parameter
    memo: dict[tuple[float, float, float, float], float] = field(default_factory=dict, init=False, repr=False,
                                                                 compare=False)


@dataclass(frozen=True)
class RintParams:
    cell: CellTable
    cells_series: float
    cells_parallel: float
    soc_min: float = 0.0
    soc_max: float = 1.0
    max_discharge_power_w: float = np.inf
    max_charge_power_w: float = np.inf
    max_current_a: float = np.inf
    min_cell_voltage_v: float = 0.0
    max_cell_voltage_v: float = np.inf
    capacity_ah: float | None = None  # per cell; overrides the table's
    coulombic_efficiency: float | None = None

    @property
    def capacity_c(self) -> float:
        cap = self.capacity_ah if self.capacity_ah is not None else self.cell.capacity_ah
        return cap * 3600.0 * self.cells_parallel

    @property
    def eta_c(self) -> float:
        return self.coulombic_efficiency if self.coulombic_efficiency is not None else self.cell.coulombic_efficiency

    def ocv_v(self, soc: F64) -> F64:
        return self.cells_series * np.interp(soc, self.cell.soc, self.cell.ocv_v)

    @cached_property
    def _r_table(self) -> tuple[F64, F64]:
        # discharge table on SOC ∈ [0, 1], charge table shifted to [2, 3]: one interpolation
        # call then serves both directions (x = SOC + 2·charging)
        c = self.cell
        return np.concatenate((c.soc, c.soc + 2.0)), np.concatenate((c.r_discharge_ohm, c.r_charge_ohm))

    @cached_property
    def _kernel_tables(self) -> tuple[F64, ...]:
        from qsim.kernels.rint import tables

        return tables(self.cell.soc, self.cell.ocv_v, *self._r_table)

    @cached_property
    def _kernel_rows(self) -> F64:
        from qsim.kernels.rint import row_params

        return row_params(self.capacity_c, self.eta_c, self.cells_series,
                          np.divide(self.cells_series, self.cells_parallel))

    @cached_property
    def _pack_tables(self) -> tuple[F64, F64]:
        """The OCV table and the (discharge, charge) resistance table scaled to the pack, when
        ``cells_series`` and ``cells_parallel`` are scalars."""
        return self.cells_series * self.cell.ocv_v, self.cells_series / self.cells_parallel * self._r_table[1]

    def resistance_ohm(self, soc: F64, charging: NDArray[np.bool_]) -> F64:
        x, r = self._r_table
        return self.cells_series / self.cells_parallel * np.interp(soc + 2.0 * charging, x, r)

    def stored_energy_j(self, soc_from: float, soc_to: float) -> float:
        """∫ OCV dQ between two SOCs (trapezoid on the table; for reporting usable energy)."""
        key = (self.cells_series, self.capacity_c, soc_from, soc_to)
        memo: dict[tuple[float, float, float, float], float] | None
        got: float | None
        try:
            memo = self.cell.memo
            got = memo.get(key)
        except TypeError:  # (stacked pack sizes: arrays)
            memo = got = None
        if got is None:
            s = np.linspace(soc_from, soc_to, 201)
            got = float(np.trapezoid(self.ocv_v(s), s) * self.capacity_c)
            if memo is not None and len(memo) < 4096:
                memo[key] = got
        return got


@dataclass(frozen=True)
class BatteryFlow:
    """Battery result per interval (time on the last axis)."""

    terminal_power_w: F64  # delivered at the terminals, positive = discharge
    current_a: F64
    ocv_v: F64
    terminal_voltage_v: F64
    resistance_ohm: F64
    soc: F64  # at the end of each interval
    soc_start: F64  # initial SOC (leading shape)
    chemical_power_w: F64  # OCV·I
    internal_loss_w: F64
    coulombic_loss_w: F64
    stored_power_w: F64  # release of stored energy (positive = discharge)
    unserved_w: F64  # demanded terminal power that could not be delivered
    over_power: NDArray[np.bool_]
    over_current: NDArray[np.bool_]
    soc_out_of_window: NDArray[np.bool_]
    voltage_out_of_range: NDArray[np.bool_]
    #: charge the pack did not accept at a limit (W, >= 0; qsim.battery.limits): the friction brakes'
    rejected_w: F64 | float = field(default=0.0, kw_only=True)  # (kw_only: the rc and kibam flows add fields)


def quadratic_current_a(e_v: F64, r_ohm: F64, power_w: F64) -> tuple[F64, NDArray[np.bool_]]:
    """Current that delivers ``power_w`` from a source ``e_v`` behind ``r_ohm``: the root of
    ``e·I − r·I² = P`` nearest zero (:func:`qsim.battery.current.rint_current_a`).

    Where no current delivers ``P`` (``e² < 4rP``) the current of maximum power ``e / 2r`` is
    returned and the interval is marked infeasible.
    """
    current, disc = rint_current_a(e_v, r_ohm, power_w)
    infeasible = disc < 0.0
    return np.where(infeasible, e_v / (2.0 * r_ohm), current), infeasible


def fixed_point_current_a(solve: Callable[[F64], tuple[F64, NDArray[np.bool_]]], power_w: F64, tol: float,
                          max_iter: int) -> tuple[F64, NDArray[np.bool_]]:
    """Iterate ``current, infeasible = solve(current)`` from zero current until the whole trajectory
    moves by less than ``tol`` (relative to its largest current) — the state-dependent models' way of
    making the current consistent with the SOC or polarisation it produces, without a loop over time."""
    current = np.zeros_like(power_w)
    for _ in range(max_iter):
        new, infeasible = solve(current)
        done = np.max(np.abs(new - current), initial=0.0) <= tol * (1.0 + np.max(np.abs(new), initial=0.0))
        current = new
        if done:
            break
    return current, infeasible


def rint(p: RintParams, power_w: F64, dt_s: F64, soc_init: float | F64,
         tol: float = 1e-10, max_iter: int = MAX_PASSES, path: SocPath | None = None) -> BatteryFlow:
    """Evaluate the Rint pack for a terminal power demand (see the module docstring).

    The SOC path is solved by the compiled step-by-step solver when :func:`qsim.kernels.choice.rint_solver`
    provides one (numba installed, ``QSIM_KERNELS`` not ``numpy``; each interval's current to ``tol``
    of itself), otherwise by the array fixed point (every current to ``tol`` of the largest).
    ``path``: that solution, ``(OCV, R, current, SOC at the end, infeasible)``, when the caller
    already has it for exactly this power (a series hybrid's compiled strategy solves the pack in
    its own pass: :func:`qsim.kernels.rint.hysteresis`).
    """
    power_w = np.asarray(power_w, dtype=float)
    soc0 = np.asarray(soc_init, dtype=float)
    eta_c = p.eta_c
    charging = power_w < 0.0
    eff = np.where(charging, eta_c, 1.0)
    if path is None:
        path = _soc_path(p, power_w, dt_s, soc0, charging, eff, tol, max_iter)
    ns = p.cells_series
    # the flags describe the demand (where it asks the pack beyond a limit: a trace miss while
    # driving), the path below keeps the pack inside its limits (qsim.battery.limits)
    ocv, r, current, soc_end, infeasible = path
    v_demand = ocv - r * current
    over_current = exceeds(current, p.max_current_a, magnitude=True)
    soc_out = (soc_end < p.soc_min - 1e-12) | (soc_end > p.soc_max + 1e-12)
    voltage_out = (v_demand < ns * p.min_cell_voltage_v) | exceeds(v_demand, ns * p.max_cell_voltage_v)

    def solve(demand: F64) -> SocPath:
        ch = demand < 0.0
        return _soc_path(p, demand, dt_s, soc0, ch, np.where(ch, eta_c, 1.0), tol, max_iter)

    path, unserved, rejected = within_limits(p, power_w, dt_s, soc0, eff, charging, path, solve)
    ocv, r, current, soc_end, infeasible = path
    chem, internal, terminal, coulombic, stored, v_term = (
        arrays(x) for x in rint_lines(ocv, r, current, dt_s, eff, charging, eta_c))
    if unserved is None:
        unserved = (arrays(rint_unserved(power_w, terminal, infeasible)) if infeasible.any()
                    else np.zeros(terminal.shape))
    return BatteryFlow(
        terminal_power_w=terminal, current_a=current, ocv_v=ocv, terminal_voltage_v=v_term,
        resistance_ohm=r, soc=soc_end, soc_start=np.asarray(soc0), chemical_power_w=chem,
        internal_loss_w=internal, coulombic_loss_w=coulombic, stored_power_w=stored,
        unserved_w=unserved, rejected_w=0.0 if rejected is None else rejected,
        over_power=infeasible | (power_w > p.max_discharge_power_w) | (power_w < -p.max_charge_power_w),
        over_current=over_current, soc_out_of_window=soc_out, voltage_out_of_range=voltage_out,
    )


def rint_soc(p: RintParams, power_w: F64, dt_s: F64, soc_init: float | F64, tol: float = 1e-10,
             max_iter: int = MAX_PASSES) -> F64:
    """The SOC at the end of each interval of :func:`rint`, without its energy lines (what a
    strategy's look-ahead needs)."""
    power_w = np.asarray(power_w, dtype=float)
    charging = power_w < 0.0
    return _soc_path(p, power_w, dt_s, np.asarray(soc_init, dtype=float), charging,
                     np.where(charging, p.eta_c, 1.0), tol, max_iter)[3]


def rint_soc_tracks(p: RintParams, power_w: F64, dt_s: F64, soc_reported: float, soc_iterated: float,
                    tol: float = 1e-10, max_iter: int = MAX_PASSES) -> tuple[F64, F64]:
    """:func:`rint_soc` continued from a state whose two SOCs differ, for a strategy that solves a
    trajectory piece by piece: the SOC the OCV is evaluated at (which carries ``2·P/OCV`` through
    intervals the pack cannot deliver) and the reported one (which carries the current of maximum
    power there; see :func:`_fixed_point`). Returns both paths (reported, iterated), so that the
    pieces join into exactly the trajectory :func:`rint` gives for the whole."""
    power_w = np.asarray(power_w, dtype=float)
    charging = power_w < 0.0
    eff = np.where(charging, p.eta_c, 1.0)
    ocv, _, cur, soc_end, infeasible = _soc_path(p, power_w, dt_s, np.asarray(soc_iterated, dtype=float),
                                                 charging, eff, tol, max_iter)
    reported = soc_end + (soc_reported - soc_iterated)  # the currents depend on the iterated track only
    if not infeasible.any():
        return reported, soc_end
    cur_iter = np.where(infeasible, 2.0 * power_w / ocv, cur)
    return reported, soc_iterated - np.cumsum(cur_iter * eff * dt_s / p.capacity_c, axis=-1)


def _soc_path(p: RintParams, power_w: F64, dt_s: F64, soc0: F64, charging: NDArray[np.bool_], eff: F64, tol: float,
              max_iter: int) -> SocPath:
    """(OCV, R, current, SOC at the end, infeasible) per interval, by the compiled solver when
    :func:`qsim.kernels.choice.rint_solver` gives one, else by the array fixed point."""
    solver = kernels.rint_solver() if power_w.ndim else None
    if solver is not None:  # compiled (qsim.kernels.rint): step by step, in one sweep of the trace
        path: SocPath = solver(power_w, dt_s, soc0, p._kernel_rows, p._kernel_tables, tol=tol)
        return path
    return _fixed_point(p, power_w, dt_s, soc0[..., None] if soc0.ndim else soc0, charging, eff, tol, max_iter)


def _fixed_point(p: RintParams, power_w: F64, dt_s: F64, soc_start: F64, charging: NDArray[np.bool_], eff: F64,
                 tol: float, max_iter: int) -> SocPath:
    """The array solver: currents from OCV, SOC by a cumulative sum, OCV again, until the currents
    are within ``tol`` of their largest value, each row on its own (see the module docstring). Pack
    scalings that are the same for every row are folded into the tables once."""
    q = p.capacity_c
    soc_x, x_r = p.cell.soc, p._r_table[0]
    per_row = ndim_of(p.cells_series) or ndim_of(p.cells_parallel)  # pack size varies by variant
    if per_row:
        ocv_tab, r_tab = p.cell.ocv_v, p._r_table[1]
        ns, kr = p.cells_series, np.divide(p.cells_series, p.cells_parallel)
    else:
        ocv_tab, r_tab = p._pack_tables
    shift = np.where(charging, 2.0, 0.0)  # the charge branch of the resistance table sits at SOC + 2
    c = eff * dt_s / q  # SOC change per ampere over each interval
    two_p, four_p = 2.0 * power_w, 4.0 * power_w  # (rint_current_a's, once for every pass)
    soc_mid: F64 | None = None  # the first pass: every interval at its row's start SOC
    current: F64 | None = None
    moved: F64 | None = None  # the largest change of each row in the previous pass
    stacked = power_w.ndim > 1  # rows (design variants, candidates): each keeps the pass it converged at
    finished: NDArray[np.bool_] | None = None
    kept: list[NDArray[Any]] = []
    for _ in range(max_iter):
        if soc_mid is None and max_iter > 1 and size_of(soc_start) < power_w.size:
            # the tables looked up once per row (the same values the lookup of that constant
            # trajectory gives)
            ocv = np.interp(soc_start, soc_x, ocv_tab)
            r = np.where(charging, np.interp(soc_start + 2.0, x_r, r_tab), np.interp(soc_start, x_r, r_tab))
        else:
            if soc_mid is None:
                soc_mid = np.broadcast_to(soc_start, power_w.shape)
            ocv = np.interp(soc_mid, soc_x, ocv_tab)
            r = np.interp(soc_mid + shift, x_r, r_tab)
        if per_row:
            ocv = ns * ocv
            r = kr * r
        new, disc = rint_current_from(ocv, r, two_p, four_p)
        dsoc = new * c
        soc_end = soc_start - np.add.accumulate(dsoc, axis=-1)  # (np.cumsum's numbers, without its wrapper)
        soc_mid = soc_end + 0.5 * dsoc
        done = False
        if current is not None:
            # per row: converged when this pass moved its currents by less than ``allowed``, or when
            # the error left after it, estimated from the contraction of the last two passes
            # (ρ = d/d_prev: d·ρ/(1 − ρ)), is below that — the compiled solver's rule
            d = np.abs(new - current).max(axis=-1)
            allowed = tol * (1.0 + np.abs(new).max(axis=-1))
            done = d <= allowed
            if moved is not None:
                done |= (d < moved) & (d * d <= allowed * (moved - d))
            moved = d
        current = new
        if not stacked:
            if done:
                break
            continue
        # stacked rows: a row that converges keeps that pass (the one it would stop at alone, so a
        # variant of a sweep gets exactly its own run's numbers), the others iterate on
        if finished is None:
            finished = np.zeros(power_w.shape[:-1], dtype=bool)
            kept = [np.array(np.broadcast_to(x, power_w.shape)) for x in (ocv, r, current, soc_end, disc)]
        fresh = done & ~finished
        if fresh.any():
            for k, x in zip(kept, (ocv, r, current, soc_end, disc)):
                k[fresh] = np.broadcast_to(x, power_w.shape)[fresh]
            finished |= fresh
        if finished.all():
            break
    if current is None:  # (no pass ran)
        raise ValueError(f"max_iter must be at least 1 (got {max_iter})")
    if stacked and finished is not None:
        if not finished.all():  # (max_iter reached) the last pass
            for k, x in zip(kept, (ocv, r, current, soc_end, disc)):
                k[~finished] = np.broadcast_to(x, power_w.shape)[~finished]
        ocv, r, current, soc_end, disc = kept
    # The last pass's OCV and R (at the previous trajectory's mid-points, equal to the converged one
    # within ``tol``) are used for every energy line, so the per-interval identities hold exactly.
    infeasible = disc < 0.0
    if infeasible.any():
        current = np.where(infeasible, ocv / (2.0 * r), current)
        soc_end = soc_start - np.cumsum(current * c, axis=-1)
    return ocv, r, current, soc_end, infeasible
