"""Torque converter with lock-up clutch, between engine and automatic gearbox.

A hydrodynamic converter is described by two curves of the speed ratio ``ν = ω_t/ω_p`` (turbine
over pump, i.e. gearbox input over engine): the torque ratio ``TR(ν) = T_t/T_p`` and the capacity
factor ``K(ν) = ω_p/√T_p`` (rad/s per √(N·m)); here its inverse square, the capacity
``C(ν) = 1/K² = T_p/ω_p²``, is used, which goes to zero at ``ν = 1`` where a real converter's K
grows without bound (Guzzella & Sciarretta, *Vehicle Propulsion Systems*, 3rd ed., §3.3.3;
Naunheimer et al., *Automotive Transmissions*, 2nd ed., §6.4).

Backward solve (vectorised, a monotone inversion, no iteration): with the turbine's speed ``ω_t``
and demanded torque ``T_t > 0``, ``ω_t/√T_t = ν/√(C(ν)·TR(ν)) = q(ν)``. ``q`` increases from 0 at
stall to ∞ at ``ν = 1`` (checked when the curves are built), so ``ν = q⁻¹(ω_t/√T_t)`` by
interpolation on a fine table of ``q`` (:data:`GRID` points); then ``T_p = T_t/TR(ν)`` and
``ω_p = ω_t/ν`` (at stall, ``ω_t = 0``: ``ω_p = √(T_p/C(0))``); ``T_p = C(ν)·ω_p²`` then holds to the
table's resolution (relative 1e-5). The loss ``T_p·ω_p − T_t·ω_t = T_t·ω_t·(1/(TR·ν) − 1) ≥ 0``
(``TR·ν ≤ 1``) is the converter's own audit line.

Modes per interval:

* **locked** (the lock-up schedule, :func:`lockup`): ``ω_p = ω_t + slip``, ``T_p = T_t``, loss
  ``T_t·slip`` (``slip`` > 0 only in the optional slip-controlled band; 0: no loss at all);
* **open, driven**: the solve above, where it gives ``ω_p ≥ ω_idle``;
* **open, at idle** (light or no demand, braking, standstill — where the solve gives
  ``ω_p < ω_idle``): the engine idles and the converter, at ``ν = ω_t/ω_idle``, absorbs
  ``T_p = C(ν)·ω_idle²`` and passes ``TR(ν)·T_p`` (creep). At standstill (``ν = 0``) this is the
  converter's stall load that raises the idle fuel. The creep beyond the demand is held by the
  friction brakes (the driver's foot): ``(T_creep − T_t)·ω_t``, zero at standstill.
  With no torque demanded above idle speed (coasting, braking with the converter open) the solve
  gives the coupling point: ``ν`` → :data:`NU_END`, the engine turning with the turbine and
  carrying no torque. Overrun (``ν > 1``, the wheels driving the engine through an open converter)
  transmits nothing: engine braking through an open converter is neglected (a decision: a real
  converter passes some at ν > 1; the friction brakes take it here and the engine stays fuelled);
* **decoupled**: neutral (the cycle's gear 0), neutral at stop (``neutral_at_stop``) or an engine
  stopped at standstill: no converter load, the engine idles with its accessories only (or is off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.kernels.compile import BoolOrArray, FloatOrArray, Numbers, arrays, formula, masks, maximum, select

F64 = NDArray[np.float64]

#: points of the inverted table ``ν(q)`` between stall and :data:`NU_END`
GRID = 2001
#: the table's last speed ratio (the capacity is zero at 1)
NU_END = 0.999


@dataclass(frozen=True)
class ConverterCurves:
    """The characteristic on a fine speed-ratio grid: ``nu`` (0 … :data:`NU_END`), ``torque_ratio``,
    ``capacity`` (``1/K²``, N·m/(rad/s)²) and ``q = ν/√(C·TR)``, increasing (:func:`curves`)."""

    nu: F64
    torque_ratio: F64
    capacity: F64
    q: F64
    source: str = "generic"

    @property
    def stall_torque_ratio(self) -> float:
        return float(self.torque_ratio[0])

    @property
    def stall_k_factor(self) -> float:
        """K at stall, rad/s per √(N·m)."""
        return float(1.0 / np.sqrt(self.capacity[0]))


class CurveError(ValueError):
    """A converter characteristic that cannot be used (the message names what is wrong)."""


def curves(speed_ratio: ArrayLike, torque_ratio: ArrayLike, k_factor: ArrayLike, k_scale: float = 1.0,
           source: str = "generic") -> ConverterCurves:
    """Build the fine table from tabulated ``speed_ratio`` (from 0, increasing, < 1),
    ``torque_ratio`` (≥ 1, ``TR·ν ≤ 1``) and ``k_factor`` (> 0, rad/s per √(N·m), scaled by
    ``k_scale``); beyond the last point the capacity falls linearly to zero at ``ν = 1`` and the
    torque ratio stays at its last value. Raises :class:`CurveError`."""
    nu = np.asarray(speed_ratio, dtype=float)
    tr = np.asarray(torque_ratio, dtype=float)
    k = np.asarray(k_factor, dtype=float) * k_scale
    if nu.ndim != 1 or nu.size < 2 or tr.shape != nu.shape or k.shape != nu.shape:
        raise CurveError("needs at least two points of speed_ratio, torque_ratio and k_factor")
    if nu[0] != 0.0 or np.any(np.diff(nu) <= 0.0) or nu[-1] >= 1.0:
        raise CurveError("speed_ratio must start at 0, increase and stay below 1")
    if np.any(~np.isfinite(k)) or np.any(k <= 0.0):
        bad = int(np.flatnonzero(~(k > 0.0))[0])
        raise CurveError(f"k_factor must be > 0 (got {k[bad]:g} at speed ratio {nu[bad]:g})")
    if np.any(tr < 1.0):
        bad = int(np.flatnonzero(tr < 1.0)[0])
        raise CurveError(f"torque_ratio must be ≥ 1 below the coupling point, where the stator freewheels "
                         f"(got {tr[bad]:g} at speed ratio {nu[bad]:g})")
    if np.any(tr * nu > 1.0 + 1e-12):
        bad = int(np.flatnonzero(tr * nu > 1.0 + 1e-12)[0])
        raise CurveError(f"torque_ratio × speed_ratio (the efficiency) exceeds 1 at speed ratio {nu[bad]:g}")
    grid = np.linspace(0.0, NU_END, GRID)
    cap_pts = 1.0 / k**2
    cap = np.where(grid <= nu[-1], np.interp(grid, nu, cap_pts),
                   cap_pts[-1] * (1.0 - grid) / (1.0 - nu[-1]))
    trg = np.interp(grid, nu, tr)
    q = grid / np.sqrt(cap * trg)
    if np.any(np.diff(q) <= 0.0):
        raise CurveError("the curves give no unique engine speed: ν/√(TR·(1/K²)) must increase with the "
                         "speed ratio (K must not fall much faster than the torque ratio)")
    return ConverterCurves(nu=grid, torque_ratio=trg, capacity=cap, q=q, source=source)



@dataclass(frozen=True)
class AutomaticParams:
    """An automatic gearbox's converter, lock-up schedule and hydraulic pump (the gears, their
    efficiencies and the shift choice stay the gearbox's: :class:`qsim.core.vehicle.Vehicle`)."""

    curves: ConverterCurves
    k_scale: float | F64 = 1.0  # K × this (a larger or smaller converter of the same characteristic)
    lockup_min_gear: float | F64 = 2.0  # locked in this gear (1-based) and above …
    lockup_min_speed_mps: float | F64 = 5.0  # … at or above this speed (inf: never; 0 and gear 1: always)
    slip_band_mps: float | F64 = 0.0  # controlled slip of the locked converter below this speed
    slip_radps: float | F64 = 0.0  # that slip
    neutral_at_stop: bool = False  # the box disengages at a stop: no converter load at idle
    pump_c0_w: float | F64 = 0.0  # hydraulic pump: c0 + c1·ω + c2·ω² (W; ω: engine speed)
    pump_c1_wspradps: float | F64 = 0.0
    pump_c2_ws2prad2: float | F64 = 0.0


