"""The low-voltage power net as a study: its totals in a run, and the fuel effect of its set-point modes.

The power net itself (alternator map, LV battery, set-points) is :mod:`qsim.powertrains.power_net`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from qsim.core.errors import VehicleError
from qsim.core.simulation import simulate
from qsim.io.vehicle import load_vehicle
from qsim.powertrains.power_net import MODES


def summary(result) -> dict[str, float] | None:
    """Power-net totals of a run (None without a power net)."""
    pnf = result.flows.power_net
    if pnf is None:
        return None
    dt = result.flows.intervals.dt_s
    b = pnf.battery
    j = lambda x: float(np.sum(x * dt))
    return {"mode": pnf.mode, "loads_j": j(pnf.loads_w), "alternator_electric_j": j(pnf.alternator_electric_w),
            "alternator_loss_j": j(pnf.alternator_loss_w), "alternator_shaft_j": j(pnf.alternator_shaft_w),
            "alternator_efficiency": (j(pnf.alternator_electric_w) / j(pnf.alternator_shaft_w)
                                      if j(pnf.alternator_shaft_w) > 0 else None),
            "lv_battery_released_j": j(b.chemical_power_w), "lv_battery_internal_j": j(b.internal_loss_w),
            "lv_soc_start": float(np.ravel(np.asarray(b.soc_start))[0]),
            "lv_soc_end": float(np.ravel(b.soc[..., -1])[0]), "fuel_j": float(result.audit.energy_j["fuel"])}


def fuel_effect(vehicle, cycle) -> dict[str, Any]:
    """Fuel with each set-point mode and with the electric loads off (module docstring)."""
    veh = load_vehicle(vehicle)
    if veh.power_net is None:
        raise VehicleError(f"{veh.name} has no [power_net] section", file=veh.source,
                           fix="add [power_net] to a conventional vehicle (see docs/real_world.md)")
    runs = {m: simulate(replace(veh, power_net=replace(veh.power_net, mode=m)), cycle) for m in MODES}
    off = replace(veh, power_net=None, auxiliaries=None,
                  accessories=replace(veh.accessories, electrical_power_w=0.0))
    fuel_off = float(simulate(off, cycle).audit.energy_j["fuel"])
    rows = {m: summary(r) for m, r in runs.items()}
    reg = rows["regulated"]
    cost = ((reg["fuel_j"] - fuel_off) / reg["alternator_electric_j"]) if reg["alternator_electric_j"] > 0 else 0.0
    for r in rows.values():
        r["fuel_soc_corrected_j"] = r["fuel_j"] + cost * r["lv_battery_released_j"]
        r["electric_fuel_j"] = r["fuel_j"] - fuel_off
    for r in rows.values():
        r["fuel_difference_vs_regulated_j"] = r["fuel_j"] - reg["fuel_j"]
        r["corrected_difference_vs_regulated_j"] = r["fuel_soc_corrected_j"] - reg["fuel_soc_corrected_j"]
    s = runs["regulated"].summary()
    return {"vehicle": veh.name, "cycle": s["cycle"], "distance_m": s["distance_m"], "fuel_without_loads_j": fuel_off,
            "fuel_per_alternator_j": cost, "modes": rows, "default_mode": veh.power_net.mode}
