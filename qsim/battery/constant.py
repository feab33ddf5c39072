"""Battery pack of constant efficiency (``model = "constant_efficiency"``): FASTSim's reversible
energy storage.

The pack stores ``E`` joules between SOC 0 and 1 and converts with one constant one-way efficiency
``η`` (the round trip is ``η²``): the chemical power is ``P_chem = P/η`` while discharging
(``P > 0`` at the terminals) and ``P_chem = P·η`` while charging, the loss ``P_chem − P ≥ 0`` (the
``battery_internal`` line). ``SOC[k] = SOC[k−1] − P_chem·Δt/E``. There is no voltage model: the
current is reported at the nominal voltage ``V_n`` (``I = P/V_n``). Power limits and the SOC window
are checked as for the Rint pack (its parameters carry them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.battery.rint import BatteryFlow, CellTable, RintParams

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ConstantEfficiencyParams:
    energy_capacity_j: float
    efficiency: float  # one way, 0 < η ≤ 1
    nominal_voltage_v: float


def pack(p: ConstantEfficiencyParams, soc_min: float, soc_max: float, max_discharge_power_w: float,
         max_charge_power_w: float) -> RintParams:
    """The Rint description the rest of qsim reads (capacity, SOC window, power limits): one 'cell'
    of constant OCV ``V_n``, no resistance, the capacity ``E/V_n``."""
    soc = np.array([0.0, 1.0])
    cell = CellTable(soc=soc, ocv_v=np.full(2, p.nominal_voltage_v), r_discharge_ohm=np.zeros(2),
                     r_charge_ohm=np.zeros(2), capacity_ah=p.energy_capacity_j / p.nominal_voltage_v / 3600.0,
                     coulombic_efficiency=1.0, source="constant_efficiency")
    return RintParams(cell=cell, cells_series=1, cells_parallel=1, soc_min=soc_min, soc_max=soc_max,
                      max_discharge_power_w=max_discharge_power_w, max_charge_power_w=max_charge_power_w)


def constant_efficiency(p: ConstantEfficiencyParams, limits: RintParams, power_w: ArrayLike, dt_s: ArrayLike,
                        soc_init: float | F64) -> BatteryFlow:
    """Evaluate the pack for a terminal power demand (positive = discharge)."""
    power = np.asarray(power_w, dtype=float)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), power.shape)
    soc0 = np.asarray(soc_init, dtype=float)
    eta = p.efficiency
    chem = np.where(power > 0.0, power / eta, power * eta)
    soc = (soc0[..., None] if soc0.ndim else soc0) - np.cumsum(chem * dt, axis=-1) / p.energy_capacity_j
    v = np.full(power.shape, p.nominal_voltage_v)
    no = np.zeros(power.shape, dtype=bool)
    return BatteryFlow(
        terminal_power_w=power, current_a=power / p.nominal_voltage_v, ocv_v=v, terminal_voltage_v=v,
        resistance_ohm=np.zeros(power.shape), soc=soc, soc_start=soc0, chemical_power_w=chem,
        internal_loss_w=chem - power, coulombic_loss_w=np.zeros(power.shape), stored_power_w=chem,
        unserved_w=np.zeros(power.shape),
        over_power=(power > limits.max_discharge_power_w) | (-power > limits.max_charge_power_w),
        over_current=no, soc_out_of_window=(soc < limits.soc_min - 1e-12) | (soc > limits.soc_max + 1e-12),
        voltage_out_of_range=no)
