"""Conventional car's low-voltage power net: engine-driven alternator, LV battery (Rint), electric loads.

**Loads.** With a ``[power_net]`` section every electric load of a conventional car sits on the LV
bus: the accessories' ``electrical_power_w``, the auxiliary subsystems (:mod:`qsim.stages.auxiliaries`) and
the lumped ``loads_w``. They stay on while the engine is stopped (start–stop): the battery feeds
them. ``P_L = P_acc,el + P_aux + P_lumped``.

**Alternator.** Driven by the engine through a pulley, ``ω_a = r_p·ω_e``. Its efficiency map
``η(ω_a, P_el)`` (speed × electric output) gives the loss ``P_loss = P_el·(1/η − 1)``; at zero output
the alternator is de-excited and its loss is taken as zero (its fan and bearing drag belong to the
engine's friction, as in engine maps measured with the alternator fitted). Between zero and the
map's first power point the loss is interpolated linearly. The output is limited by the envelope
``P_el ≤ P_max(ω_a)`` (zero below the cut-in speed). The engine carries the shaft power
``P_shaft = P_el + P_loss``; ``alternator`` is its own audit line (the loss).

**LV battery** (12 V or 42 V, Rint): ``V_oc(SOC)`` linear between ``ocv_empty_v`` and ``ocv_full_v``,
constant ``R``; for a terminal power ``P`` (discharge positive) ``I = 2P/(V_oc + √(V_oc² − 4RP))``,
released chemical power ``V_oc·I``, loss ``I²R``, ``SOC ← SOC − I·Δt/Q``. A demand beyond
``V_oc²/(4R)`` is cut there and the rest is unserved. Audit lines ``lv_battery_internal`` (I²R) and
``lv_battery_charge`` (``−V_oc·I``: the stored energy's increase, negative when the battery is
drawn down), so that ``P_fuel = … + P_shaft`` and ``P_el + P_term = P_L`` close the balance.

**Set-point of the alternator** (``mode``), per interval, engine running:

* ``regulated`` (voltage-regulated): the alternator follows the load, ``P_el = P_L``, plus the
  recharge of what the battery gave while the engine was stopped or the alternator was at its limit
  (back to ``soc_init``, at most ``max_charge_power_w``);
* ``braking_charge`` (a simple energy-management rule): while the car brakes with the engine at
  its drag limit (clutch closed, fuel cut off) and the friction brakes on the driven axle take the
  rest, the alternator takes, on top of the load, what those brakes would otherwise burn (as far as
  the map's limit, the charge acceptance and ``soc_max`` allow): ``P_shaft ≤ P_shaft,L + k·P_free``
  with ``P_free = (T_drive − s·T_wheel)·ω_wheel`` the driven-axle braking (share ``s =
  brakes.regen_share``) beyond the engine's limit and ``k`` the driveline's wheel-to-crank power
  ratio in that interval, so the extra torque is braking the engine absorbs in fuel cut-off and
  costs no fuel. Otherwise, above ``soc_min``, the alternator is off and
  the battery feeds the loads; at ``soc_min`` the alternator follows the load again.

With the engine stopped the alternator gives nothing. The set-point depends on the engine speed
and on the braking, which depend on the gear, which the fuel cost (alternator load included)
chooses; :func:`qsim.powertrains.conventional.with_power_net` resolves this with two passes of the
chain: the first with the alternator following the load gives engine speeds and the braking power, the set-points are
chosen from them (:func:`set_points`, sequential in SOC) and the second pass carries them (each
clipped to the output limit at the speed of the gear the second pass chooses). The LV battery then
takes ``P_term = P_L − P_el`` of the second pass, so the balance closes exactly.

**Fuel effect** (:func:`qsim.studies.power_net.fuel_effect`): the fuel with each mode, and with the electric loads off; a
mode's net LV battery energy is valued at the cycle's mean fuel cost of alternator electricity (the
regulated run's extra fuel over the no-load run, per J of alternator output) to compare modes at
equal LV state of charge.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from qsim.battery.current import rint_current_a
from qsim.core.errors import MapError, QsimError, VehicleError
from qsim.core.maps import Curve, Map2D, check_increasing, grid_from_long, read_table
from qsim.core.solve import solve_increasing
from qsim.io.resources import resolve

if TYPE_CHECKING:  # (the type name only)
    from qsim.io.schema import PowerNet

F64 = NDArray[np.float64]
MODES = ("regulated", "braking_charge")
LINES = ("lv_loads", "lv_battery_internal", "lv_battery_charge")


@dataclass(frozen=True)
class AlternatorParams:
    loss: Map2D  # (alternator speed radps, electric output W) → loss W; zero row at 0 W
    max_power: Curve  # alternator speed radps → highest electric output W
    pulley_ratio: float = 2.5


@dataclass(frozen=True)
class LvBatteryParams:
    nominal_voltage_v: float = 12.0
    capacity_ah: float = 70.0
    resistance_ohm: float = 0.008
    ocv_empty_v: float = 11.8
    ocv_full_v: float = 12.7
    soc_init: float = 0.8
    soc_min: float = 0.6
    soc_max: float = 0.9
    max_charge_power_w: float = 700.0

    def ocv_v(self, soc: F64) -> F64:
        return self.ocv_empty_v + (self.ocv_full_v - self.ocv_empty_v) * soc


@dataclass(frozen=True)
class PowerNetParams:
    mode: str
    loads_w: float
    alternator: AlternatorParams
    battery: LvBatteryParams


@dataclass(frozen=True)
class LvBatteryFlow:
    terminal_power_w: F64  # delivered to the bus (discharge positive)
    chemical_power_w: F64  # released from storage, V_oc·I
    internal_loss_w: F64  # I²R
    unserved_w: F64  # demand beyond the battery's maximum power
    soc: F64  # at the end of each interval
    soc_start: float | F64


@dataclass(frozen=True)
class PowerNetFlow:
    mode: str
    loads_w: F64  # every electric load on the LV bus
    lumped_loads_w: F64  # the [power_net] loads_w
    set_point_w: F64  # the alternator output asked for
    alternator_electric_w: F64
    alternator_loss_w: F64
    alternator_shaft_w: F64  # mechanical load on the engine
    battery: LvBatteryFlow


# --------------------------------------------------------------------------------------------
# Building from the vehicle file


def from_spec(spec: PowerNet | None, base_dir: Path) -> PowerNetParams | None:
    """Stage parameters from a ``schema.PowerNet`` (maps read from files or the bundled ones)."""
    if spec is None:
        return None
    a, b = spec.alternator, spec.battery
    try:
        eff_path = resolve(a.efficiency_map, "maps", base_dir=base_dir)
        env_path = resolve(a.output_limit, "maps", base_dir=base_dir)
        t = read_table(eff_path, ("speed_radps", "electric_power_w", "efficiency"))
        w, p, eff = grid_from_long(t["speed_radps"], t["electric_power_w"], t["efficiency"],
                                   ("speed_radps", "electric_power_w", "efficiency"), str(eff_path))
        if p[0] <= 0 or np.any(eff <= 0) or np.any(eff > 1):
            raise MapError("efficiencies must lie in (0, 1] at electric outputs > 0", file=str(eff_path),
                           fix="give the map from the first positive output on (the zero row is implied)")
        e = read_table(env_path, ("speed_radps", "max_power_w"))
        check_increasing(e["speed_radps"], "speed_radps", str(env_path))
    except QsimError as exc:
        raise VehicleError(f"power_net.alternator: {exc.what}", file=exc.file, fix=exc.fix) from None
    s = a.power_scale
    loss = np.concatenate((np.zeros((w.size, 1)), p * (1.0 / eff - 1.0)), axis=1) * s
    alt = AlternatorParams(
        loss=Map2D(x=w, y=np.concatenate(([0.0], p)) * s, z=loss, x_name="speed_radps",
                   y_name="electric_power_w", z_name="loss_w", source=str(eff_path), policy="clip"),
        max_power=Curve(x=e["speed_radps"], y=e["max_power_w"] * s, y_name="max_power_w", source=str(env_path)),
        pulley_ratio=a.pulley_ratio)
    k = b.nominal_voltage_v / 12.0  # a 42 V net has a 36 V battery: three 12 V blocks
    lv = LvBatteryParams(nominal_voltage_v=float(b.nominal_voltage_v), capacity_ah=b.capacity_ah,
                         resistance_ohm=b.resistance_ohm if b.resistance_ohm is not None else 0.008 * k,
                         ocv_empty_v=b.ocv_empty_v if b.ocv_empty_v is not None else 11.8 * k,
                         ocv_full_v=b.ocv_full_v if b.ocv_full_v is not None else 12.7 * k,
                         soc_init=b.soc_init, soc_min=b.soc_min, soc_max=b.soc_max,
                         max_charge_power_w=b.max_charge_power_w)
    if not lv.ocv_empty_v < lv.ocv_full_v:
        raise VehicleError("power_net.battery: ocv_empty_v must be below ocv_full_v",
                           fix="give both, or neither for the defaults of the nominal voltage")
    return PowerNetParams(mode=spec.mode, loads_w=spec.loads_w, alternator=alt, battery=lv)


# --------------------------------------------------------------------------------------------
# Alternator


def max_electric_power(alt: AlternatorParams, engine_speed_radps: F64) -> F64:
    """Highest electric output at an engine speed (zero below the cut-in speed and with the engine off)."""
    w = np.asarray(engine_speed_radps, dtype=float)
    return np.where(w > 0.0, alt.max_power(alt.pulley_ratio * w), 0.0)


def alternator_loss(alt: AlternatorParams, engine_speed_radps: F64, electric_w: F64) -> F64:
    """Loss at an engine speed and electric output (zero at zero output)."""
    p = np.maximum(np.asarray(electric_w, dtype=float), 0.0)
    return np.where(p > 0.0, alt.loss(alt.pulley_ratio * np.asarray(engine_speed_radps, dtype=float), p), 0.0)


def alternator(alt: AlternatorParams, engine_speed_radps: F64, set_point_w: F64) -> tuple[F64, F64]:
    """Electric output (the set-point within ``0 … P_max(ω)``) and loss."""
    p = np.minimum(np.maximum(set_point_w, 0.0), max_electric_power(alt, engine_speed_radps))
    return p, alternator_loss(alt, engine_speed_radps, p)


def electric_for_shaft(alt: AlternatorParams, engine_speed_radps: F64, shaft_w: F64) -> F64:
    """The electric output whose shaft power ``P_el + P_loss`` is ``shaft_w`` (within the limit)."""

    cap = max_electric_power(alt, engine_speed_radps)
    w = np.asarray(engine_speed_radps, dtype=float)
    return solve_increasing(lambda p: p + alternator_loss(alt, w, p), np.maximum(shaft_w, 0.0),
                            np.zeros(np.shape(cap)), cap)


# --------------------------------------------------------------------------------------------
# LV battery and the set-point rule (sequential in SOC: one loop over the intervals each)


def _step(b: LvBatteryParams, soc: F64, p_term: F64, dt: F64) -> tuple[F64, F64, F64, F64, F64]:
    """One interval of the Rint battery: (terminal, chemical, loss, unserved, soc after)."""
    v = b.ocv_v(soc)
    r = b.resistance_ohm
    p_max = v * v / (4.0 * r)
    p = np.minimum(p_term, p_max)
    i, _ = rint_current_a(v, r, p)
    return p, v * i, i * i * r, p_term - p, soc - i * dt / (b.capacity_ah * 3600.0)


def lv_battery(b: LvBatteryParams, terminal_power_w: F64, dt_s: F64, soc_init: float | None = None) -> LvBatteryFlow:
    """The LV battery for a terminal power demand per interval (time on the last axis)."""
    p_in = np.asarray(terminal_power_w, dtype=float)
    shape = np.broadcast_shapes(p_in.shape, np.shape(dt_s))
    p_in = np.broadcast_to(p_in, shape)
    dt = np.broadcast_to(dt_s, shape)
    out = {k: np.empty(shape) for k in ("term", "chem", "loss", "uns", "soc")}
    soc0 = b.soc_init if soc_init is None else soc_init
    soc = np.broadcast_to(np.asarray(soc0, dtype=float), shape[:-1]).copy()
    for k in range(shape[-1]):
        p, chem, loss, uns, soc = _step(b, soc, p_in[..., k], dt[..., k])
        for name, v in (("term", p), ("chem", chem), ("loss", loss), ("uns", uns), ("soc", soc)):
            out[name][..., k] = v
    return LvBatteryFlow(terminal_power_w=out["term"], chemical_power_w=out["chem"], internal_loss_w=out["loss"],
                         unserved_w=out["uns"], soc=out["soc"], soc_start=soc0)


def set_points(pn: PowerNetParams, loads_w: F64, capacity_w: F64, braking_budget_w: F64, dt_s: F64) -> F64:
    """The alternator's electric set-point per interval (module docstring).

    ``capacity_w``: the output limit at the engine speed (zero with the engine stopped);
    ``braking_budget_w``: the electric output the braking pays for, load included (0 where the car
    does not brake)."""
    b = pn.battery
    shape = np.broadcast_shapes(np.shape(loads_w), np.shape(capacity_w), np.shape(braking_budget_w), np.shape(dt_s))
    load, cap, budget, dt = (np.broadcast_to(np.asarray(x, dtype=float), shape)
                             for x in (loads_w, capacity_w, braking_budget_w, dt_s))
    q_j_per_v = b.capacity_ah * 3600.0
    target = np.empty(shape)
    soc = np.full(shape[:-1], b.soc_init)
    for k in range(shape[-1]):
        v = b.ocv_v(soc)
        L, c = load[..., k], cap[..., k]

        # charge power (terminal) that brings the SOC to `level` in this interval, capped (called in this step only)
        def room(level: float, soc: F64 = soc, v: F64 = v, k: int = k) -> F64:
            charge_w: F64 = np.clip((level - soc) * q_j_per_v * v / dt[..., k], 0.0, b.max_charge_power_w)
            return charge_w

        if pn.mode == "regulated":
            sp = L + room(b.soc_init)
        else:
            brake = budget[..., k] > 0.0
            sp = np.where(brake, np.minimum(L + room(b.soc_max), np.maximum(budget[..., k], np.minimum(L, c))),
                          np.where(soc > b.soc_min, 0.0, L + room(b.soc_min)))
        sp = np.where(c > 0.0, sp, 0.0)
        target[..., k] = sp
        *_, soc = _step(b, soc, L - np.minimum(sp, c), dt[..., k])
    return target
