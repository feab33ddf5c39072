"""What a run computed: every stage's flow per interval, the feasibility masks and the audit's lines."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from qsim.battery.rint import BatteryFlow
from qsim.core.cycle import Intervals
from qsim.core.feasibility import Limits
from qsim.stages.accessories import AccessoryFlow
from qsim.stages.auxiliaries import AuxFlow
from qsim.stages.brakes import BrakeFlow
from qsim.stages.driveline import GearFlow
from qsim.stages.motor import MotorFlow
from qsim.stages.roadload import RoadLoad
from qsim.stages.wheel import WheelFlow

if TYPE_CHECKING:  # type names only: a battery-electric run never loads the engine, genset or power net
    from qsim.powertrains.power_net import PowerNetFlow
    from qsim.stages.clutch import ClutchFlow
    from qsim.stages.converter import ConverterFlow
    from qsim.stages.engine import EngineFlow
    from qsim.stages.genset import GensetFlow, OperatingLine
    from qsim.strategies.problem import Decision

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class HybridFlows:
    """A hybrid's supervisory side: the strategy's decision, the genset's flow and what it reports."""

    decision: Decision
    genset: GensetFlow
    line: OperatingLine  # the genset's least-fuel operating line
    timeseries: dict[str, F64]  # per-interval columns the result's time series adds (W, N·m, rad/s)
    summary: dict[str, Any] | None = None  # the hybrid's summary fields (single runs; None for variants)

    @property
    def operating_line(self) -> dict[str, F64]:
        """The engine's least-fuel operating line, for plots and the Parquet metadata."""
        return {"speed_radps": self.line.engine_speed_radps, "torque_nm": self.line.engine_torque_nm}


@dataclass(frozen=True)
class Flows:
    """Everything a run computed, per interval (time on the last axis)."""

    intervals: Intervals
    road: RoadLoad
    wheel: WheelFlow
    brakes: BrakeFlow
    final_drive: GearFlow
    gearbox: GearFlow
    gear: NDArray[np.int64]
    accessories: AccessoryFlow
    limits: Limits
    power_w: dict[str, F64 | float] = field(default_factory=dict)  # the audit's lines (a float where constant)
    motor: MotorFlow | None = None
    battery: BatteryFlow | None = None
    engine: EngineFlow | None = None
    clutch: ClutchFlow | None = None
    generator: MotorFlow | None = None  # series hybrid: the genset's generator
    auxiliaries: AuxFlow | None = None  # with [auxiliaries]
    hybrid: HybridFlows | None = None
    power_net: PowerNetFlow | None = None  # conventional with [power_net]
    converter: ConverterFlow | None = None  # conventional with [torque_converter] (an automatic)
    shift_demand: F64 | None = None  # gearbox.shift = 'shift_map': the accelerator demand in the gear used
