"""Charge-sustaining correction of a hybrid's fuel: one method for every strategy.

A hybrid run rarely ends at exactly its initial SOC; the fuel is then not comparable between runs.
SAE J1711 (2010, §5.3 / Appendix C) corrects charge-sustaining results linearly in the battery's net
energy change (NEC): ``FC_cs = FC - k·NEC``, with the slope ``k`` from a regression of fuel against
NEC over repeated tests, and waives the correction when ``|NEC|`` is below 1 % of the fuel energy.
qsim applies the same linear correction with a slope derived from the vehicle instead of from
regression (a simulation has no test scatter):

    fuel_cs = fuel + k·E_released,        k = 1 / (η_genset,best · η_charge)

* ``E_released = ∫ P_stored dt`` — the net energy released from the store over the run (the audit's
  ``battery_stored`` source; positive when the SOC fell, so a run that borrowed from the battery
  is charged for it);
* ``η_genset,best`` — the genset's best efficiency (electric out / fuel in) on its operating line;
* ``η_charge`` — the pack's charge-path efficiency (stored / terminal energy) at ``soc_target`` when
  charged at the best-efficiency power (capped at the charge-power limit): Coulombic efficiency
  times the ohmic ``1 - R·|I|/OCV``.

``k`` (J of fuel per J stored) is the fuel the genset would burn, at its best point, to put the
energy back through the battery's charge path: the cheapest way this vehicle has to make up a
deficit, so a corrected fuel is never flattered by ending low. The factor is reported with every
result (``cs_factor``), as are NEC and its share of the fuel energy.
"""

from __future__ import annotations

import numpy as np

from qsim.battery.current import rint_current_a
from qsim.battery.rint import RintParams
from qsim.stages.genset import OperatingLine

J1711_WAIVER = 0.01  # |NEC| / fuel energy below which J1711 allows the uncorrected fuel


def cs_factor(battery: RintParams, line: OperatingLine, soc_target: float, charge_max_w: float = np.inf) -> float:
    """``k = 1/(η_genset,best·η_charge)``: fuel J per J of stored energy (module docstring), where
    ``η_charge`` is stored / terminal energy while charging at the best-efficiency power (capped
    at ``charge_max_w``)."""
    return float(cs_factors(battery, line, soc_target, charge_max_w, 1)[0])


def cs_factors(battery: RintParams, line: OperatingLine, soc_target, charge_max_w, n: int) -> np.ndarray:
    """:func:`cs_factor` for ``n`` design variants at once (``n = 1``: one vehicle): the pack's
    parameters and ``charge_max_w`` scalars or stacked ``(n, 1)``, ``soc_target`` a scalar or ``(n,)``."""
    soc = np.broadcast_to(np.reshape(np.asarray(soc_target, dtype=float), (-1, 1)), (n, 1))
    p = -np.abs(np.minimum(line.best_power_w, charge_max_w)) * np.ones((n, 1))
    ocv = battery.ocv_v(soc)
    r = battery.resistance_ohm(soc, np.ones((n, 1), dtype=bool))
    cur, _ = rint_current_a(ocv, r, p)  # charging: always deliverable
    eta_c = battery.eta_c * np.ones((n, 1))
    eff = np.where(p == 0.0, eta_c, eta_c * ocv * np.divide(cur, p, out=np.zeros_like(p), where=p != 0.0))
    return (1.0 / (line.best_efficiency * eff)).reshape(n)


def corrected_fuel(fuel_j: np.ndarray, released_j: np.ndarray, factor: np.ndarray, lhv_jpkg: np.ndarray,
                   density_kgpl: np.ndarray, km: np.ndarray) -> dict[str, np.ndarray]:
    """``fuel_cs = fuel + k·E_released`` per variant (arrays of one shape) in J, g, l and l/100 km
    (0 where the distance ``km`` is 0)."""
    fuel_cs_j = fuel_j + factor * released_j
    fuel_cs_g = fuel_cs_j / lhv_jpkg * 1e3
    fuel_cs_l = fuel_cs_g * 1e-3 / density_kgpl
    moving = km > 0
    return {"fuel_cs_corrected_j": fuel_cs_j, "fuel_cs_corrected_g": fuel_cs_g, "fuel_cs_corrected_l": fuel_cs_l,
            "fuel_cs_corrected_l_per_100km": np.where(moving, fuel_cs_l / np.where(moving, km, 1.0) * 100.0, 0.0)}
