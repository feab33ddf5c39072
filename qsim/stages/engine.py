"""Combustion engine: fuel rate from a speed × torque map, envelope, idle and fuel cut-off.

``ṁ_f = map(ω, T)`` in g/s (bilinear; below the map's lowest torque the fuel rate is continued
linearly in torque — the Willans-line behaviour of real engines — and floored at zero). Fuel power
``P_f = ṁ_f·LHV``; the engine's loss is the fuel energy not turned into shaft work,
``P_loss = P_f - T·ω`` (in overrun with fuel cut-off ``T < 0``, so the loss is the drag work the
engine absorbs).

Operating modes per interval:

* fuelled: ``T > 0`` at ``ω ≥ ω_idle``;
* overrun: ``T ≤ 0`` with the clutch closed above idle. With ``fuel_cut`` on, no fuel where the
  engine is at its closed-throttle drag torque ``T_drag`` (the chain gives any further braking to the
  friction brakes). An unfuelled engine cannot absorb less than its own drag, so a demand between
  ``T_drag`` and zero is met the cheaper of two ways: a lightly fired engine, whose fuel follows the
  Willans line continued below the map (floored at zero), or an interval shared between cut-off (at
  ``T_drag``) and firing at zero torque, ``ṁ(ω, 0)·(T - T_drag)/(-T_drag)``. The fuel rate is then
  continuous in ``T``: no jump at the cut-off, which would make 1 kg more mass (a slightly harder
  engine braking) look like a saving of whole grams. Without fuel cut-off the map at ``T`` is used
  throughout;
* idle: clutch open, ``ω = ω_idle``, ``T`` = accessory torque, fuel from the map (or a given idle rate);
* off: at standstill when ``stop_at_standstill`` is set (start–stop): no fuel, no torque.

The QSS Toolbox's conventions as options: ``cut_torque_nm`` cuts the fuel wherever the clutch is
closed and ``T`` is below it (in place of the cut-off at the drag torque and the shared firing), an
idle fuel given as a power (``engine.idle_fuel_power_w``, built into ``idle_fuel_rate_gps``), and
``extra_fuel_power_w``, the accessories as a fuel power added while the engine runs (on the engine's
loss line).

Scaling to another size follows ADVISOR: ``ṁ_s(ω, T) = s·ṁ(ω, T/s)``, envelope × s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from qsim.core.maps import Curve, Map2D, XCells
from qsim.core.shapes import ndim_of, shape_of
from qsim.kernels.compile import (
    BoolOrArray,
    FloatOrArray,
    arrays,
    formula,
    masks,
    maximum,
    minimum,
    select,
)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class EngineParams:
    fuel_map: Map2D  # fuel rate g/s (unscaled)
    max_torque: Curve
    closed_throttle_torque: Curve  # ≤ 0
    idle_speed_radps: float
    max_speed_radps: float
    lhv_jpkg: float
    density_kgpl: float
    co2_gpg: float  # g CO2 per g fuel
    torque_scale: float | F64 = 1.0
    idle_fuel_rate_gps: float | None = None
    launch_speed_radps: float | None = None
    fuel_cut: bool = True
    stop_at_standstill: bool = False
    #: the power_fraction model (:func:`power_fraction_engine`): efficiency over ``P/P_max``, W
    efficiency_curve: Curve | None = None
    max_power_w: float = np.inf
    #: the QSS Toolbox's conventions: fuel cut wherever the clutch is closed and the torque is below
    #: this (unscaled; None: the cut-off at the drag torque), and a fuel power added while running, W
    cut_torque_nm: float | None = None
    extra_fuel_power_w: float | F64 = 0.0
    #: the envelope curves share the fuel map's speed axis (set by __post_init__; the kernels read it)
    _shared_speed_axis: bool = field(init=False, repr=False, compare=False)
    #: the torque tolerance of "at zero torque" and "at the drag torque", unscaled: TOL × the peak torque
    _torque_tol_nm: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # the envelope curves usually share the fuel map's speed axis (ADVISOR's do): then the engine
        # speeds are located on it once per evaluation, not three times (:func:`engine`)
        shared = self.max_torque.shares_axis(self.fuel_map) and self.closed_throttle_torque.shares_axis(self.fuel_map)
        object.__setattr__(self, "_shared_speed_axis", shared)
        peak = float(np.max(np.abs(np.asarray(self.max_torque.y, dtype=float)), initial=1.0))
        object.__setattr__(self, "_torque_tol_nm", TOL * peak)


@dataclass(frozen=True)
class EngineFlow:
    torque_nm: F64
    speed_radps: F64
    fuel_rate_gps: F64
    fuel_power_w: F64
    loss_w: F64
    max_torque_nm: F64
    over_torque: NDArray[np.bool_]
    over_speed: NDArray[np.bool_]
    on: NDArray[np.bool_]


#: relative tolerance of the envelope checks and of "at the drag torque"
TOL = 1e-9


@formula
def scaled_fuel_rate(scale: FloatOrArray, value: FloatOrArray) -> FloatOrArray:
    """The fuel rate of an engine scaled by ``s`` from the map's value at ``T/s``: ``s·ṁ``, floored at zero, g/s."""
    return maximum(scale * value, 0.0)


