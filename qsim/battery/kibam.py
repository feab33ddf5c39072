"""Battery pack, Kinetic Battery Model (``kibam``): rate-capacity and recovery effects.

Two charge wells (Manwell & McGowan 1993, "Lead acid battery storage model for hybrid energy
systems", Solar Energy 50(5), 399–405; Jongerden & Haverkort 2009, "Which battery model to use?",
IET Software 3(6), 445–457): the *available* well holds the fraction ``c`` of the capacity ``Q`` and
feeds the load; the *bound* well (``1 - c``) refills it through a valve. With well contents ``y1``,
``y2`` and heights ``h1 = y1/c``, ``h2 = y2/(1-c)`` ::

    dy1/dt = -I + k·c·(1-c)·(h2 - h1),      dy2/dt = -k·c·(1-c)·(h2 - h1)

``k`` [1/s] is Manwell & McGowan's rate constant (Jongerden & Haverkort write ``k' = k``; their
``k`` is ``k·c·(1-c)``). ``I`` is the charge drawn from the available well, positive on discharge
(``η_c·I`` while charging, as in rint).

**Exact solution as one first-order state.** The total ``y = y1 + y2`` obeys ``dy/dt = -I``
(a cumulative sum) and the head difference ``δ = h2 - h1`` obeys ``dδ/dt = I/c - k·δ``: the same
linear first-order system as an RC branch (time constant ``1/k``, gain ``1/(c·k)``). For
piecewise-constant current it integrates exactly to ``δ[n] = a·δ[n-1] + (1-a)·I[n]/(c·k)``,
``a = exp(-k·Δt)``, evaluated over the whole array by
:func:`qsim.battery.rc.first_order_response` (``lfilter`` for uniform Δt, an associative scan
otherwise). The wells follow as ``y1 = c·(y - (1-c)·δ)``, ``y2 = (1-c)·(y + c·δ)``, which is
algebraically Manwell & McGowan's closed form (their eq. for ``q1``, ``q2`` over a step).

**Voltage (a modelling choice, not part of KiBaM, which is a charge model).** The OCV table is
evaluated at the *available* state of charge ``s_a = h1/Q = SOC - (1-c)·δ/Q`` — the level of the
well that feeds the load, the analogue of the electrode surface concentration of a diffusion model
— and R0 from the discharge/charge tables at the total SOC: ``V = n_s·OCV(s_a) - R0·I``. Drawing
current lowers ``s_a`` below SOC and the voltage sags; at rest the wells equalise and voltage and
available charge recover. The terminal-power quadratic ``R0·I² - OCV(s̄_a)·I + P = 0`` uses the
interval mean of ``s_a`` (exact mean of δ, as for the RC branch); since ``s̄_a`` depends on the past
currents and on the interval's own current it is solved as a fixed point over the whole array.

**Energy lines** (same names as :class:`qsim.battery.rc.RCFlow`, so one audit covers both):
chemical ``OCV(SOC)·I``, stored ``OCV(SOC)·ΔQ/Δt``, Coulombic loss as rint, terminal
``I·(OCV(s̄_a) - R0·I)``, internal ``R0·I²`` and polarisation ``(OCV(SOC) - OCV(s̄_a))·I``: the power
that goes into the well imbalance. KiBaM defines no energy function for the bound well, so this
line is not split into a dissipated and a recoverable part. ``stored = terminal + internal +
coulombic + polarisation`` per interval.

The model is exhausted when the available well is empty (``y1 ≤ 0``); :func:`kibam_time_to_empty`
gives that time for a constant current in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.battery.rc import decay_factors, first_order_response
from qsim.battery.rint import BatteryFlow, RintParams, fixed_point_current_a, quadratic_current_a

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class KibamParams:
    """Rint pack description (OCV/R0 tables, topology, capacity, limits) plus the two wells."""

    rint: RintParams
    c: float  # available-well fraction of the capacity, 0 < c < 1
    k_per_s: float  # Manwell & McGowan rate constant k (= Jongerden & Haverkort's k'), > 0

    def __post_init__(self) -> None:
        if not 0.0 < self.c < 1.0:
            raise ValueError(f"c must lie in (0, 1) (got {self.c})")
        if not (np.isfinite(self.k_per_s) and self.k_per_s > 0.0):
            raise ValueError(f"k_per_s must be finite and > 0 (got {self.k_per_s})")


@dataclass(frozen=True)
class KibamFlow(BatteryFlow):
    """Battery result of the kibam model: the :class:`BatteryFlow` lines plus the two wells.

    ``stored_power_w = terminal_power_w + internal_loss_w + coulombic_loss_w + polarisation_power_w``
    per interval; ``ocv_v`` is the OCV at the interval's mean total SOC, ``available_ocv_v`` at its
    mean available SOC; ``terminal_voltage_v`` is the interval mean, ``end_voltage_v`` the value at
    the end of the interval. Charges are pack charges at the end of each interval.
    """

    polarisation_power_w: F64
    available_ocv_v: F64
    end_voltage_v: F64  # instantaneous terminal voltage at the end of the interval
    available_soc: F64  # h1/Q at the end of each interval
    available_charge_c: F64  # y1
    bound_charge_c: F64  # y2
    available_empty: NDArray[np.bool_]  # y1 < 0: the model's end of discharge


def _delta_init(p: KibamParams, soc0: F64, available_soc_init: ArrayLike | None) -> F64:
    if available_soc_init is None:
        return np.zeros_like(soc0)
    delta: F64 = (soc0 - np.asarray(available_soc_init, dtype=float)) * p.rint.capacity_c / (1.0 - p.c)
    return delta


def _wells(p: KibamParams, current: F64, dt: F64, soc0: F64, delta0: F64,
           charging: NDArray[np.bool_]) -> tuple[F64, F64, F64, F64, F64]:
    """Charge drawn, SOC (end, mean), head difference (end, interval mean) for a current array."""
    q = p.rint.capacity_c
    c, k = p.c, p.k_per_s
    drawn = np.where(charging, p.rint.eta_c, 1.0) * current  # charge rate out of the available well
    dq = drawn * dt
    soc_end = (soc0[..., None] if soc0.ndim else soc0) - np.cumsum(dq, axis=-1) / q
    soc_mid = soc_end + 0.5 * dq / q
    delta_end = first_order_response(drawn, dt, 1.0 / k, gain=1.0 / (c * k), x_init=delta0)
    d0 = np.broadcast_to(delta0, current.shape[:-1])[..., None]
    delta_start = np.concatenate([d0, delta_end[..., :-1]], axis=-1)
    _, g = decay_factors(dt, 1.0 / k)
    steady = drawn / (c * k)
    delta_mean = steady + (delta_start - steady) * g
    return dq, soc_end, soc_mid, delta_end, delta_mean


def _flow(p: KibamParams, current: F64, dt: F64, soc0: F64, delta0: F64, charging: NDArray[np.bool_],
          demand_w: F64 | None = None, infeasible: NDArray[np.bool_] | None = None) -> KibamFlow:
    rp = p.rint
    q = rp.capacity_c
    c = p.c
    dq, soc_end, soc_mid, delta_end, delta_mean = _wells(p, current, dt, soc0, delta0, charging)
    ocv = rp.ocv_v(soc_mid)
    ocv_a = rp.ocv_v(soc_mid - (1.0 - c) * delta_mean / q)
    r0 = rp.resistance_ohm(soc_mid, charging)
    v_term = ocv_a - r0 * current
    terminal = current * v_term
    if demand_w is None:
        demand_w = terminal
    if infeasible is None:
        infeasible = np.zeros(current.shape, dtype=bool)
    y = soc_end * q
    avail_soc = soc_end - (1.0 - c) * delta_end / q
    y1 = c * avail_soc * q
    ns = rp.cells_series
    return KibamFlow(
        terminal_power_w=terminal, current_a=current, ocv_v=ocv, terminal_voltage_v=v_term,
        resistance_ohm=r0, soc=soc_end, soc_start=np.asarray(soc0), chemical_power_w=ocv * current,
        internal_loss_w=r0 * current * current,
        coulombic_loss_w=np.where(charging, ocv * (1.0 - rp.eta_c) * -current, 0.0),
        stored_power_w=ocv * dq / dt,
        unserved_w=np.where(infeasible, demand_w - terminal, 0.0),
        over_power=infeasible | (demand_w > rp.max_discharge_power_w) | (-demand_w > rp.max_charge_power_w),
        over_current=np.abs(current) > rp.max_current_a,
        soc_out_of_window=(np.minimum(soc_end, avail_soc) < rp.soc_min - 1e-12)
        | (np.maximum(soc_end, avail_soc) > rp.soc_max + 1e-12),
        voltage_out_of_range=(v_term < ns * rp.min_cell_voltage_v) | (v_term > ns * rp.max_cell_voltage_v),
        polarisation_power_w=(ocv - ocv_a) * current, available_ocv_v=ocv_a,
        end_voltage_v=rp.ocv_v(avail_soc) - r0 * current, available_soc=avail_soc,
        available_charge_c=y1, bound_charge_c=(1.0 - c) * (y + c * delta_end), available_empty=y1 < 0.0,
    )


def kibam_current(p: KibamParams, current_a: ArrayLike, dt_s: ArrayLike, soc_init: float | F64,
                  available_soc_init: float | F64 | None = None) -> KibamFlow:
    """Evaluate the kibam pack for a prescribed current (positive = discharge).

    ``available_soc_init`` (default: wells in equilibrium, = ``soc_init``) continues a previous run:
    pass ``flow.soc[..., -1]`` and ``flow.available_soc[..., -1]``.
    """
    current = np.asarray(current_a, dtype=float)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), current.shape)
    soc0 = np.asarray(soc_init, dtype=float)
    return _flow(p, current, dt, soc0, _delta_init(p, soc0, available_soc_init), current < 0.0)


def kibam(p: KibamParams, power_w: ArrayLike, dt_s: ArrayLike, soc_init: float | F64,
          available_soc_init: float | F64 | None = None, tol: float = 1e-10, max_iter: int = 50) -> KibamFlow:
    """Evaluate the kibam pack for a terminal power demand (positive = discharge).

    Same fixed-point scheme and infeasibility rule as :func:`qsim.battery.rint.rint`, with the OCV at
    the mean available SOC (module docstring).
    """
    power = np.asarray(power_w, dtype=float)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), power.shape)
    soc0 = np.asarray(soc_init, dtype=float)
    delta0 = _delta_init(p, soc0, available_soc_init)
    rp = p.rint
    q = rp.capacity_c
    charging = power < 0.0

    def solve(current: F64) -> tuple[F64, NDArray[np.bool_]]:
        _, _, soc_mid, _, delta_mean = _wells(p, current, dt, soc0, delta0, charging)
        e = rp.ocv_v(soc_mid - (1.0 - p.c) * delta_mean / q)
        return quadratic_current_a(e, rp.resistance_ohm(soc_mid, charging), power)

    current, infeasible = fixed_point_current_a(solve, power, tol, max_iter)
    return _flow(p, current, dt, soc0, delta0, charging, power, infeasible)


def kibam_time_to_empty(p: KibamParams, current_a: ArrayLike, soc_init: float | F64 = 1.0) -> tuple[F64, F64]:
    """Time until the available well is empty at constant discharge current, and the charge delivered.

    From wells in equilibrium at ``soc_init`` (``y0 = SOC·Q``), ``y1(t) = 0`` reads
    ``y0 - I·t - (1-c)·I/(c·k)·(1 - e^{-k·t}) = 0``. With ``x = k·t``, ``D = (1-c)/c`` and
    ``B = k·y0/I - D`` this is ``x = B + D·e^{-x}``, solved by the Lambert W function,
    ``x = B + W(D·e^{-B}) = B + ω(ln D - B)`` with the Wright omega function ``ω(z) = W(e^z)``
    (``scipy.special.wrightomega``, which cannot overflow). Equivalent to Manwell & McGowan's
    capacity–rate relation ``I·t = y0·k·c·t / (1 - e^{-k·t} + c·(k·t - 1 + e^{-k·t}))``.
    Returns ``(time_s, charge_c)``; ``inf`` time and ``y0`` charge for zero current.
    """
    from scipy.special import wrightomega  # only needed here

    current = np.asarray(current_a, dtype=float)
    y0 = np.asarray(soc_init, dtype=float) * p.rint.capacity_c
    c, k = p.c, p.k_per_s
    d = (1.0 - c) / c
    with np.errstate(divide="ignore", invalid="ignore"):
        b = k * y0 / current - d
        x = b + np.real(wrightomega(np.log(d) - b))
        t = np.where(current > 0.0, x / k, np.inf)
    charge = np.where(current > 0.0, current * np.where(np.isfinite(t), t, 0.0), y0)
    return t, charge
