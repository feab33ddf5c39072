"""Auxiliary subsystems: HVAC, lighting, electric power steering and other constant loads.

Each subsystem is a pure function of the operating points (time on the last axis, leading axes
free) returning its **electric** power per interval, W; each is its own line of the energy audit
(``hvac``, ``lighting``, ``steering``, ``other_loads``). The chain draws their sum from the bus of
an electric vehicle, or — conventional vehicle — from the engine through the alternator
(``P_shaft = P_el/η_alt``; while a start–stop engine is off the loads are not supplied, as for the
``accessories`` line: a low-voltage battery is not modelled).

Inputs taken from the cycle (per-interval means of its extra columns, see
:class:`qsim.core.cycle.Intervals`): ``ambient_temp_c`` (else the vehicle's ``hvac.ambient_temp_c``)
and ``curvature_1pm`` (path curvature, positive in left turns; absent = straight road).

**HVAC** — a steady-state cabin heat balance (warm-up transients are not modelled)::

    Q = (UA + ṁ_v·c_p)·(T_set − T_amb) − Q_solar − Q_occ       (Q > 0: heating, Q < 0: cooling)

``UA`` is the cabin's conductance to ambient (body, glazing), ``ṁ_v`` the fresh-air mass flow
(ventilation, infiltration), ``c_p = 1006 J/(kg K)``, ``Q_solar`` the solar gain through the glazing
and ``Q_occ`` the occupants' heat. Inside a dead band ``|Q| ≤ (UA + ṁ_v·c_p)·ΔT_db`` the system is
off. Heating: resistive heater ``P = Q/η_h``, or heat pump ``P = Q/COP(T_amb)`` with
``COP = max(1, COP₀ + k·T_amb)`` (T in °C) and the resistive heater below ``T_hp,min``. Cooling:
``P = |Q|/COP_c``. A combustion engine's coolant heats for free (``heating = "waste_heat"``:
only the blower runs; cold-start warm-up not modelled). The blower adds ``P_blower`` whenever the system heats or cools. Thermal output
is capped at ``Q_h,max`` / ``Q_c,max`` (the cabin then drifts from the set-point; not modelled).

Default values (a compact car; assumptions of typical magnitude): ``UA = 100 W/K`` and
``ṁ_v = 0.03 kg/s`` (≈ 90 m³/h of fresh air with partial recirculation) give ≈ 2.7 kW of heat at
0 °C for a 21 °C cabin and ≈ 1.8 kW of cooling at 35 °C before solar gain — the order of the
heater and A/C loads measured on electric cars (Farrington & Rugh 2000, NREL/CP-540-28960; Kambly &
Bradley 2014, J. Power Sources 259, 117–124, whose cabin model has the same terms: conduction,
ventilation, solar and metabolic loads). ``Q_solar`` is 0 by default (night, overcast); full sun on
a parked car gives several hundred W to ~1 kW. An occupant gives ≈ 100–120 W (ASHRAE Handbook —
Fundamentals, seated person); 0 by default so that the load is zero at the set-point. Heat pump
``COP₀ = 2.5`` at 0 °C falling 0.05 per K, A/C ``COP_c = 2.5``, blower 150 W, PTC heater
``η_h = 0.95``: typical published figures for automotive systems (assumptions).

**Lighting** — lamp powers from the vehicle file (defaults: ECE R37 bulb categories: low beam
2 × H7 55 W, tail/position and plate 4 × W5W, brake 2 × P21W + a 5 W third lamp, one side's
indicators P21W + P21W + W5W):

* low beam + tail lights: on all the time when ``headlights_on``;
* brake lamps: while braking (the wheels demand a braking torque — regeneration or friction —
  which in a backward model is the driver on the brake pedal; regeneration-only deceleration
  lights them too, as UN R13-H requires above 1.3 m/s²) and, if ``brake_at_standstill``, while
  held at rest;
* turn signals: mean power ``P_ind·duty`` (flashing at 90 ± 30 per min with about 50 % on time,
  UN R6/R48) during each turn and ``lead_s`` before it. A *turn* is a run of intervals with
  ``|κ| ≥ κ_turn`` of one sign whose heading change ``|Σ κ·v̄·Δt|`` reaches ``ψ_min`` (so a
  long highway bend of large radius or a jittery lane is not a turn); see :func:`turn_signals`.

**Electric power steering** — the assist motor's power follows steering activity::

    δ_sw = i_s·L·κ                 (steering-wheel angle, Ackermann: road-wheel angle L·κ)
    M(v) = M_park · v_h² / (v_h² + v²)
    P    = P_standby + M(v)·|dδ_sw/dt| / η_eps

``M_park`` is the rack load referred to the steering wheel at parking speed (dominated by tyre scrub
torque); it falls with speed (``v_h``: speed of half the parking load) as the tyres roll — which is
why steering costs most at low speed. ``dκ/dt`` is taken by central differences of the per-interval
curvature over the interval mid-times. Defaults (assumptions of typical magnitude for a column or
rack EPS of a compact car): ``L = 2.7 m``, ``i_s = 15``, ``M_park = 50 N·m`` (≈ 6 kN at the rack
with 8 mm of rack travel per steering-wheel radian), ``v_h = 5 m/s``, ``η_eps = 0.7``,
``P_standby = 10 W``. A fast parking manoeuvre (6 rad/s at the wheel) then draws ≈ 440 W, in
the range of the 30–60 A at 12 V an EPS takes when parking.

**Other loads** — a constant electric power (infotainment, control units, pumps), ``power_w``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.shapes import shape_of

F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]

CP_AIR_JPKGK = 1006.0  # specific heat of air at constant pressure, J/(kg K)
LINES = ("hvac", "lighting", "steering", "other_loads")


# ------------------------------------------------------------------------------------ parameters


@dataclass(frozen=True)
class HvacParams:
    heating: str = "resistive"  # "resistive" | "heat_pump" | "waste_heat" (engine coolant: free) | "none"
    cooling: bool = True
    set_point_c: float = 21.0
    ambient_temp_c: float = 20.0  # used where the cycle has no ambient_temp_c column
    ua_w_per_k: float | F64 = 100.0
    ventilation_kgps: float | F64 = 0.03
    solar_gain_w: float | F64 = 0.0
    occupant_heat_w: float | F64 = 0.0
    deadband_k: float = 0.0
    heater_efficiency: float = 0.95
    heat_pump_cop_at_0c: float | F64 = 2.5
    heat_pump_cop_per_k: float = 0.05
    heat_pump_min_ambient_c: float = -10.0
    cooling_cop: float | F64 = 2.5
    blower_w: float | F64 = 150.0
    max_heating_w: float = np.inf
    max_cooling_w: float = np.inf


@dataclass(frozen=True)
class LightingParams:
    headlights_on: bool = True
    low_beam_w: float | F64 = 110.0
    tail_w: float | F64 = 20.0
    brake_w: float | F64 = 47.0
    turn_signal_w: float | F64 = 47.0
    turn_signal_duty: float = 0.5
    brake_at_standstill: bool = True
    turn_curvature_1pm: float = 1.0 / 30.0
    turn_min_angle_rad: float = np.pi / 6.0
    turn_lead_s: float = 3.0


@dataclass(frozen=True)
class SteeringParams:
    wheelbase_m: float = 2.7
    steering_ratio: float = 15.0
    park_torque_nm: float | F64 = 50.0
    half_speed_mps: float = 5.0
    efficiency: float = 0.7
    standby_w: float | F64 = 10.0


@dataclass(frozen=True)
class AuxParams:
    hvac: HvacParams | None = None
    lighting: LightingParams | None = None
    steering: SteeringParams | None = None
    other_power_w: float | F64 | None = None  # None: no other_loads line


# ------------------------------------------------------------------------------------ flows


@dataclass(frozen=True)
class HvacFlow:
    thermal_load_w: F64  # Q: heat the cabin needs (> 0) or must shed (< 0); 0 inside the dead band
    heating_w: F64  # electric power of the heater / heat pump
    cooling_w: F64  # electric power of the A/C compressor
    blower_w: F64
    power_w: F64  # total electric power


@dataclass(frozen=True)
class AuxFlow:
    """Electric power of each configured subsystem per interval (``None``: not configured)."""

    hvac_w: F64 | None
    lighting_w: F64 | None
    steering_w: F64 | None
    other_loads_w: F64 | None
    ambient_temp_c: F64
    turn_signal: Mask  # turn signal flashing in this interval

    @property
    def total_w(self) -> F64:
        return sum((x for x in (self.hvac_w, self.lighting_w, self.steering_w, self.other_loads_w)
                    if x is not None), np.zeros(shape_of(self.ambient_temp_c)))


# ------------------------------------------------------------------------------------ HVAC


def heat_pump_cop(p: HvacParams, ambient_temp_c: F64) -> F64:
    """Heating COP: ``max(1, COP₀ + k·T_amb)``; the resistive heater (``η_h``) below ``T_hp,min``."""
    cop = np.maximum(1.0, p.heat_pump_cop_at_0c + p.heat_pump_cop_per_k * ambient_temp_c)
    return np.where(ambient_temp_c < p.heat_pump_min_ambient_c, p.heater_efficiency, cop)


def cabin_heat_load_w(p: HvacParams, ambient_temp_c: F64) -> F64:
    """Steady-state heat the cabin needs, ``Q = (UA + ṁ·c_p)(T_set − T_amb) − Q_solar − Q_occ``,
    set to 0 inside the dead band (module docstring)."""
    g = p.ua_w_per_k + p.ventilation_kgps * CP_AIR_JPKGK
    q = g * (p.set_point_c - np.asarray(ambient_temp_c, dtype=float)) - p.solar_gain_w - p.occupant_heat_w
    return np.where(np.abs(q) > g * p.deadband_k, q, 0.0)


def hvac(p: HvacParams, ambient_temp_c: F64) -> HvacFlow:
    """Electric power of heating, cooling and blower at the given ambient temperatures."""
    t_amb = np.asarray(ambient_temp_c, dtype=float)
    q = cabin_heat_load_w(p, t_amb)
    if p.heating == "none":
        q = np.minimum(q, 0.0)
    if not p.cooling:
        q = np.maximum(q, 0.0)
    q_heat = np.minimum(np.maximum(q, 0.0), p.max_heating_w)
    q_cool = np.minimum(np.maximum(-q, 0.0), p.max_cooling_w)
    if p.heating == "heat_pump":
        heating = q_heat / heat_pump_cop(p, t_amb)
    elif p.heating == "waste_heat":
        heating = np.zeros(shape_of(q_heat))
    else:
        heating = q_heat / p.heater_efficiency
    cooling = q_cool / p.cooling_cop
    blower = np.where((q_heat > 0.0) | (q_cool > 0.0), p.blower_w, 0.0)
    return HvacFlow(thermal_load_w=q_heat - q_cool, heating_w=heating, cooling_w=cooling, blower_w=blower,
                    power_w=heating + cooling + blower)


# ------------------------------------------------------------------------------------ lighting


def _rows(x: F64, shape: tuple[int, ...]) -> F64:
    return np.ascontiguousarray(np.broadcast_to(x, shape)).reshape(-1, shape[-1]) if shape else np.zeros((1, 0))


def turn_signals(curvature_1pm: F64, speed_mps: F64, dt_s: F64, p: LightingParams) -> tuple[Mask, NDArray[np.int64]]:
    """Where the turn signal flashes, and the number of turns (per leading index).

    A turn is a run of consecutive intervals with ``κ ≥ κ_turn`` (left) or ``κ ≤ −κ_turn``
    (right) whose heading change ``Σ |κ|·v̄·Δt`` is at least ``ψ_min``; the signal is on during
    the turn and during the ``lead_s`` seconds before it starts. Vectorised over leading axes (runs
    are labelled with a cumulative sum, summed with ``bincount``).
    """
    shape = np.broadcast_shapes(shape_of(curvature_1pm), shape_of(speed_mps), shape_of(dt_s))
    if not shape or shape[-1] == 0:
        return np.zeros(shape, dtype=bool), np.zeros(shape[:-1], dtype=np.int64)
    k, v, dt = (_rows(np.asarray(a, dtype=float), shape) for a in (curvature_1pm, speed_mps, dt_s))
    r, n = k.shape
    dpsi = np.abs(k) * v * dt
    t_end = np.cumsum(dt, axis=1)
    t_start = t_end - dt
    on = np.zeros((r, n), dtype=bool)
    count = np.zeros(r, dtype=np.int64)
    span = float(t_end.max(initial=0.0)) + p.turn_lead_s + 1.0  # separates rows on one time axis
    row_offset = np.arange(r)[:, None] * span
    for side in (1.0, -1.0):
        m = side * k >= p.turn_curvature_1pm
        if not m.any():
            continue
        first = m & ~np.concatenate((np.zeros((r, 1), dtype=bool), m[:, :-1]), axis=1)
        run = np.cumsum(first, axis=1) + (np.arange(r) * (n + 1))[:, None]  # globally unique run ids
        angle = np.bincount(run[m], weights=dpsi[m], minlength=r * (n + 1))
        keep = angle >= p.turn_min_angle_rad
        turning = m & keep[run]
        starts = first & keep[run]
        count += starts.sum(axis=1)
        # lead-in: intervals that end within lead_s before a kept turn starts (same row)
        s_key = np.sort((t_start + row_offset)[starts])
        e_key = (t_end + row_offset).reshape(-1)
        j = np.searchsorted(s_key, e_key - 1e-9, side="left")
        nxt = np.where(j < s_key.size, s_key[np.minimum(j, s_key.size - 1)], np.inf)
        lead = (nxt - e_key <= p.turn_lead_s + 1e-9).reshape(r, n)
        on |= turning | lead
    return on.reshape(shape), count.reshape(shape[:-1])


def lighting(p: LightingParams, braking: Mask, speed_mps: F64, turn_signal: Mask) -> F64:
    """Lamp power per interval: ``P_low + P_tail`` (if on) + ``P_brake``·braking + ``P_ind·duty``·signal."""
    at_rest = np.asarray(speed_mps) <= 0.0
    brake_on = np.asarray(braking) | (at_rest & p.brake_at_standstill)
    base = (p.low_beam_w + p.tail_w) if p.headlights_on else 0.0
    return (base + np.where(brake_on, p.brake_w, 0.0)
            + np.where(turn_signal, p.turn_signal_w * p.turn_signal_duty, 0.0))


# ------------------------------------------------------------------------------------ steering


def _rate(x: F64, time_s: F64) -> F64:
    """d x/d t along the last axis by central differences (one-sided at the ends; 0 for one point)."""
    x = np.asarray(x, dtype=float)
    t = np.broadcast_to(np.asarray(time_s, dtype=float), np.broadcast_shapes(x.shape, shape_of(time_s)))
    x = np.broadcast_to(x, t.shape)
    if t.shape[-1] < 2:
        return np.zeros(t.shape)
    xp = np.concatenate((x[..., 1:], x[..., -1:]), axis=-1)
    xm = np.concatenate((x[..., :1], x[..., :-1]), axis=-1)
    tp = np.concatenate((t[..., 1:], t[..., -1:]), axis=-1)
    tm = np.concatenate((t[..., :1], t[..., :-1]), axis=-1)
    dt = tp - tm
    rate: F64 = np.where(dt > 0, (xp - xm) / np.where(dt > 0, dt, 1.0), 0.0)
    return rate


def steering(p: SteeringParams, curvature_1pm: F64, speed_mps: F64, mid_time_s: F64) -> F64:
    """EPS electric power ``P_standby + M(v)·|dδ_sw/dt|/η`` (module docstring)."""
    delta_rate = p.steering_ratio * p.wheelbase_m * _rate(curvature_1pm, mid_time_s)
    v = np.asarray(speed_mps, dtype=float)
    vh2 = p.half_speed_mps ** 2
    load = p.park_torque_nm * vh2 / (vh2 + v * v)
    power_w: F64 = p.standby_w + load * np.abs(delta_rate) / p.efficiency
    return power_w


# ------------------------------------------------------------------------------------ together


def evaluate(p: AuxParams | None, iv: Any, braking: Mask) -> AuxFlow | None:
    """Every configured subsystem's electric power over the intervals ``iv`` (``None`` without any).

    ``braking``: where the wheels demand a braking torque (brake lamps).
    """
    if p is None:
        return None
    shape = np.broadcast_shapes(shape_of(iv.speed_mps), shape_of(braking))
    extra = getattr(iv, "extra", {}) or {}
    default_t = p.hvac.ambient_temp_c if p.hvac is not None else 20.0
    t_amb = np.broadcast_to(np.asarray(extra.get("ambient_temp_c", default_t), dtype=float), shape_of(iv.speed_mps))
    kappa = np.asarray(extra.get("curvature_1pm", 0.0), dtype=float)
    kappa = np.broadcast_to(kappa, np.broadcast_shapes(kappa.shape, shape_of(iv.speed_mps)))
    hv = hvac(p.hvac, t_amb).power_w if p.hvac is not None else None
    signal = np.zeros(shape_of(kappa), dtype=bool)
    li = None
    if p.lighting is not None:
        signal, _ = turn_signals(kappa, iv.speed_mps, iv.dt_s, p.lighting)
        li = np.broadcast_to(lighting(p.lighting, braking, iv.speed_mps, signal), shape)
    st = None
    if p.steering is not None:
        st = steering(p.steering, kappa, iv.speed_mps, iv.time_s - 0.5 * iv.dt_s)
    other = None
    if p.other_power_w is not None:
        other = np.broadcast_to(np.asarray(p.other_power_w, dtype=float), shape_of(iv.speed_mps))
    return AuxFlow(hvac_w=hv, lighting_w=li, steering_w=st, other_loads_w=other, ambient_temp_c=t_amb,
                   turn_signal=signal)


def bus_power(flow: AuxFlow | None) -> F64 | float:
    """Total electric power of the auxiliaries (0.0 without any)."""
    return 0.0 if flow is None else flow.total_w


def switched(flow: AuxFlow | None, on: Mask) -> AuxFlow | None:
    """The loads only where ``on`` (an engine-fed power net while the engine runs)."""
    if flow is None:
        return None

    def only_on(load_w: F64 | None) -> F64 | None:
        return None if load_w is None else np.where(on, load_w, 0.0)

    return replace(flow, hvac_w=only_on(flow.hvac_w), lighting_w=only_on(flow.lighting_w),
                   steering_w=only_on(flow.steering_w), other_loads_w=only_on(flow.other_loads_w))


def audit_lines(flow: AuxFlow | None) -> dict[str, F64]:
    """The audit lines of the configured subsystems: ``hvac``, ``lighting``, ``steering``, ``other_loads``."""
    if flow is None:
        return {}
    values = (flow.hvac_w, flow.lighting_w, flow.steering_w, flow.other_loads_w)
    return {name: v for name, v in zip(LINES, values) if v is not None}


def from_spec(spec: Any) -> AuxParams | None:
    """Stage parameters from the vehicle file's ``[auxiliaries]`` section (:class:`qsim.io.schema.Auxiliaries`)."""
    if spec is None:
        return None
    hv = None
    if spec.hvac is not None:
        d = spec.hvac.model_dump()
        d["max_heating_w"] = d["max_heating_w"] or np.inf
        d["max_cooling_w"] = d["max_cooling_w"] or np.inf
        hv = HvacParams(**d)
    li = LightingParams(**spec.lighting.model_dump()) if spec.lighting is not None else None
    st = SteeringParams(**spec.steering.model_dump()) if spec.steering is not None else None
    other = spec.other.power_w if spec.other is not None else None
    return AuxParams(hvac=hv, lighting=li, steering=st, other_power_w=other)


def engine_fed(flow: AuxFlow | None, alternator_efficiency: float) -> tuple[F64 | float, F64 | float]:
    """Shaft power the alternator takes from the engine for the loads, ``P_el/η_alt``, and its loss
    ``P_el·(1/η_alt − 1)`` (conventional vehicles)."""
    el = bus_power(flow)
    shaft = el / alternator_efficiency
    return shaft, shaft - el
