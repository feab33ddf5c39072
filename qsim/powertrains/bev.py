"""Battery-electric car (``powertrain = "bev"``): the electric traction side and the battery."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Intervals
from qsim.core.feasibility import limits_bev
from qsim.core.flows import Flows
from qsim.core.shapes import size_of
from qsim.core.vehicle import Vehicle
from qsim.powertrains.common import battery_flow, electric_drive, friction_brakes_w
from qsim.powertrains.registry import Powertrain
from qsim.stages import auxiliaries as aux_stage

F64 = NDArray[np.float64]


def evaluate(veh: Vehicle, iv: Intervals, soc_init: float | F64 | None = None) -> Flows:
    """Wheel → final drive → gearbox → motor → bus (+ accessories, auxiliaries) → battery."""
    soc_init = veh.soc_init if soc_init is None else soc_init
    side = electric_drive(veh, iv)
    rl, wh, br, fd, gb, mf = side.road, side.wheel, side.brakes, side.final_drive, side.gearbox, side.motor
    acc, aux, bus_w = side.accessories, side.auxiliaries, side.bus_power_w
    bat = battery_flow(veh, bus_w, iv.dt_s, soc_init)
    limits = limits_bev(wh, mf, bat)
    power: dict[str, F64 | float] = {
        "aero": rl.aero_power_w, "rolling": rl.rolling_power_w, "grade": rl.grade_power_w,
        "kinetic": rl.inertia_power_w, "friction_brakes": friction_brakes_w(br.friction_loss_w, bat), "final_drive": fd.loss_w,
        "gearbox": gb.loss_w, "motor": mf.loss_w, "accessories": acc.load_w,
        "battery_internal": bat.internal_loss_w, "battery_coulombic": bat.coulombic_loss_w,
        "battery_stored": bat.stored_power_w, "unserved": bat.unserved_w,
    }
    if hasattr(bat, "polarisation_power_w"):
        power["battery_polarisation"] = bat.polarisation_power_w
    power.update(aux_stage.audit_lines(aux))
    if size_of(veh.gear_ratios) > 1:  # rotating parts behind a gearbox of several gears: their own line
        power["geared_inertia"] = rl.geared_inertia_power_w  # (qsim.stages.roadload; the kinetic line excludes them)
    return Flows(intervals=iv, road=rl, wheel=wh, brakes=br, final_drive=fd, gearbox=gb, gear=side.gear,
                 accessories=acc, limits=limits, power_w=power, motor=mf, battery=bat,
                 auxiliaries=aux)


POWERTRAIN = Powertrain(
    name="bev", evaluate=evaluate, summary=None,
    description="battery-electric: motor and battery",
    requires=("motor", "battery"), allows=("gearbox",),
    electric_traction=True, fuelled=False, battery_only=True, engine_drives_wheels=False,
    strategies=(), stacks=lambda veh: True, compiled_totals=True,
    stages=("roadload", "wheel", "brakes", "driveline", "gearbox", "motor", "accessories", "auxiliaries"),
    audit_lines=("aero", "rolling", "grade", "kinetic", "friction_brakes", "final_drive", "gearbox", "geared_inertia", "motor", "accessories",
                 *aux_stage.LINES, "battery_internal", "battery_coulombic", "battery_polarisation", "battery_stored",
                 "unserved"),
)
