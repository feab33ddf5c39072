"""A vehicle with its stage parameters built: what the chain and the powertrains read.

:mod:`qsim.io.vehicle` builds it from a vehicle file; nothing here reads files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from qsim.battery.rint import RintParams
from qsim.core.errors import VehicleError
from qsim.stages.accessories import AccessoryParams
from qsim.stages.brakes import BrakeParams
from qsim.stages.driveline import GearStageParams
from qsim.stages.motor import MotorParams
from qsim.stages.roadload import RoadLoadParams
from qsim.stages.wheel import WheelParams

if TYPE_CHECKING:  # type names only: a battery-electric run never loads the engine, genset or power net
    from qsim.battery.constant import ConstantEfficiencyParams
    from qsim.battery.kibam import KibamParams
    from qsim.battery.rc import RCParams
    from qsim.io.schema import Control, VehicleSpec
    from qsim.powertrains.power_net import PowerNetParams
    from qsim.stages.auxiliaries import AuxParams
    from qsim.stages.converter import AutomaticParams
    from qsim.stages.cvt import CvtParams
    from qsim.stages.engine import EngineParams
    from qsim.stages.genset import GensetParams
    from qsim.stages.shift_map import ShiftMapParams

T = TypeVar("T")


@dataclass(frozen=True)
class Vehicle:
    """A validated vehicle with its stage parameters built (immutable)."""

    name: str
    powertrain: str
    spec: VehicleSpec
    raw: dict[str, Any]
    source: str
    sha256: str
    road: RoadLoadParams  # rotating_mass_kg per gear, shape (G,)
    wheel: WheelParams
    brakes: BrakeParams
    final_drive_ratio: float
    final_drive: GearStageParams
    gear_ratios: np.ndarray  # (G,), ones for a vehicle without gearbox
    gearbox: GearStageParams  # efficiency per gear, shape (G,)
    shift: str
    upshift_speeds_mps: np.ndarray | None
    accessories: AccessoryParams
    motor: MotorParams | None = None
    engine: EngineParams | None = None
    battery: RintParams | None = None
    battery_model: RCParams | KibamParams | ConstantEfficiencyParams | None = None  # rc, kibam, constant (None: rint)
    soc_init: float = 0.0
    regen_max_torque_nm: float = np.inf
    derived: dict[str, float] = field(default_factory=dict)
    auxiliaries: AuxParams | None = None  # None without [auxiliaries]
    generator: MotorParams | None = None  # series hybrid: the genset's generator
    genset: GensetParams | None = None  # series hybrid: the genset, with its operating line
    control: Control | None = None  # hybrids: the supervisory strategy and its parameters
    power_net: PowerNetParams | None = None  # conventional with [power_net]
    automatic: AutomaticParams | None = None  # conventional with [torque_converter]: an automatic gearbox
    shift_map: ShiftMapParams | None = None  # gearbox.shift = 'shift_map'
    cvt: CvtParams | None = None  # gearbox.model = 'cvt' (gear_ratios: its candidate ratios)
    # what the passes derive from the parameters once per vehicle (the gear candidates, the compiled
    # passes' arguments): not a parameter (no __init__ argument, so dataclasses.replace starts afresh)
    memo: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def test_mass_kg(self) -> float:
        return float(self.road.mass_kg)


def required(vehicle: Vehicle, part: T | None, section: str) -> T:
    """``part``, one of ``vehicle``'s optional components, which its powertrain needs: the vehicle
    file's validation sees to it (:func:`qsim.powertrains.registry.check_sections`), so this only
    fails for a Vehicle built or replaced by hand without it."""
    if part is None:
        raise VehicleError(f"a '{vehicle.powertrain}' vehicle needs a [{section}] section; {vehicle.name} has none",
                           file=vehicle.source or None, fix=f"add [{section}] to the vehicle file")
    return part
