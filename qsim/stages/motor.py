"""Electric machines (traction motor, generator) with their inverter or controller.

Sign convention: shaft torque ``T > 0`` motoring, ``T < 0`` generating; electric power
``P_el = T·ω + P_loss(ω, T)`` (positive = drawn from the bus). Three loss models:

* ``map``: a loss-power map over speed × torque converted from the efficiency map (see
  :func:`qsim.core.maps.efficiency_to_loss`), scalable to another size by the torque axis:
  ``P_loss,s(ω, T) = s·P_loss(ω, T/s)`` with ``s = T_peak,new / T_peak,map`` (ADVISOR / QSS scaling,
  efficiency kept at corresponding points).
* ``loss_model``: ``P_loss = k_c·T² + k_i·ω + k_w·ω³ + C`` (copper, iron, windage, constant),
  Guzzella & Sciarretta §3.3; ``C`` applies only while the machine is active (T ≠ 0 or ω ≠ 0).
* ``power_fraction``: efficiency against the output-power fraction ``x = |T·ω|/P_max`` (FASTSim's
  electric machine, ``eff_interp_achieved``): ``P_el = T·ω/η(x)`` motoring, ``P_el = T·ω·η_g``
  generating, ``η_g = η(x)`` or (FASTSim 3.1.0) ``η(0)``; the loss ``T·ω·(1/η − 1)`` resp.
  ``−T·ω·(1 − η_g)`` is ≥ 0.
* ``dc``: DC-machine equivalent circuit for small brushless hub motors: ``T = K·(I - I₀)``,
  back-EMF ``K·ω``, armature resistance ``R``: ``P_el = (K·ω + R·I)·I`` with ``I = T/K + I₀·sgn(ω)``;
  losses ``R·I² + K·I₀·ω`` (friction and no-load loss); the controller adds ``(1/η_c - 1)`` of the
  electric power when motoring and takes ``(1 - η_c)`` when generating.

Envelopes: maximum motoring torque ``T_max(ω)``, generating limit ``T_min(ω) ≤ 0``, and optional
power limits ``P_max`` (both quadrants). For the ``dc`` model the envelope follows from the current
limit and the supply voltage: ``I ≤ I_max`` and ``K·ω + R·I ≤ V_supply``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from qsim.core.errors import VehicleError
from qsim.core.maps import Curve, Map2D, XCells
from qsim.core.shapes import ndim_of, shape_of
from qsim.kernels.compile import (
    BoolOrArray,
    FloatOrArray,
    FloatOrArrayT,
    arrays,
    formula,
    masks,
    maximum,
    minimum,
    select,
)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class MotorParams:
    model: str  # "map" | "loss_model" | "dc"
    max_torque: Curve | None = None  # motoring envelope (unscaled, for "map" and "loss_model")
    min_torque: Curve | None = None  # generating envelope (≤ 0)
    loss_map: Map2D | None = None  # loss power, W (unscaled)
    torque_scale: float | F64 = 1.0
    max_power_w: float | F64 = np.inf
    max_regen_power_w: float | F64 = np.inf
    max_speed_radps: float = np.inf
    # loss model
    k_copper_w_per_nm2: float = 0.0
    k_iron_w_per_radps: float = 0.0
    k_windage_w_per_radps3: float = 0.0
    constant_loss_w: float = 0.0
    # dc model
    k_nm_per_a: float = 0.0
    resistance_ohm: float = 0.0
    no_load_current_a: float = 0.0
    max_current_a: float = np.inf
    supply_voltage_v: float = np.inf
    controller_efficiency: float = 1.0
    # power_fraction model: efficiency over |P_mech|/P_max (max_power_w), regeneration at the same
    # fraction or at the curve's zero-power value
    efficiency_curve: Curve | None = None
    regen_at_zero_power: bool = False
    #: the envelope curves share the loss map's speed axis (set by __post_init__; the kernels read it)
    _shared_speed_axis: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # a map machine whose envelope curves share the loss map's speed axis (the bundled ones do):
        # speeds located once serve all three lookups (:func:`locate`)
        shared = (self.model == "map" and self.loss_map is not None and self.max_torque is not None
                  and self.min_torque is not None and self.max_torque.shares_axis(self.loss_map)
                  and self.min_torque.shares_axis(self.loss_map))
        object.__setattr__(self, "_shared_speed_axis", shared)


@dataclass(frozen=True)
class MotorFlow:
    torque_nm: F64
    speed_radps: F64
    mech_power_w: F64
    elec_power_w: F64
    loss_w: F64
    max_torque_nm: F64
    min_torque_nm: F64
    over_torque: NDArray[np.bool_]
    over_power: NDArray[np.bool_]
    over_speed: NDArray[np.bool_]


def locate(p: MotorParams, speed_radps: F64) -> XCells | None:
    """The speeds (≥ 0, as the chain's are) located on the loss map's speed axis, for
    :func:`torque_limits` and :func:`motor` at those speeds, when the envelope curves share the map's
    axis; otherwise ``None`` (each lookup then locates its own)."""
    if not p._shared_speed_axis or p.loss_map is None:  # (a shared axis implies a loss map)
        return None
    return p.loss_map.locate_x(speed_radps)


def envelope(p: MotorParams) -> tuple[Curve, Curve]:
    """The motoring and generating envelope curves of a ``map`` or ``loss_model`` machine."""
    if p.max_torque is None or p.min_torque is None:
        raise VehicleError(f"a {p.model!r} motor needs its max_torque and min_torque curves",
                           fix="give the motor's torque envelope")
    return p.max_torque, p.min_torque


def _loss_map(p: MotorParams) -> Map2D:
    """The loss map of a ``map`` machine."""
    if p.loss_map is None:
        raise VehicleError("a 'map' motor needs its loss (efficiency) map", fix="give the motor's efficiency map")
    return p.loss_map


def torque_limits(p: MotorParams, speed_radps: F64, cells: XCells | None = None) -> tuple[F64, F64]:
    """Motoring and generating torque limits at the given speeds (power limits included);
    ``cells``: those speeds located (:func:`locate`)."""
    w = np.abs(speed_radps)
    if p.model == "dc":
        k, r = p.k_nm_per_a, p.resistance_ohm
        i_volt = (p.supply_voltage_v - k * w) / r
        i_max = np.minimum(p.max_current_a, np.maximum(i_volt, 0.0))
        t_max = k * (i_max - p.no_load_current_a)
        t_min = -k * p.max_current_a * np.ones_like(w)
    else:
        max_torque, min_torque = envelope(p)
        if cells is not None:
            t_max = max_torque.at(cells) * p.torque_scale
            t_min = min_torque.at(cells) * p.torque_scale
        else:
            t_max = max_torque(w) * p.torque_scale
            t_min = min_torque(w) * p.torque_scale
    unlimited = ndim_of(p.max_power_w) == 0 and ndim_of(p.max_regen_power_w) == 0 and \
        p.max_power_w == np.inf and p.max_regen_power_w == np.inf
    if unlimited:  # no power limits beyond the envelope curves: P/ω = ∞ changes nothing
        return t_max, t_min
    t_max_limited, t_min_limited = power_limited(t_max, t_min, w, p.max_power_w, p.max_regen_power_w)
    return arrays(t_max_limited), arrays(t_min_limited)


@formula
def power_limited(t_max: FloatOrArray, t_min: FloatOrArray, w_abs: FloatOrArray, p_max: FloatOrArray,
                  p_regen: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """The envelope ``(T_max, T_min)`` at speed ``|ω|`` with the power limits ``T ≤ P_max/ω``,
    ``T ≥ −P_regen/ω`` (at standstill the envelope alone)."""
    turning = w_abs > 0.0
    safe_w = select(turning, w_abs, 1.0)
    return (select(turning, minimum(t_max, p_max / safe_w), t_max),
            select(turning, maximum(t_min, -p_regen / safe_w), t_min))


@formula
def regen_torque_limit(min_torque_nm: FloatOrArray, speed_radps: FloatOrArray, max_regen_torque_nm: FloatOrArray,
                       charge_power_w: FloatOrArray) -> FloatOrArray:
    """The most negative machine torque regeneration may use (N·m): the machine's own limit, the
    brake settings' ``max_regen_torque_nm`` and what the bus can absorb (``charge_power_w``: the
    battery's charge power plus the accessories' draw; machine losses neglected, which is conservative)."""
    turning = speed_radps > 0
    return maximum(maximum(min_torque_nm, -max_regen_torque_nm),
                      select(turning, -charge_power_w / select(turning, speed_radps, 1.0), 0.0))


@formula
def map_loss(scale: FloatOrArray, loss: FloatOrArray, torque_nm: FloatOrArray,
             speed_radps: FloatOrArray) -> FloatOrArray:
    """The scaled map loss ``s·P_loss(ω, T/s)`` (``loss``: the map at ``T/s``) of an active machine;
    a machine at rest with no torque is inactive (the map's (0, 0) point is interpolated from its
    neighbours, see efficiency_to_loss, and would otherwise dissipate power while parked)."""
    return select((torque_nm != 0.0) | (speed_radps != 0.0), scale * loss, 0.0)


#: the relative (and, for torque, absolute) tolerance of the envelope checks
TOL = 1e-9


@formula
def over_torque(torque_nm: FloatOrArray, t_max: FloatOrArray, t_min: FloatOrArray) -> BoolOrArray:
    """Whether the torque is outside the envelope ``[T_min, T_max]``."""
    return (torque_nm > t_max * (1 + TOL) + TOL) | (torque_nm < t_min * (1 + TOL) - TOL)


@formula
def over_power(mech_w: FloatOrArray, p_max: FloatOrArray, p_regen: FloatOrArray) -> BoolOrArray:
    """Whether the shaft power exceeds the motoring or the generating power limit."""
    return (mech_w > p_max * (1 + TOL)) | (-mech_w > p_regen * (1 + TOL))


@formula
def over_speed(speed_radps: FloatOrArrayT, w_max: FloatOrArray) -> BoolOrArray:
    """Whether the speed exceeds the machine's maximum."""
    return abs(speed_radps) > w_max * (1 + TOL)


