"""Feasibility: which limit each interval violates, and by how much.

Each check is a boolean mask per interval, in priority order (the first violated one is named as
the limiting component). The shortfall is an estimate of the tractive power the vehicle lacks,
``P_wheel·(1 - r)`` with ``r`` the smallest ratio limit/demand among the violated limits (losses
between the limit and the wheel are neglected; ``--trace-miss follow`` computes the achieved speed
exactly instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from qsim.core.shapes import ndim_of, shape_of
from qsim.kernels.compile import BoolOrArray, FloatOrArray, formula

if TYPE_CHECKING:  # (the flow types only)
    from qsim.stages.clutch import ClutchFlow
    from qsim.stages.engine import EngineFlow
    from qsim.stages.motor import MotorFlow
    from qsim.stages.wheel import WheelFlow

F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]


class PackFlow(Protocol):
    """What the limits read of the battery's flow (:class:`qsim.battery.rint.BatteryFlow`; a protocol,
    as the battery module imports :func:`exceeds` from here)."""

    @property
    def terminal_power_w(self) -> F64: ...

    @property
    def unserved_w(self) -> F64: ...

    @property
    def over_power(self) -> Mask: ...

    @property
    def over_current(self) -> Mask: ...

    @property
    def soc_out_of_window(self) -> Mask: ...

    @property
    def voltage_out_of_range(self) -> Mask: ...


@dataclass(frozen=True)
class Limits:
    names: tuple[str, ...]
    masks: NDArray[np.bool_]  # (len(names), …, T)
    ratio: F64 | float  # (…, T): achievable share of the demand, 1 where feasible
    wheel_power_w: F64
    missed: NDArray[np.bool_]  # any limit violated, per interval

    @property
    def limiting(self) -> NDArray[np.intp]:
        """Index into ``names`` of the first violated limit per interval (−1 where feasible)."""
        first = np.argmax(self.masks, axis=0)
        return np.where(self.missed, first, -1)

    @property
    def shortfall_w(self) -> F64:
        return np.where(self.missed, np.maximum(self.wheel_power_w, 0.0) * (1.0 - self.ratio), 0.0)


def exceeds(value: F64, limit: float | F64, magnitude: bool = False) -> NDArray[np.bool_]:
    """``value > limit`` (``|value| > limit`` with ``magnitude``) per element; a scalar limit of +∞
    (none set) is never exceeded, so the comparison passes are skipped."""
    if ndim_of(limit) == 0 and limit == np.inf:
        return np.zeros(shape_of(value), dtype=bool)
    over: NDArray[np.bool_] = (np.abs(value) if magnitude else value) > limit
    return over


def _stacked(*masks: BoolOrArray) -> NDArray[np.bool_]:
    """The masks on a leading axis, broadcast to one shape (``np.array`` when they share it already:
    a fifth of the cost of ``np.stack(np.broadcast_arrays(...))``)."""
    shape = shape_of(masks[0])
    if all(shape_of(m) == shape for m in masks):
        return np.array(masks, dtype=bool)
    return np.stack(np.broadcast_arrays(*masks))


def _ratio(limit: float | F64, demand: F64) -> F64:
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # (subnormal demands)
        r = np.where(np.abs(demand) > 0, np.abs(limit) / np.abs(demand), 1.0)
    ratio: F64 = np.clip(np.nan_to_num(r, nan=1.0, posinf=1.0), 0.0, 1.0)
    return ratio


@formula
def battery_misses(over_power: BoolOrArray, unserved_w: FloatOrArray, over_current: BoolOrArray,
                   voltage_out_of_range: BoolOrArray, soc_out_of_window: BoolOrArray,
                   terminal_w: FloatOrArray) -> tuple[BoolOrArray, BoolOrArray, BoolOrArray, BoolOrArray]:
    """(power, current, voltage, SOC) limits of the pack that miss the trace: each only while it
    discharges (charging limits are the brakes' and the regeneration limit's to keep), and any
    demand it could not serve."""
    discharging = terminal_w > 0.0
    return ((over_power & discharging) | (unserved_w > 0), over_current & discharging,
            voltage_out_of_range & discharging, soc_out_of_window & discharging)


def limits_bev(wh: WheelFlow, mf: MotorFlow, bat: PackFlow) -> Limits:
    """Limits of a battery-electric chain. Only a shortfall in traction misses the trace: excess
    braking goes to the friction brakes, so limits met while braking are not trace misses."""
    driving = wh.torque_nm > 0.0
    # motor_power before motor_torque: the torque envelope includes the power limit (T ≤ P_max/ω), so
    # a power-limited interval always violates both and would otherwise be named motor_torque
    names = ("adhesion", "motor_power", "motor_torque", "motor_speed", "battery_power", "battery_current",
             "battery_voltage", "battery_soc")
    battery_power, over_current, low_voltage, empty = battery_misses(
        bat.over_power, bat.unserved_w, bat.over_current, bat.voltage_out_of_range, bat.soc_out_of_window,
        bat.terminal_power_w)
    masks = _stacked(wh.over_adhesion, mf.over_power, mf.over_torque, mf.over_speed, battery_power,
                     over_current, low_voltage, empty) & driving
    missed = np.asarray(masks.any(axis=0))  # (an array: masks has the limits on a leading axis)
    if not missed.any():
        return Limits(names=names, masks=masks, ratio=1.0, wheel_power_w=wh.power_w, missed=missed)
    ratio = np.minimum.reduce([
        np.where(wh.over_adhesion, _ratio(wh.adhesion_limit_n, wh.force_n), 1.0),
        np.where(mf.over_torque, _ratio(mf.max_torque_nm, mf.torque_nm), 1.0),
        np.where(bat.unserved_w > 0, _ratio(bat.terminal_power_w, bat.terminal_power_w + bat.unserved_w), 1.0),
        np.where(empty, 0.0, 1.0),
    ])
    return Limits(names=names, masks=masks, ratio=ratio, wheel_power_w=wh.power_w, missed=missed)


def limits_conventional(wh: WheelFlow, ef: EngineFlow, cl: ClutchFlow, stall: Mask,
                        unserved_w: float | F64) -> Limits:
    driving = wh.torque_nm > 0.0
    names = ("adhesion", "engine_torque", "engine_speed", "engine_stall", "no_drive")
    no_drive = (unserved_w > 0) & driving & (wh.speed_radps > 0)
    masks = _stacked(wh.over_adhesion, ef.over_torque, ef.over_speed, stall, no_drive) & driving
    missed = np.asarray(masks.any(axis=0))  # (an array: masks has the limits on a leading axis)
    if not missed.any():
        return Limits(names=names, masks=masks, ratio=1.0, wheel_power_w=wh.power_w, missed=missed)
    ratio = np.minimum.reduce([
        np.where(wh.over_adhesion, _ratio(wh.adhesion_limit_n, wh.force_n), 1.0),
        np.where(ef.over_torque & driving, _ratio(ef.max_torque_nm, ef.torque_nm), 1.0),
        np.where(no_drive, 0.0, 1.0),
        np.ones(shape_of(wh.torque_nm)),
    ])
    return Limits(names=names, masks=masks, ratio=ratio, wheel_power_w=wh.power_w, missed=missed)
