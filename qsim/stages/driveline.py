"""Gear stages (final drive, gearbox): ratio, efficiency or torque-loss map, spin loss.

Output side (towards the wheels) torque ``T_o`` and speed ``ω_o``; input speed ``ω_i = i·ω_o``.

* constant efficiency η: ``T_i = T_o/(i·η)`` when power flows to the wheels (``T_o ≥ 0``),
  ``T_i = T_o·η/i`` when it flows back (regeneration, engine braking);
* torque-loss map (``model = "map"``): ``T_i = T_o/i + T_loss(ω_i, T_o/i)``; the loss torque opposes
  rotation in both directions;
* a constant spin loss ``P_spin`` while turning (bearings, churning): ``T_i += P_spin/ω_i`` for
  ``ω_i > 0``.

Loss power ``P_loss = T_i·ω_i - T_o·ω_o`` is ≥ 0 by construction.
Reference: Guzzella & Sciarretta, *Vehicle Propulsion Systems*, §3.2 (gear-box models).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qsim.core.maps import Map2D
from qsim.core.shapes import ndim_of, shape_of
from qsim.kernels.compile import FloatOrArray, arrays, formula, select

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class GearStageParams:
    efficiency: float | F64 = 1.0
    spin_loss_w: float | F64 = 0.0
    loss_map: Map2D | None = None  # loss torque at the input over input speed × ideal input torque


@dataclass(frozen=True)
class GearFlow:
    input_torque_nm: F64
    input_speed_radps: F64
    loss_w: F64


def _direct(p: GearStageParams, ratio: float | F64) -> bool:
    """A stage that passes torque and speed through unchanged: ratio 1, efficiency 1, no loss map."""
    return (p.loss_map is None and ndim_of(ratio) == 0 and ratio == 1.0 and ndim_of(p.efficiency) == 0
            and p.efficiency == 1.0)


def _spinless(p: GearStageParams) -> bool:
    """A stage without spin loss (one scalar zero)."""
    return ndim_of(p.spin_loss_w) == 0 and p.spin_loss_w == 0.0


@formula
def efficiency_torque(ideal: FloatOrArray, t_out: FloatOrArray, eta: FloatOrArray) -> FloatOrArray:
    """Input torque of a constant-efficiency stage from the ideal ``T_o/i``: ``/η`` when power flows
    to the wheels (``T_o ≥ 0``), ``·η`` when it flows back."""
    return select(t_out >= 0.0, ideal / eta, ideal * eta)


@formula
def stage_losses(t_in: FloatOrArray, w_in: FloatOrArray, t_out: FloatOrArray, w_out: FloatOrArray,
                 spin_w: FloatOrArray, spinless: bool) -> tuple[FloatOrArray, FloatOrArray]:
    """(input torque with the spin loss's ``P_spin/ω_i`` while turning, loss ``T_i·ω_i − T_o·ω_o +
    P_spin``); ``spinless``: no spin loss (one scalar zero), the torque as it is."""
    if spinless:
        return t_in, t_in * w_in - t_out * w_out
    turning = w_in > 0.0
    spin = select(turning, spin_w / select(turning, w_in, 1.0), 0.0)
    return t_in + spin, t_in * w_in - t_out * w_out + select(turning, spin_w, 0.0)


@formula
def constant_efficiency_stage(t_out: FloatOrArray, w_out: FloatOrArray, ratio: FloatOrArray, eta: FloatOrArray,
                              spin_w: FloatOrArray,
                              spinless: bool) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
    """(input torque, input speed, loss) of a constant-efficiency gear stage (the module text)."""
    w_in = w_out * ratio
    t_in = efficiency_torque(t_out / ratio, t_out, eta)
    t, loss = stage_losses(t_in, w_in, t_out, w_out, spin_w, spinless)
    return t, w_in, loss


@formula
def reflected_limit(limit: FloatOrArray, ratio: FloatOrArray, eta: FloatOrArray) -> FloatOrArray:
    """A (regenerating) input torque limit seen at the output: ``·i/η`` when negative, else ``·i·η``."""
    reflected = limit * ratio  # (once, for both branches: the same numbers)
    return select(limit < 0.0, reflected / eta, reflected * eta)


def gear_stage(p: GearStageParams, ratio: float | F64, torque_out_nm: F64, speed_out_radps: F64) -> GearFlow:
    """Input torque, speed and loss of a gear stage for the given output."""
    spinless = _spinless(p)
    if spinless and _direct(p, ratio):
        # a direct drive (a BEV without a gearbox): input = output, no loss — what the general
        # formulas below give too, bit for bit, without their eight array passes
        return GearFlow(input_torque_nm=torque_out_nm, input_speed_radps=speed_out_radps,
                        loss_w=np.zeros(np.broadcast_shapes(shape_of(torque_out_nm), shape_of(speed_out_radps))))
    with np.errstate(over="ignore"):  # (a subnormal speed: an infinite spin torque, its power stays P_spin)
        if p.loss_map is None:
            t_in, w_in, loss = constant_efficiency_stage(torque_out_nm, speed_out_radps, ratio, p.efficiency,
                                                         p.spin_loss_w, spinless)
        else:
            w_in = speed_out_radps * ratio
            ideal = torque_out_nm / ratio
            t_in, loss = stage_losses(ideal + np.abs(p.loss_map(w_in, ideal)), w_in, torque_out_nm,
                                      speed_out_radps, p.spin_loss_w, spinless)
    return GearFlow(input_torque_nm=arrays(t_in), input_speed_radps=arrays(w_in), loss_w=arrays(loss))


@formula
def braking_limit(limit: FloatOrArray, w_in: FloatOrArray, ratio: FloatOrArray, eta: FloatOrArray,
                  spin_w: FloatOrArray, spinless: bool) -> FloatOrArray:
    """The output torque at which a constant-efficiency stage's input torque is ``limit`` (≤ 0, a
    machine's braking limit) with its spin loss: the braking first covers the stage's own losses,
    ``T_o = (T_lim − P_spin/ω_i)·i/η`` (the inverse of :func:`constant_efficiency_stage` there)."""
    if spinless:
        return reflected_limit(limit, ratio, eta)
    turning = w_in > 0.0
    spin = select(turning, spin_w / select(turning, w_in, 1.0), 0.0)
    return reflected_limit(limit - spin, ratio, eta)


def wheel_torque_limit(p: GearStageParams, ratio: float | F64, input_torque_limit_nm: F64,
                       speed_out_radps: F64 | None = None) -> F64:
    """Output torque that corresponds to a (negative, braking) input torque limit.

    With ``speed_out_radps`` the stage's spin loss (and a loss map's loss torque) is covered by the
    braking first, exactly (:func:`braking_limit`; a loss map by fixed-point steps on the loss at the
    ideal torque); without it the spin loss is neglected (the machine then sees slightly less braking
    torque than its limit: the electric chains size their regenerative share so).
    """
    if _direct(p, ratio) and (speed_out_radps is None or _spinless(p)):
        return input_torque_limit_nm  # (what the formula below gives, without its passes)
    if p.loss_map is not None:
        if speed_out_radps is None:
            return input_torque_limit_nm * ratio
        w_in = np.asarray(speed_out_radps) * ratio
        spin = np.where(w_in > 0.0, p.spin_loss_w / np.where(w_in > 0.0, w_in, 1.0), 0.0)
        ideal = np.asarray(input_torque_limit_nm) - spin
        for _ in range(4):  # T_i = T_o/i + |T_loss(ω_i, T_o/i)| + P_spin/ω_i = T_lim, solved for T_o/i
            ideal = input_torque_limit_nm - spin - np.abs(p.loss_map(w_in, ideal))
        return arrays(ideal * ratio)
    if speed_out_radps is None:
        return arrays(reflected_limit(input_torque_limit_nm, ratio, p.efficiency))
    return arrays(braking_limit(input_torque_limit_nm, np.asarray(speed_out_radps) * ratio, ratio, p.efficiency,
                                p.spin_loss_w, _spinless(p)))