def loss_power(p: MotorParams, speed_radps: F64, torque_nm: F64, cells: XCells | None = None) -> F64:
    """Loss power of the machine (and its inverter) at the operating points (``cells``: the speeds
    located, :func:`locate`)."""
    if p.model == "map":
        s = p.torque_scale
        t = torque_nm / s
        loss_map = _loss_map(p)
        return arrays(map_loss(s, loss_map(speed_radps, t) if cells is None else loss_map.at_x(cells, t),
                               torque_nm, speed_radps))
    if p.model == "loss_model":
        w = speed_radps
        active = (torque_nm != 0.0) | (w != 0.0)
        loss: F64 = (p.k_copper_w_per_nm2 * torque_nm * torque_nm + p.k_iron_w_per_radps * np.abs(w)
                     + p.k_windage_w_per_radps3 * np.abs(w) ** 3 + np.where(active, p.constant_loss_w, 0.0))
        return loss
    if p.model == "power_fraction":
        return arrays(power_fraction_loss(p, torque_nm * speed_radps))
    if p.model == "dc":
        w = speed_radps
        current = torque_nm / p.k_nm_per_a + p.no_load_current_a * np.sign(w)
        machine = p.resistance_ohm * current * current + p.k_nm_per_a * p.no_load_current_a * np.abs(w)
        p_machine = torque_nm * w + machine
        eta = p.controller_efficiency
        controller = np.where(p_machine > 0.0, p_machine * (1.0 / eta - 1.0), -p_machine * (1.0 - eta))
        return machine + controller
    raise ValueError(p.model)


