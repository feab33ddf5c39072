"""Battery pack, Thevenin equivalent circuit with RC branches (``rc`` model).

Circuit (per pack; Plett 2015, *Battery Management Systems, Vol. I*, ch. 2; Hu, Li & Peng 2012,
"A comparative study of equivalent circuit models for Li-ion batteries", J. Power Sources 198,
359–367)::

    V = OCV(SOC) - R0·I - Σ_i v_i,        dv_i/dt = -v_i/(R_i·C_i) + I/C_i,   τ_i = R_i·C_i

with ``I`` positive on discharge. OCV, R0 (discharge/charge tables against SOC), the pack topology,
the capacity, the Coulombic efficiency and the limits are those of a :class:`~qsim.battery.rint.RintParams`;
each branch adds a resistance ``r_ohm`` and a time constant ``tau_s`` per CELL. They scale to the
pack like R0: ``R_i = n_s/n_p·r_i``, ``τ_i`` unchanged, so ``C_i = τ_i/R_i`` (= n_p/n_s · C_cell).
Branch parameters are global (not SOC tables): a capacitance that changed with SOC would change
the stored energy ``½·C·v²`` at zero current and break the per-interval energy balance below.

**Exact discrete update.** Current is piecewise constant: ``I[k]`` flows over interval ``k`` of
length ``Δt_k``, which ends at sample ``k``. The ODE then integrates exactly to ::

    v_i[k] = a·v_i[k-1] + R_i·(1 - a)·I[k],      a = exp(-Δt_k/τ_i).

This linear recurrence is evaluated over the whole array by :func:`first_order_response`:
``scipy.signal.lfilter`` when Δt is uniform, otherwise an associative (parallel-prefix) scan.

**Interval means.** Inside interval ``k``, with ``u = v_i[k-1] - R_i·I`` and ``g = τ(1-a)/Δt``,
``v_i(t) = R_i·I + u·exp(-t/τ)``, whose mean is ``v̄_i = R_i·I + u·g``. Hence the mean terminal
power is exactly ``P = I·(OCV - R0·I - Σ v̄_i)``, a quadratic in ``I``
``R_eff·I² - E_eff·I + P = 0`` with the effective open-circuit voltage
``E_eff = OCV - Σ g_i·v_i[k-1]`` and resistance ``R_eff = R0 + Σ R_i·(1 - g_i)`` (Δt ≪ τ: the
branch acts as a voltage source ``v_i[k-1]``; Δt ≫ τ: as a resistor ``R_i``). It is solved with
the stable root ``I = 2P/(E_eff + √(E_eff² - 4·R_eff·P))``; ``E_eff`` depends on the past currents,
so — as in :func:`qsim.battery.rint.rint` — the whole array is solved as a fixed point (currents →
branch voltages and SOC by vectorised recurrences → currents), a contraction with factor
≈ Σ R_i·|I|/V ≪ 1.

**Energy per interval** (power lines are interval means, all from their own equations):

* chemical ``OCV·I``; stored ``OCV·ΔQ/Δt``; Coulombic loss ``OCV·(1-η_c)·|I|`` on charge — as rint;
* terminal ``I·V̄``, with ``V̄ = OCV - R0·I - Σ v̄_i`` reported as ``terminal_voltage_v``;
* internal loss ``R0·I² + Σ D_i``, with the branch dissipation in closed form
  ``D_i = (1/Δt)∫ v_i²/R_i dt = R_i·I² + 2·I·u·g + u²·g·(1 + a)/(2·R_i)``;
* polarisation power ``Σ ΔE_i/Δt``, the rate of change of the capacitor energy
  ``E_i = ½·C_i·v_i² = τ_i·v_i²/(2·R_i)``.

Because ``I·v̄_i = D_i + ΔE_i/Δt`` holds exactly (branch current = resistor current + capacitor
current), ``stored = terminal + internal + coulombic + polarisation`` per interval to round-off,
and the polarisation term sums over a cycle to the change of capacitor energy.

A branch with ``r_ohm = 0`` carries no voltage (``rc`` then equals ``rint``); ``tau_s = 0`` makes
it a plain series resistor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.battery.rint import BatteryFlow, RintParams, fixed_point_current_a, quadratic_current_a

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class RCParams:
    """Rint pack description plus RC branches given per cell (scaled to the pack like R0)."""

    rint: RintParams
    r_ohm: tuple[float, ...] = ()  # per cell, one per branch
    tau_s: tuple[float, ...] = ()  # per branch

    def __post_init__(self) -> None:
        object.__setattr__(self, "r_ohm", tuple(float(r) for r in self.r_ohm))
        object.__setattr__(self, "tau_s", tuple(float(t) for t in self.tau_s))
        if len(self.r_ohm) != len(self.tau_s):
            raise ValueError(f"r_ohm has {len(self.r_ohm)} branches but tau_s has {len(self.tau_s)}")
        for name, vals in (("r_ohm", self.r_ohm), ("tau_s", self.tau_s)):
            if any(not (np.isfinite(v) and v >= 0.0) for v in vals):
                raise ValueError(f"{name} must be finite and >= 0 (got {list(vals)})")

    @property
    def branch_r_ohm(self) -> tuple[float, ...]:
        """Pack branch resistances ``n_s/n_p·r_i``."""
        scale = self.rint.cells_series / self.rint.cells_parallel
        return tuple(scale * r for r in self.r_ohm)

    @property
    def branch_c_f(self) -> tuple[float, ...]:
        """Pack branch capacitances ``τ_i/R_i`` (``inf`` for a branch with zero resistance)."""
        return tuple(t / r if r > 0 else np.inf for r, t in zip(self.branch_r_ohm, self.tau_s))


@dataclass(frozen=True)
class RCFlow(BatteryFlow):
    """Battery result of the rc model: the :class:`BatteryFlow` lines plus the RC branches.

    ``stored_power_w = terminal_power_w + internal_loss_w + coulombic_loss_w + polarisation_power_w``
    per interval. ``terminal_voltage_v`` is the interval mean (``terminal_power_w / current_a``),
    ``end_voltage_v`` the instantaneous voltage at the end of the interval (what a cycler logs).
    """

    polarisation_power_w: F64  # rate of change of the capacitor energy Σ ½·C_i·v_i²
    end_voltage_v: F64
    branch_voltage_v: tuple[F64, ...]  # v_i at the end of each interval, pack level
    branch_loss_w: tuple[F64, ...]  # interval-mean dissipation in each branch resistor


def decay_factors(dt_s: ArrayLike, tau_s: float) -> tuple[F64, F64]:
    """``a = exp(-Δt/τ)`` and the interval-mean weight ``g = τ·(1 - a)/Δt`` (both 0 for τ = 0).

    ``1 - a`` is formed with ``expm1`` so that Δt ≪ τ keeps full relative precision.
    """
    dt = np.asarray(dt_s, dtype=float)
    if tau_s <= 0.0:
        z = np.zeros_like(dt)
        return z, z
    x = dt / tau_s
    one_minus_a = -np.expm1(-x)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(x > 0.0, one_minus_a / np.where(x > 0.0, x, 1.0), 1.0)
    return 1.0 - one_minus_a, g


def affine_scan(a: F64, b: F64) -> tuple[F64, F64]:
    """Inclusive scan of the recurrence ``x[k] = a[k]·x[k-1] + b[k]`` along the last axis.

    Returns ``(A, B)`` with ``x[k] = A[k]·x[-1] + B[k]``. The maps ``x ↦ a·x + b`` compose
    associatively, ``(a2, b2)∘(a1, b1) = (a1·a2, a2·b1 + b2)``, so the prefix compositions are
    built in ``⌈log2 n⌉`` whole-array passes (Hillis & Steele 1986, "Data parallel algorithms",
    CACM 29(12); Blelloch 1990, "Prefix sums and their applications", CMU-CS-90-190), each pass
    combining every element with the one ``d`` places before it (``d = 1, 2, 4, …``). For decays
    ``0 ≤ a ≤ 1`` it is numerically stable: only products of decays (never their inverses, so
    nothing grows or overflows however long the intervals are) and decayed sums of the inputs are
    formed, and every element accumulates at most ``⌈log2 n⌉`` roundings. Cost O(n log n).
    """
    big_a = np.array(np.broadcast_to(a, np.broadcast_shapes(np.shape(a), np.shape(b))), dtype=float)
    big_b = np.array(np.broadcast_to(b, big_a.shape), dtype=float)
    n = big_a.shape[-1] if big_a.ndim else 0
    d = 1
    while d < n:
        big_b[..., d:] = big_b[..., d:] + big_a[..., d:] * big_b[..., :-d]  # uses the previous pass
        big_a[..., d:] = big_a[..., d:] * big_a[..., :-d]
        d *= 2
    return big_a, big_b


def first_order_response(u: ArrayLike, dt_s: ArrayLike, tau_s: float, gain: float = 1.0,
                         x_init: ArrayLike = 0.0) -> F64:
    """Exact zero-order-hold response of ``dx/dt = (gain·u - x)/τ`` at the end of each interval.

    ``x[k] = a_k·x[k-1] + gain·(1 - a_k)·u[k]`` with ``a_k = exp(-Δt_k/τ)``, ``x[-1] = x_init``;
    time on the last axis of ``u``, ``x_init`` broadcast to the leading axes. Uniform Δt uses
    ``scipy.signal.lfilter`` (a one-pole IIR filter); uneven Δt uses :func:`affine_scan`.
    ``τ = 0`` gives ``x = gain·u``.
    """
    u = np.asarray(u, dtype=float)
    dt = np.asarray(dt_s, dtype=float)
    x0 = np.broadcast_to(np.asarray(x_init, dtype=float), u.shape[:-1])
    if tau_s <= 0.0:
        return np.broadcast_to(gain * u, np.broadcast_shapes(u.shape, dt.shape)).copy()
    if u.shape[-1] == 0:
        return np.zeros(np.broadcast_shapes(u.shape, dt.shape))
    if dt.size and np.all(dt == dt.flat[0]):
        from scipy.signal import lfilter  # only needed here

        pole = float(np.exp(-dt.flat[0] / tau_s))
        b = gain * float(-np.expm1(-dt.flat[0] / tau_s))
        filtered: F64 = lfilter([b], [1.0, -pole], u, axis=-1, zi=(pole * x0)[..., None])[0]
        return filtered
    a, _g = decay_factors(dt, tau_s)
    big_a, big_b = affine_scan(a, gain * (1.0 - a) * u)
    x: F64 = big_b + big_a * x0[..., None]
    return x


def _branch_states(p: RCParams, current: F64, dt: F64,
                   v_init: Sequence[ArrayLike]) -> list[tuple[float, float, F64, F64, F64, F64]]:
    """Per branch: pack R, τ, decay a, mean weight g, start and end voltages of each interval.

    A branch without resistance carries no voltage (its ``v_rc_init`` is ignored).
    """
    out: list[tuple[float, float, F64, F64, F64, F64]] = []
    for r, tau, v0 in zip(p.branch_r_ohm, p.tau_s, v_init):
        if r <= 0.0:
            z = np.zeros(np.broadcast_shapes(current.shape, dt.shape))
            out.append((0.0, tau, z, z, z, z))
            continue
        a, g = decay_factors(dt, tau)
        v_end = first_order_response(current, dt, tau, gain=r, x_init=v0)
        v0b = np.broadcast_to(np.asarray(v0, dtype=float), current.shape[:-1])[..., None]
        v_start = np.concatenate([v0b, v_end[..., :-1]], axis=-1)
        out.append((r, tau, a, g, v_start, v_end))
    return out


def _soc_path(p: RCParams, current: F64, dt: F64, soc0: F64, charging: NDArray[np.bool_]) -> tuple[F64, F64, F64]:
    q = p.rint.capacity_c
    dq = np.where(charging, p.rint.eta_c, 1.0) * current * dt
    soc_end = (soc0[..., None] if soc0.ndim else soc0) - np.cumsum(dq, axis=-1) / q
    return dq, soc_end, soc_end + 0.5 * dq / q


def _v_init(p: RCParams, v_rc_init: Sequence[ArrayLike] | None) -> list[ArrayLike]:
    n = len(p.r_ohm)
    if v_rc_init is None:
        return [0.0] * n
    v = list(v_rc_init)
    if len(v) != n:
        raise ValueError(f"v_rc_init has {len(v)} values for {n} RC branches")
    return v


def _flow(p: RCParams, current: F64, dt: F64, soc0: F64, v_init: list[ArrayLike],
          charging: NDArray[np.bool_], demand_w: F64 | None = None,
          infeasible: NDArray[np.bool_] | None = None) -> RCFlow:
    """All energy lines of the rc model for a given current array (see the module docstring).

    ``demand_w`` is the requested terminal power (default: what the current delivers) and
    ``infeasible`` marks intervals whose demand exceeded the deliverable maximum.
    """
    rp = p.rint
    dq, soc_end, soc_mid = _soc_path(p, current, dt, soc0, charging)
    ocv = rp.ocv_v(soc_mid)
    r0 = rp.resistance_ohm(soc_mid, charging)
    v_mean_sum = np.zeros_like(current)
    v_start_sum = np.zeros_like(current)
    v_end_sum = np.zeros_like(current)
    polarisation = np.zeros_like(current)
    branch_v, branch_loss = [], []
    for r, tau, a, g, v_start, v_end in _branch_states(p, current, dt, v_init):
        branch_v.append(v_end)
        if r <= 0.0:
            branch_loss.append(np.zeros_like(current))
            continue
        u = v_start - r * current
        v_mean_sum += r * current + u * g
        v_start_sum += v_start
        v_end_sum += v_end
        loss = r * current * current + 2.0 * current * u * g + u * u * g * (1.0 + a) / (2.0 * r)
        polarisation += tau / (2.0 * r) * (v_end - v_start) * (v_end + v_start) / dt
        branch_loss.append(loss)
    internal = r0 * current * current + sum(branch_loss, np.zeros_like(current))
    v_mean = ocv - r0 * current - v_mean_sum
    v_end_t = rp.ocv_v(soc_end) - r0 * current - v_end_sum
    v_after_step = ocv - r0 * current - v_start_sum  # just after the current step at the interval start
    terminal = current * v_mean
    if demand_w is None:
        demand_w = terminal
    if infeasible is None:
        infeasible = np.zeros(current.shape, dtype=bool)
    eta_c = rp.eta_c
    ns = rp.cells_series
    v_lo = np.minimum(v_end_t, v_after_step)
    v_hi = np.maximum(v_end_t, v_after_step)
    return RCFlow(
        terminal_power_w=terminal, current_a=current, ocv_v=ocv, terminal_voltage_v=v_mean,
        resistance_ohm=r0, soc=soc_end, soc_start=np.asarray(soc0), chemical_power_w=ocv * current,
        internal_loss_w=internal,
        coulombic_loss_w=np.where(charging, ocv * (1.0 - eta_c) * -current, 0.0),
        stored_power_w=ocv * dq / dt,
        unserved_w=np.where(infeasible, demand_w - terminal, 0.0),
        over_power=infeasible | (demand_w > rp.max_discharge_power_w) | (-demand_w > rp.max_charge_power_w),
        over_current=np.abs(current) > rp.max_current_a,
        soc_out_of_window=(soc_end < rp.soc_min - 1e-12) | (soc_end > rp.soc_max + 1e-12),
        voltage_out_of_range=(v_lo < ns * rp.min_cell_voltage_v) | (v_hi > ns * rp.max_cell_voltage_v),
        polarisation_power_w=polarisation, end_voltage_v=v_end_t,
        branch_voltage_v=tuple(branch_v), branch_loss_w=tuple(branch_loss),
    )


def rc_current(p: RCParams, current_a: ArrayLike, dt_s: ArrayLike, soc_init: float | F64,
               v_rc_init: Sequence[ArrayLike] | None = None) -> RCFlow:
    """Evaluate the rc pack for a prescribed current (positive = discharge), e.g. a cycler log.

    ``v_rc_init`` gives each branch's pack voltage at the start (default: relaxed, 0 V); pass
    ``[v[..., -1] for v in flow.branch_voltage_v]`` to continue a previous run.
    """
    current = np.asarray(current_a, dtype=float)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), current.shape)
    return _flow(p, current, dt, np.asarray(soc_init, dtype=float), _v_init(p, v_rc_init), current < 0.0)


def rc(p: RCParams, power_w: ArrayLike, dt_s: ArrayLike, soc_init: float | F64,
       v_rc_init: Sequence[ArrayLike] | None = None, tol: float = 1e-10, max_iter: int = 50) -> RCFlow:
    """Evaluate the rc pack for a terminal power demand (positive = discharge).

    Currents come from the interval-mean quadratic of the module docstring, solved as a fixed
    point over the whole array until the currents change by less than ``tol`` of their largest
    value (as rint). Every energy line is then computed from the final currents, so the audit
    identity holds whatever ``tol``. Powers above ``E_eff²/(4·R_eff)`` cannot be delivered; the current
    is then held at ``E_eff/(2·R_eff)`` and the shortfall is reported in ``unserved_w``.
    """
    power = np.asarray(power_w, dtype=float)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), power.shape)
    soc0 = np.asarray(soc_init, dtype=float)
    v_init = _v_init(p, v_rc_init)
    rp = p.rint
    charging = power < 0.0

    def solve(current: F64) -> tuple[F64, NDArray[np.bool_]]:
        _, _, soc_mid = _soc_path(p, current, dt, soc0, charging)
        e_eff = rp.ocv_v(soc_mid)
        r_eff = rp.resistance_ohm(soc_mid, charging)
        for r, _tau, _a, g, v_start, _v_end in _branch_states(p, current, dt, v_init):
            e_eff = e_eff - g * v_start
            r_eff = r_eff + r * (1.0 - g)
        return quadratic_current_a(e_eff, r_eff, power)

    current, infeasible = fixed_point_current_a(solve, power, tol, max_iter)
    return _flow(p, current, dt, soc0, v_init, charging, power, infeasible)
