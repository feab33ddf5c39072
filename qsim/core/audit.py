"""Energy audit: every line is the time integral of a power that its own stage computed.

Sign convention: positive = propulsion / discharge. Sources are the fuel's chemical energy (at LHV),
the release of energy stored in the battery and — only for intervals the powertrain cannot serve —
the unserved demand. Sinks are the losses, the net potential energy (grade) and the change of kinetic
energy (including rotating parts). The residual ``sources - sinks`` is reported; it is round-off
when every stage balances its own power in = power out + loss.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

# audit lines, in cascade order (road → driveline → machines → engine → accessories → battery)
SINKS = ("aero", "rolling", "grade", "kinetic", "friction_brakes", "final_drive", "gearbox", "geared_inertia",
         "clutch_slip",
         "torque_converter", "transmission_pump", "motor", "generator", "engine", "accessories", "hvac", "lighting", "steering", "other_loads", "alternator",
         "lv_loads", "battery_internal", "battery_coulombic", "battery_polarisation", "lv_battery_internal",
         "lv_battery_charge")
SOURCES = ("fuel", "battery_stored", "unserved")
GROUPS = {
    "road": ("aero", "rolling", "grade", "kinetic"),
    "brakes": ("friction_brakes",),  # (the vehicle's own brakes, not the road's load)
    "driveline": ("final_drive", "gearbox", "geared_inertia", "clutch_slip", "torque_converter", "transmission_pump"),
    "machines": ("motor", "generator"),
    "engine": ("engine",),
    "accessories": ("accessories", "hvac", "lighting", "steering", "other_loads", "alternator", "lv_loads"),
    "battery": ("battery_internal", "battery_coulombic", "battery_polarisation", "lv_battery_internal",
                "lv_battery_charge"),
}

# human-readable names of the lines, shared by the terminal table, comparisons and the report
LABELS = {
    "aero": "aerodynamic drag", "rolling": "rolling resistance", "grade": "grade (net potential energy)",
    "kinetic": "kinetic energy change", "friction_brakes": "friction brakes", "final_drive": "final drive",
    "gearbox": "gearbox", "geared_inertia": "geared rotating inertia (shift losses)",
    "clutch_slip": "clutch slip", "torque_converter": "torque converter slip",
    "transmission_pump": "transmission oil pump", "motor": "motor + inverter", "generator": "generator",
    "engine": "engine (fuel not turned into work)", "accessories": "accessory loads", "alternator": "alternator",
    "hvac": "HVAC", "lighting": "lighting", "steering": "power steering", "other_loads": "other loads",
    "battery_internal": "battery internal (I²R)", "battery_coulombic": "battery Coulombic",
    "battery_polarisation": "battery polarisation",
    "lv_loads": "LV power net loads", "lv_battery_internal": "LV battery internal (I²R)",
    "lv_battery_charge": "LV battery (stored energy change)",
    "fuel": "fuel (LHV)", "battery_stored": "battery (stored energy)", "unserved": "unserved demand",
}


@dataclass(frozen=True)
class Audit:
    power_w: dict[str, F64 | float]  # line → power per interval (sinks and sources; a float where constant)
    energy_j: dict[str, float | F64]  # line → energy over the cycle
    sources_j: float | F64
    sinks_j: float | F64
    residual_j: float | F64
    throughput_j: float | F64


def integrate(power_w: F64 | NDArray[np.bool_] | float, dt_s: F64) -> F64 | float:
    """Energy ``Σ_k P_k·Δt_k`` over the last (time) axis, per leading index (J); a mask integrates
    to the time it is set (s).

    With one time grid for every row (``dt_s`` of shape ``(T,)``) this is a matrix–vector product,
    one pass over the data instead of a product array and its sum (≈ 5× faster on a cycle); the
    sum is ordered differently from ``np.sum(P·Δt)``, which changes results by round-off only.
    """
    if (type(power_w) is np.ndarray and power_w.ndim == 1 and power_w.dtype == np.float64
            and type(dt_s) is np.ndarray and dt_s.shape == power_w.shape):  # one run's line
        one: F64 | float = power_w @ dt_s  # (a float64 scalar for these 1-D arrays)
        return one
    p = np.asarray(power_w, dtype=float)
    dt = np.asarray(dt_s, dtype=float)
    if dt.ndim == 2 and dt.shape[0] == 1 and p.ndim >= 2:  # stacked variants on one time grid, (1, T)
        dt = dt[0]
    if dt.ndim == 1 and p.ndim >= 1 and p.shape[-1] == dt.shape[0]:
        lead = p.shape[:-1]
        spread = [n > 1 and st == 0 for n, st in zip(lead, p.strides[:-1])]
        if any(spread):  # a line broadcast along variants (a constant load): integrate its one row
            core = p[tuple(0 if b else slice(None) for b in spread)]
            kept = [1 if b else n for n, b in zip(lead, spread)]
            spread_rows: F64 = np.broadcast_to(np.reshape(core @ dt, kept), lead).copy()
            return spread_rows
        rows: F64 = p @ dt
        return rows
    summed: F64 | float = np.sum(p * dt, axis=-1)
    return summed


def sum_lines(energy: Mapping[str, float | F64], lines: Iterable[str]) -> float | F64:
    """The sum of those ``lines`` present in ``energy``, in the order given (0.0 when none is)."""
    total: float | F64 = 0.0
    for k in lines:
        if k in energy:
            total = total + energy[k]
    return total


def audit(power_w: dict[str, F64 | float], dt_s: F64) -> Audit:
    """Integrate each line and close the balance."""
    energy = {k: integrate(v, dt_s) for k, v in power_w.items()}
    stored = power_w.get("battery_stored")
    return balance(energy, None if stored is None else integrate(np.abs(stored), dt_s), power_w)


def balance(energy: dict[str, float | F64], stored_magnitude_j: float | F64 | None = None,
          power_w: dict[str, F64 | float] | None = None) -> Audit:
    """The balance of the lines' energies: sources, sinks, residual, and the throughput (fuel plus
    ``stored_magnitude_j``, the integral of the battery's |stored power|, where there is a battery)."""
    sources = sum_lines(energy, SOURCES)
    sinks = sum_lines(energy, SINKS)
    throughput = energy.get("fuel", 0.0)
    if stored_magnitude_j is not None:
        throughput = throughput + stored_magnitude_j
    return Audit(power_w={} if power_w is None else power_w, energy_j=energy, sources_j=sources, sinks_j=sinks,
                 residual_j=sources - sinks, throughput_j=throughput)