def power_fraction_loss(p: MotorParams, mech_w: F64) -> F64:
    """The loss of a ``power_fraction`` machine at the shaft powers ``mech_w`` (W; module text)."""
    curve = p.efficiency_curve
    if curve is None:
        raise VehicleError("a 'power_fraction' motor needs its efficiency curve", fix="give motor.efficiency_curve")
    mech = np.asarray(mech_w, dtype=float)
    eta = curve(np.abs(mech) / p.max_power_w)
    eta_regen = curve(np.zeros(1))[0] if p.regen_at_zero_power else eta
    loss: F64 = np.where(mech > 0.0, mech * (1.0 / eta - 1.0), -mech * (1.0 - eta_regen))
    return loss


def motor(p: MotorParams, torque_nm: F64, speed_radps: F64,
          limits: tuple[F64, F64] | None = None, cells: XCells | None = None) -> MotorFlow:
    """Electric power, loss and envelope checks at the demanded shaft torque and speed.

    ``limits`` are the torque limits at ``speed_radps`` if the caller has them already; ``cells``
    those speeds located on the loss map (:func:`locate`).
    """
    t_max, t_min = torque_limits(p, speed_radps, cells) if limits is None else limits
    loss = loss_power(p, speed_radps, torque_nm, cells)
    mech, elec = electric_power(torque_nm, speed_radps, loss)
    # (a limit of +∞, none set, is never exceeded: those comparison passes are skipped)
    none = np.zeros(shape_of(mech), dtype=bool)
    unlimited = _infinite(p.max_power_w) and _infinite(p.max_regen_power_w)
    return MotorFlow(
        torque_nm=torque_nm, speed_radps=speed_radps, mech_power_w=arrays(mech), elec_power_w=arrays(elec),
        loss_w=loss, max_torque_nm=t_max, min_torque_nm=t_min,
        over_torque=masks(over_torque(torque_nm, t_max, t_min)),
        over_power=none if unlimited else masks(over_power(mech, p.max_power_w, p.max_regen_power_w)),
        over_speed=none if _infinite(p.max_speed_radps) else masks(over_speed(speed_radps, p.max_speed_radps)),
    )


def _infinite(limit: float | F64) -> bool:
    return ndim_of(limit) == 0 and limit == np.inf


@formula
def electric_power(torque_nm: FloatOrArray, speed_radps: FloatOrArray,
                   loss_w: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """(shaft power ``T·ω``, electric power ``T·ω + P_loss``), W."""
    mech = torque_nm * speed_radps
    return mech, mech + loss_w