@dataclass(frozen=True)
class ConverterFlow:
    pump_speed_radps: F64  # = engine speed
    pump_torque_nm: F64  # torque the engine gives the converter's pump (impeller)
    turbine_torque_nm: F64  # torque the turbine passes to the gearbox (≥ the demand: creep)
    speed_ratio: F64
    torque_ratio: F64
    loss_w: F64  # pump power − turbine power
    creep_brake_w: F64  # creep beyond the demand, held by the friction brakes
    oil_pump_w: F64  # the transmission's hydraulic pump, driven by the engine (set by the powertrain)
    locked: NDArray[np.bool_]
    decoupled: NDArray[np.bool_]


@formula
def pump_point(t_t: FloatOrArray, w_t: FloatOrArray, nu: FloatOrArray, tr: FloatOrArray,
               cap: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """(pump torque ``T_t/TR``, pump speed ``ω_t/ν``, at stall ``√(T_p/C)``) of the open converter
    driven at turbine torque ``t_t`` (≥ 0) and speed ratio ``nu`` (from :func:`solve_ratio`): the
    speed ratio exact, so the loss ``T_t·ω_t·(1/(TR·ν) − 1)`` is ≥ 0; the capacity relation
    ``T_p = C·ω_p²`` holds to the inverted table's resolution."""
    t_p = t_t / tr
    turning = (w_t > 0.0) & (nu > 0.0)  # (a subnormal turbine speed can give ν = 0: stall)
    return t_p, select(turning, w_t / select(turning, nu, 1.0), np.sqrt(t_p / cap))


@formula
def idle_point(w_t: FloatOrArray, idle: FloatOrArray, tr: FloatOrArray,
               cap: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """(pump torque ``C(ν)·ω_idle²``, turbine torque ``TR·T_p``) of the open converter with the engine
    at idle, at ``ν = ω_t/ω_idle`` (``tr``, ``cap`` there)."""
    t_p = cap * idle * idle
    return t_p, tr * t_p


@formula
def converter_state(t_t: FloatOrArray, w_t: FloatOrArray, idle: FloatOrArray, locked: BoolOrArray,
                    decoupled: BoolOrArray, slip: FloatOrArray, t_drive: FloatOrArray, w_drive: FloatOrArray,
                    t_idle_p: FloatOrArray, t_idle_t: FloatOrArray
                    ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray, FloatOrArray, FloatOrArray]:
    """(pump speed, pump torque, turbine torque, loss, creep held by the brakes) from the locked,
    driven-open and idle-open points (the module text)."""
    at_idle = np.logical_not(locked) & (w_drive < idle)
    w_p = select(decoupled, idle, select(locked, w_t + slip, select(at_idle, idle, w_drive)))
    t_p = select(decoupled, 0.0, select(locked, t_t, select(at_idle, t_idle_p, t_drive)))
    t_turb = select(decoupled, 0.0, select(locked | np.logical_not(at_idle), t_t, maximum(t_idle_t, t_t)))
    loss = select(decoupled, 0.0, t_p * w_p - t_turb * w_t)
    creep = select(decoupled, 0.0, (t_turb - t_t) * w_t)
    return w_p, t_p, t_turb, loss, creep


def solve_ratio(c: ConverterCurves, turbine_torque_nm: F64, turbine_speed_radps: F64) -> F64:
    """Speed ratio of the open converter driven at the turbine's torque (> 0) and speed:
    ``q⁻¹(ω_t/√T_t)``; :data:`NU_END` where there is no torque."""
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(turbine_torque_nm > 0.0, turbine_speed_radps / np.sqrt(np.maximum(turbine_torque_nm, 1e-300)),
                     np.inf)
    return np.interp(x, c.q, c.nu)


def converter(c: ConverterCurves, turbine_torque_nm: F64, turbine_speed_radps: F64, idle_speed_radps: float,
              locked: NDArray[np.bool_], decoupled: NDArray[np.bool_], slip_radps: F64 | float = 0.0,
              k_scale: float | F64 = 1.0) -> ConverterFlow:
    """The converter's pump (engine-side) speed and torque, and its loss, for the gearbox input's
    demanded torque and speed (the module text); ``k_scale``: K × this (the capacity ÷ its square)."""
    t_d = np.maximum(turbine_torque_nm, 0.0)
    w_t = np.maximum(turbine_speed_radps, 0.0)
    k2 = np.asarray(k_scale, dtype=float) ** 2
    nu = solve_ratio(c, t_d, w_t / np.sqrt(k2))  # (q scales with K: ν = q⁻¹(ω_t/(k·√T_t)))
    tr, cap = np.interp(nu, c.nu, c.torque_ratio), np.interp(nu, c.nu, c.capacity) / k2
    t_drive, w_drive = pump_point(t_d, w_t, nu, tr, cap)
    nu_idle = w_t / idle_speed_radps
    coupled = nu_idle < c.nu[-1]  # beyond: overrun through an open converter, nothing transmitted
    tr_i = np.interp(nu_idle, c.nu, c.torque_ratio)
    cap_i = np.where(coupled, np.interp(nu_idle, c.nu, c.capacity), 0.0) / k2
    t_idle_p, t_idle_t = idle_point(w_t, idle_speed_radps, tr_i, cap_i)
    w_p, t_p, t_turb, loss, creep = converter_state(turbine_torque_nm, w_t, idle_speed_radps, locked, decoupled,
                                                    slip_radps, t_drive, w_drive, t_idle_p, t_idle_t)
    at_idle = ~locked & (arrays(w_drive) < idle_speed_radps)
    w_p = arrays(w_p)
    ratio = np.where(w_p > 0.0, w_t / np.where(w_p > 0.0, w_p, 1.0), 0.0)
    return ConverterFlow(pump_speed_radps=w_p, pump_torque_nm=arrays(t_p), turbine_torque_nm=arrays(t_turb),
                         speed_ratio=ratio, torque_ratio=np.where(at_idle, tr_i, arrays(tr)),
                         loss_w=arrays(loss), creep_brake_w=arrays(creep), oil_pump_w=np.zeros(np.shape(w_p)),
                         locked=masks(np.broadcast_to(locked, np.shape(w_p))),
                         decoupled=masks(np.broadcast_to(decoupled, np.shape(w_p))))


@formula
def locks(gear_index: Numbers, speed_mps: FloatOrArray, turbine_speed_radps: FloatOrArray, min_gear: FloatOrArray,
          min_speed_mps: FloatOrArray, idle: FloatOrArray) -> BoolOrArray:
    """The lock-up schedule: locked in gear ≥ ``min_gear`` (1-based) at or above ``min_speed_mps``,
    with the turbine at or above idle (never at launch)."""
    return (gear_index + 1 >= min_gear) & (speed_mps >= min_speed_mps) & (turbine_speed_radps >= idle)


@formula
def slip_in_band(locked: BoolOrArray, speed_mps: FloatOrArray, band_mps: FloatOrArray,
                 slip_radps: FloatOrArray) -> FloatOrArray:
    """The controlled slip of a locked converter below ``band_mps`` (0 above it)."""
    return select(locked & (speed_mps < band_mps), slip_radps, 0.0)


@formula
def pump_loss(w: FloatOrArray, c0: FloatOrArray, c1: FloatOrArray, c2: FloatOrArray, on: BoolOrArray) -> FloatOrArray:
    """The hydraulic pump's power ``c0 + c1·ω + c2·ω²`` (W) at the pump (engine) speed while the engine
    runs; 0 where it is off."""
    return select(on, maximum(c0 + (c1 + c2 * w) * w, 0.0), 0.0)


@formula
def torque_multiplication(t_turbine: FloatOrArray, t_pump: FloatOrArray) -> FloatOrArray:
    """``T_t/T_p`` (1 where the pump carries no torque)."""
    return select(t_pump > 0.0, t_turbine / select(t_pump > 0.0, t_pump, 1.0), 1.0)

