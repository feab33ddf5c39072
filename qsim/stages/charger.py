"""Wall-plug energy: recharging the battery through a charger.

**What is recharged.** After a run the battery is brought back from its final SOC to the SOC it
started at. The energy the charger must deliver at the battery terminals is the energy the run
took out of the battery's store plus the battery's own losses while recharging:

``E_dc = Σ OCV·ΔQ / η_c + Σ I²·R·Δt`` (over the recharge),

i.e. the electrochemical energy drawn back in (``∫OCV dQ`` between the two SOCs, the run's
``battery_stored`` release, which already includes the run's own Coulombic losses) divided by the
Coulombic efficiency, plus the ohmic loss at the charging current. qsim computes it by running the
battery's own Rint model (:func:`qsim.battery.rint.rint`) at a constant DC charging power
``P_dc = min(charger.charge_power_w, battery.max_charge_power_w)`` from the final SOC until the SOC
reaches the start value again; the last step is cut at the exact crossing (constant current within
a step makes SOC linear in time there). A constant-power charge without the constant-voltage taper
of a real charger: the taper's extra I²R loss is neglected (it is small at the low currents of the
taper).

**Charger.** ``E_ac = E_dc / η(P_dc)`` with ``η`` constant or interpolated linearly (clamped at the
ends) in a table of efficiency against DC charging power. A vehicle file gives it in ``[charger]``
(``model = "constant"`` with ``efficiency``, or ``model = "table"`` with lists ``dc_power_w`` and
``efficiency``; ``charge_power_w``). A vehicle without ``[charger]`` gets :data:`DEFAULT_CHARGER`,
and every report says so.

A run that ends with more charge than it started with needs no recharge: its wall energy is zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from qsim.battery.rint import RintParams, rint
from qsim.core.errors import OptionError

if TYPE_CHECKING:  # (the type name only)
    from qsim.core.vehicle import Vehicle

F64 = NDArray[np.float64]

_STEPS = 400  # time steps of the recharge at the estimated duration


@dataclass(frozen=True)
class ChargerParams:
    """A charger: efficiency (DC out / AC in) at the DC charging power, and that power."""

    dc_power_w: F64  # table axis (one point for a constant efficiency)
    efficiency: F64
    charge_power_w: float = 7000.0
    source: str = ""

    def efficiency_at(self, dc_power_w: float) -> float:
        return float(np.interp(dc_power_w, self.dc_power_w, self.efficiency))

    def describe(self) -> str:
        if self.efficiency.size == 1:
            eff = f"constant efficiency {self.efficiency[0]:.3g}"
        else:
            eff = (f"efficiency {self.efficiency.min():.3g}–{self.efficiency.max():.3g} against DC power "
                   f"{self.dc_power_w[0] / 1000:g}–{self.dc_power_w[-1] / 1000:g} kW")
        return f"{eff}, recharging at {self.charge_power_w / 1000:g} kW DC; {self.source}"


DEFAULT_CHARGER = ChargerParams(
    dc_power_w=np.array([7000.0]), efficiency=np.array([0.90]), charge_power_w=7000.0,
    source="qsim default, the vehicle file has no [charger] (an assumed Level 2 on-board charger)")


def charger_params(vehicle: Vehicle, efficiency: float | None = None) -> ChargerParams:
    """The vehicle's charger (``[charger]``), :data:`DEFAULT_CHARGER` without one.

    ``efficiency`` (0 < η ≤ 1) replaces the efficiency by a constant, e.g. from the command line.
    """
    spec = getattr(vehicle.spec, "charger", None)
    if spec is None:
        base = DEFAULT_CHARGER
    elif spec.model == "table":
        base = ChargerParams(dc_power_w=np.asarray(spec.dc_power_w, dtype=float),
                             efficiency=np.asarray(spec.efficiency, dtype=float),
                             charge_power_w=spec.charge_power_w, source=f"[charger] of {vehicle.source}")
    else:
        base = ChargerParams(dc_power_w=np.array([spec.charge_power_w]), efficiency=np.array([spec.efficiency]),
                             charge_power_w=spec.charge_power_w, source=f"[charger] of {vehicle.source}")
    if efficiency is None:
        return base
    if not 0.0 < efficiency <= 1.0:
        raise OptionError(f"charger efficiency must be in (0, 1] (got {efficiency:g})",
                          fix="give the efficiency as a fraction, e.g. 0.9")
    return ChargerParams(dc_power_w=np.array([base.charge_power_w]), efficiency=np.array([float(efficiency)]),
                         charge_power_w=base.charge_power_w, source="given on the command line")


@dataclass(frozen=True)
class Recharge:
    """A recharge from ``soc_from`` to ``soc_to`` (energies in J, positive into the battery)."""

    soc_from: float
    soc_to: float
    dc_power_w: float
    duration_s: float
    dc_energy_j: float  # at the battery terminals
    stored_energy_j: float  # put into the store, ∫OCV dQ
    internal_loss_j: float  # I²R while charging
    coulombic_loss_j: float
    efficiency: float
    ac_energy_j: float  # from the wall
    charger: ChargerParams

    @property
    def charger_loss_j(self) -> float:
        return self.ac_energy_j - self.dc_energy_j

    def as_dict(self) -> dict[str, Any]:
        return {"soc_from": self.soc_from, "soc_to": self.soc_to, "dc_power_w": self.dc_power_w,
                "duration_s": self.duration_s, "dc_energy_j": self.dc_energy_j,
                "stored_energy_j": self.stored_energy_j, "battery_internal_loss_j": self.internal_loss_j,
                "battery_coulombic_loss_j": self.coulombic_loss_j, "charger_efficiency": self.efficiency,
                "charger_loss_j": self.charger_loss_j, "ac_energy_j": self.ac_energy_j,
                "charger": self.charger.describe()}


def recharge(battery: RintParams, charger: ChargerParams, soc_from: float, soc_to: float) -> Recharge:
    """Recharge ``battery`` from ``soc_from`` back to ``soc_to`` through ``charger`` (module docstring)."""
    p_dc = float(min(charger.charge_power_w, battery.max_charge_power_w))
    eta = charger.efficiency_at(p_dc)
    soc_from, soc_to = float(soc_from), float(soc_to)
    if soc_to <= soc_from:
        return Recharge(soc_from, soc_to, p_dc, 0.0, 0.0, 0.0, 0.0, 0.0, eta, 0.0, charger)
    # a first guess of the duration from the stored energy; extended until the SOC is reached
    t_est = battery.stored_energy_j(soc_from, soc_to) / battery.eta_c / p_dc
    dt = max(t_est / _STEPS, 1e-6)
    n = int(1.25 * _STEPS) + 2
    # (the upper SOC limit opened: the charge is cut at soc_to here, inside the step that crosses
    # it, which qsim.battery.limits would otherwise stop at soc_max and leave no crossing to cut)
    from dataclasses import replace

    open_top = replace(battery, soc_max=np.inf)
    for _ in range(60):
        dt_s = np.full(n, dt)
        b = rint(open_top, np.full(n, -p_dc), dt_s, soc_from)
        reached = np.flatnonzero(b.soc >= soc_to)
        if reached.size:
            break
        n *= 2
    else:  # pragma: no cover - a positive charge power always raises the SOC
        raise OptionError("the recharge does not reach the start SOC", fix="check the battery table")
    k = int(reached[0])
    soc_prev = float(b.soc[k - 1]) if k > 0 else soc_from
    f = (soc_to - soc_prev) / (float(b.soc[k]) - soc_prev)

    def upto(x: F64) -> float:  # Σ x·Δt over the whole steps before k, plus the fraction f of step k
        x = np.asarray(x, dtype=float)
        return float(np.sum(x[:k] * dt) + f * x[k] * dt)

    dc = p_dc * (k + f) * dt
    return Recharge(soc_from=soc_from, soc_to=soc_to, dc_power_w=p_dc, duration_s=(k + f) * dt, dc_energy_j=dc,
                    stored_energy_j=-upto(b.stored_power_w), internal_loss_j=upto(b.internal_loss_w),
                    coulombic_loss_j=upto(b.coulombic_loss_w), efficiency=eta, ac_energy_j=dc / eta,
                    charger=charger)