@formula
def fuel_cut_off(rate: FloatOrArray, torque: FloatOrArray, drag: FloatOrArray, idling: BoolOrArray,
                 tol: FloatOrArray) -> tuple[FloatOrArray, BoolOrArray]:
    """(fuel rate with cut-off at the drag torque — none there, to round-off of the chain's sums —,
    and whether the torque lies in the band between the drag and zero, where :func:`shared_firing` applies).
    ``tol``: the torque tolerance, scaled to the engine (:func:`torque_tolerance`): a torque of round-off
    size above zero (a map without motoring data, drag 0: the chain's sums give ±2e-16) is overrun."""
    overrun = (torque <= tol) & np.logical_not(idling)
    cut = overrun & (torque <= drag * (1.0 - TOL) + tol)
    return select(cut, 0.0, rate), overrun & np.logical_not(cut)


@formula
def shared_firing(rate: FloatOrArray, torque: FloatOrArray, drag: FloatOrArray, firing: FloatOrArray) -> FloatOrArray:
    """The cheaper of light firing (``rate``) and an interval shared between cut-off and firing at zero
    torque (``firing``: ṁ(ω, 0)), ``ṁ(ω, 0)·(T − T_drag)/(−T_drag)``: continuous in ``T``."""
    return minimum(rate, firing * (torque - drag) / -drag)


@formula
def engine_over_torque(torque: FloatOrArray, t_max: FloatOrArray) -> BoolOrArray:
    return torque > t_max * (1 + TOL)


@formula
def engine_over_speed(speed: FloatOrArray, w_max: FloatOrArray) -> BoolOrArray:
    return speed > w_max * (1 + TOL)


@formula
def engine_braking(drag: FloatOrArray, shaft_load_w: FloatOrArray, speed: FloatOrArray,
                   closed: BoolOrArray) -> FloatOrArray:
    """Engine braking at the gearbox input (≤ 0 where the drag wins): the drag torque less the shaft
    loads' torque where the clutch is closed, else 0 (``shaft_load_w`` at ``speed``, or at 1 where open)."""
    return select(closed, drag - shaft_load_w / select(closed, speed, 1.0), 0.0)


def torque_tolerance(p: EngineParams) -> float | F64:
    """The tolerance of the overrun and cut-off tests: :data:`TOL` × the engine's peak torque (N·m)."""
    return p._torque_tol_nm * p.torque_scale


def drag_torque(p: EngineParams, speed_radps: F64, cells: XCells | None = None) -> F64:
    """Closed-throttle (motoring) drag torque, ≤ 0 (``cells``: the speeds located, :func:`engine`)."""
    curve = p.closed_throttle_torque
    return (curve(speed_radps) if cells is None else curve.at(cells)) * p.torque_scale


def braking_torque(p: EngineParams, speed_radps: F64, closed: NDArray[np.bool_],
                   shaft_load_w: Callable[[F64], FloatOrArray]) -> F64:
    """Engine braking at the gearbox input (N·m, ≤ 0 where the drag wins): with the clutch closed the
    engine absorbs its closed-throttle drag less the torque of the shaft loads it still drives
    (``shaft_load_w(speed_radps)``, W); 0 where the clutch is open."""
    return arrays(engine_braking(drag_torque(p, speed_radps), shaft_load_w(np.where(closed, speed_radps, 1.0)),
                                 speed_radps, closed))


def power_fraction_engine(curve: Curve, max_power_w: float, idle_speed_radps: float, max_speed_radps: float, *,
                          lhv_jpkg: float, density_kgpl: float, co2_gpg: float, idle_fuel_rate_gps: float | None = None,
                          stop_at_standstill: bool = False) -> EngineParams:
    """An engine of efficiency ``η(P/P_max)`` over its output-power fraction (FASTSim's fuel converter):
    fuel power ``P/η`` for ``P = T·ω > 0`` at any speed, none for ``P ≤ 0``; no closed-throttle drag;
    the torque envelope ``P_max/ω`` on a speed grid from idle (its fuel map, on the same grid, only
    keeps the map-based helpers working: :func:`fuel_rate` uses the curve)."""
    w = np.geomspace(idle_speed_radps, max_speed_radps, 400)
    t_max = max_power_w / w
    t = np.array([0.0, float(t_max.max())])
    ww, tt = np.meshgrid(w, t, indexing="ij")
    p = ww * tt
    fuel = p / np.interp(p / max_power_w, curve.x, curve.y) / lhv_jpkg * 1e3
    return EngineParams(fuel_map=Map2D(w, t, fuel, z_name="fuel_rate_gps", source=curve.source),
                        max_torque=Curve(w, t_max), closed_throttle_torque=Curve(w, np.zeros_like(w)),
                        idle_speed_radps=idle_speed_radps, max_speed_radps=max_speed_radps, lhv_jpkg=lhv_jpkg,
                        density_kgpl=density_kgpl, co2_gpg=co2_gpg, idle_fuel_rate_gps=idle_fuel_rate_gps,
                        fuel_cut=True, stop_at_standstill=stop_at_standstill, efficiency_curve=curve,
                        max_power_w=max_power_w)


