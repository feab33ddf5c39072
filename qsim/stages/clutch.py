"""Clutch between engine and gearbox: closed, slipping at launch, or open.

With gearbox input speed ``ω_g`` and torque ``T_g`` (both from the wheels, backward):

* open — at standstill, in neutral, or when braking/coasting below idle speed: the engine idles and
  the gearbox input torque must be zero (a positive demand then cannot be met);
* slipping — launch: ``ω_g < ω_launch`` and ``T_g > 0``: the engine turns at ``ω_launch`` (the idle
  speed unless a launch speed is given) and carries ``T_g``; the slip loss is ``T_g·(ω_launch - ω_g)``;
* closed — otherwise: ``ω_e = ω_g``, ``T_e = T_g``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qsim.kernels.compile import BoolOrArray, FloatOrArray, arrays, formula, masks, select

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ClutchFlow:
    engine_speed_radps: F64
    torque_nm: F64  # torque the clutch passes to the gearbox (engine side = gearbox side)
    slip_loss_w: F64
    open: NDArray[np.bool_]
    slipping: NDArray[np.bool_]
    unmet_torque_nm: F64  # positive gearbox demand that an open clutch cannot carry


@formula
def clutch_state(t_g: FloatOrArray, w_g: FloatOrArray, neutral: BoolOrArray, idle: FloatOrArray,
                 w_launch: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray, BoolOrArray, BoolOrArray]:
    """(engine speed, torque passed, open, slipping) of the clutch at the gearbox input's torque
    ``t_g`` and speed ``w_g`` (the module text; ``w_launch``: the launch speed, or idle)."""
    below = w_g < w_launch
    drive = t_g > 0.0
    slipping = below & drive & np.logical_not(neutral | (w_g <= 0.0))
    open_ = neutral | (w_g <= 0.0) | (below & np.logical_not(drive))
    w_e = select(slipping, w_launch, select(open_, idle, w_g))
    return w_e, select(open_, 0.0, t_g), open_, slipping


@formula
def clutch_losses(t_g: FloatOrArray, w_g: FloatOrArray, torque: FloatOrArray, open_: BoolOrArray,
                  slipping: BoolOrArray, w_launch: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """(slip loss ``T·(ω_launch − ω_g)`` while slipping, W; positive demand an open clutch cannot carry, N·m)."""
    return (select(slipping, torque * (w_launch - w_g), 0.0), select(open_ & (t_g > 0.0), t_g, 0.0))


@formula
def clutch_closes(w_g: FloatOrArray, neutral: BoolOrArray, idle: float, w_launch: float) -> BoolOrArray:
    """Whether the clutch is closed whatever the torque: in gear, at or above the idle and launch speeds."""
    return (w_g >= max(idle, w_launch)) & np.logical_not(neutral)


def clutch(gearbox_torque_nm: F64, gearbox_speed_radps: F64, neutral: NDArray[np.bool_],
           idle_speed_radps: float, launch_speed_radps: float | None = None) -> ClutchFlow:
    w_launch = idle_speed_radps if launch_speed_radps is None else launch_speed_radps
    w_e, torque, open_, slipping = clutch_state(gearbox_torque_nm, gearbox_speed_radps, neutral, idle_speed_radps,
                                                w_launch)
    slip, unmet = clutch_losses(gearbox_torque_nm, gearbox_speed_radps, torque, open_, slipping, w_launch)
    return ClutchFlow(engine_speed_radps=arrays(w_e), torque_nm=arrays(torque), slip_loss_w=arrays(slip),
                      open=masks(open_), slipping=masks(slipping), unmet_torque_nm=arrays(unmet))


def closes(gearbox_speed_radps: F64, neutral: NDArray[np.bool_], idle_speed_radps: float,
           launch_speed_radps: float | None = None) -> NDArray[np.bool_]:
    """Where :func:`clutch` is closed whatever the torque (:func:`clutch_closes`)."""
    w_launch = idle_speed_radps if launch_speed_radps is None else launch_speed_radps
    return masks(clutch_closes(gearbox_speed_radps, neutral, idle_speed_radps, w_launch))


def open_driveline(open_: NDArray[np.bool_], gearbox_torque_nm: F64, gearbox_speed_radps: F64,
                   friction_loss_w: F64) -> tuple[F64, F64]:
    """(friction-brake loss left, unserved power) with the clutch open: the wheels still turn the
    driveline, whose losses are covered first by braking the friction brakes would otherwise do; a
    positive demand left over is unserved (W)."""
    demand = np.where(open_, gearbox_torque_nm * gearbox_speed_radps, 0.0)
    covered = np.minimum(np.maximum(demand, 0.0), friction_loss_w)
    return friction_loss_w - covered, np.maximum(demand, 0.0) - covered