def fuel_rate(p: EngineParams, speed_radps: F64, torque_nm: F64, scale: float | F64 | None = None,
              cells: XCells | None = None) -> F64:
    """Fuel rate in g/s at the operating points (no mode logic); ``scale``: the torque scale of
    those points where they are a subset of the engine's variants (default ``p.torque_scale``);
    ``cells``: the speeds already located on the map's speed axis (:meth:`Map2D.locate_x`).
    A ``power_fraction`` engine: ``T·ω/η(T·ω/P_max)/LHV`` (none for ``T·ω ≤ 0``)."""
    if p.efficiency_curve is not None:
        power = np.asarray(torque_nm * speed_radps, dtype=float) * (1.0 / p.torque_scale)
        eta = p.efficiency_curve(np.clip(power / p.max_power_w, 0.0, 1.0))
        rate: F64 = np.where(power > 0.0, power / eta, 0.0) * (1e3 / p.lhv_jpkg) * p.torque_scale
        return rate
    s = p.torque_scale if scale is None else scale
    m = p.fuel_map
    t = torque_nm if ndim_of(s) == 0 and s == 1.0 else torque_nm / s  # (T/1 is T: skip the pass)
    return arrays(scaled_fuel_rate(s, m(speed_radps, t) if cells is None else m.at_x(cells, t)))


def _overrun_fuel_rate(p: EngineParams, speed: F64, torque: F64, idling: NDArray[np.bool_], rate: F64,
                       cells: XCells | None = None) -> F64:
    """Fuel with cut-off: none at the drag torque; between it and zero the cheaper of light firing
    (the map continued below its lowest torque) and sharing the interval between cut-off and firing
    at zero torque, ``ṁ(ω, 0)·(T - T_drag)/(-T_drag)``, so the fuel rate is continuous in ``T``."""
    drag = drag_torque(p, speed, cells)
    cut, in_band = fuel_cut_off(rate, torque, drag, idling, torque_tolerance(p))
    rate, band = arrays(cut), masks(in_band)
    if band.any():  # (a few passes over every point: cheaper than gathering the band's points)
        m = p.fuel_map
        at_zero = m.at_x_along(m.locate_x(speed) if cells is None else cells, 0.0)  # ṁ(ω, 0): fuel_rate's terms
        with np.errstate(divide="ignore", invalid="ignore"):  # (−T_drag > 0 in the band, maybe 0 elsewhere)
            shared = shared_firing(rate, torque, drag, scaled_fuel_rate(p.torque_scale, at_zero))
        rate = np.where(band, shared, rate)
    return rate


def engine(p: EngineParams, torque_nm: F64, speed_radps: F64, idling: NDArray[np.bool_],
           standstill: NDArray[np.bool_]) -> EngineFlow:
    """Fuel and loss for the demanded engine torque and speed in each mode (module docstring)."""
    if p.stop_at_standstill:
        off = standstill & np.ones(shape_of(torque_nm), dtype=bool)
        torque = np.where(off, 0.0, torque_nm)
        speed = np.where(off, 0.0, speed_radps)
    else:  # (skip the masking work when start-stop is off: the common case)
        off = np.zeros(shape_of(torque_nm), dtype=bool)
        torque, speed = torque_nm, speed_radps
    cells = p.fuel_map.locate_x(speed) if p._shared_speed_axis else None
    rate = fuel_rate(p, speed, torque, cells=cells)
    if p.idle_fuel_rate_gps is not None:
        rate = np.where(idling, p.idle_fuel_rate_gps, rate)
    if p.cut_torque_nm is not None:  # (QSS: a torque threshold instead of the drag)
        rate = np.where((torque < p.cut_torque_nm * p.torque_scale) & ~idling, 0.0, rate)
    elif p.fuel_cut:
        rate = _overrun_fuel_rate(p, speed, torque, idling, rate, cells)
    if np.any(p.extra_fuel_power_w):  # (QSS: the accessories as a fuel power, while the engine runs)
        rate = rate + p.extra_fuel_power_w / p.lhv_jpkg * 1e3
    if p.stop_at_standstill:
        rate = np.where(off, 0.0, rate)
    fuel_power = rate * 1e-3 * p.lhv_jpkg
    t_max = (p.max_torque(speed) if cells is None else p.max_torque.at(cells)) * p.torque_scale
    return EngineFlow(torque_nm=torque, speed_radps=speed, fuel_rate_gps=rate, fuel_power_w=fuel_power,
                      loss_w=fuel_power - torque * speed, max_torque_nm=t_max,
                      over_torque=masks(engine_over_torque(torque, t_max)),
                      over_speed=masks(engine_over_speed(speed, p.max_speed_radps)),
                      on=~off)
