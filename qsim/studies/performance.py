"""Performance tests: acceleration times, quarter mile, top speed and gradeability.

**Tractive force envelope** ``F_max(v)``: in every gear ``g`` (a leading candidate axis, as in the
backward chain) the most the powertrain can put on the road at vehicle speed ``v``:

* electric: the machine's motoring envelope ``T_max(ω)`` (:func:`qsim.stages.motor.torque_limits`, zero
  above its maximum speed), cut back where the electric power ``T·ω + P_loss`` would exceed the
  battery's discharge limit less the constant electric loads; a series hybrid is electric at the
  wheels, with the genset's maximum electric power added to the battery's (sustained boost: the
  battery's limit is taken as available for the whole run);
* combustion: the engine's full-load torque ``T_max(ω_e)`` less the accessory torque, for
  ``ω_idle ≤ ω_e ≤ ω_max``; below, in first gear, a slipping-clutch launch with the engine held at
  the speed of its peak torque (a performance launch), transmitting that torque; with a torque
  converter (an automatic), in every gear the larger of the locked converter's torque and the open
  converter's at full load (:func:`converter_launch`: the engine settles where the converter absorbs
  its full-load torque, the turbine gets ``TR(ν)`` times it — the torque multiplication at launch;
  the lock-up schedule is not applied: the best of the two, as a driver's full-throttle run gets);

carried through gearbox and final drive to the wheel (driveline inverted as in
:mod:`qsim.studies.forward`) and capped by the adhesion limit ``μ·m_driven·g``. The best gear at each
speed is the one with the largest acceleration ``a_g = (F_g − F_res)/(m + m_rot,g)`` — ideal,
instantaneous shifts. ``F_res`` is the road load at zero acceleration (flat road, no wind, unless
a grade is given), rolling resistance included from the first instant.

**Forward integration** of ``dv/dt = a(v)`` from rest, in speed rather than time (so it needs no
step loop and vectorises over design variants): ``t(v) = ∫₀ᵛ du/a(u)``, ``x(v) = ∫₀ᵛ u du/a(u)``
by the trapezoid rule on a grid of ``dv_mps`` (default 0.01 m/s; the integrand is smooth between
gear changes, error O(Δv²)). Reported: 0–100 km/h, 0–60 mph, the quarter mile (402.336 m: time
and speed; if the vehicle is within 0.1 % of its top speed before covering it, the rest is taken at
that speed), top speed (the first speed where ``a = 0``, interpolated), the maximum grade it can
hold at a given speed (``F_max(v) = F_res(v, θ)`` solved for θ) and its top speed on a given grade.
A time is ``nan`` where the speed is never reached.

Design variants: give vehicle parameters as arrays of shape ``(N, 1)`` (e.g.
``replace(veh.road, mass_kg=np.array([[1500.], [1700.]]))``, ``motor.torque_scale``); every figure is
then an array of shape ``(N,)``. (The adhesion limit uses ``wheel.driven_mass_kg``; vary it with
the mass.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.solve import solve_increasing
from qsim.io.vehicle import Vehicle, load_vehicle
from qsim.powertrains import registry
from qsim.stages import auxiliaries as aux_stage
from qsim.stages.motor import torque_limits
from qsim.stages.roadload import road_load
from qsim.stages.wheel import wheel
from qsim.studies.forward_stages import Stages, elec_power, wheel_torque

F64 = NDArray[np.float64]
KMH = 1.0 / 3.6
MPH = 0.44704
QUARTER_MILE_M = 402.336


@dataclass(frozen=True)
class Envelope:
    speed_mps: F64  # (K,)
    force_n: F64  # (…, K) tractive force of the best gear
    accel_mps2: F64  # (…, K) on the level (or the given grade)
    gear: NDArray[np.intp]  # (…, K) best gear, 1-based


@dataclass(frozen=True)
class Performance:
    vehicle: str
    t_0_100_kmh_s: F64
    t_0_60_mph_s: F64
    quarter_mile_s: F64
    quarter_mile_speed_mps: F64
    top_speed_mps: F64
    grade_speed_mps: float
    max_grade: F64  # rise over run the vehicle can hold at grade_speed_mps
    grade: float
    speed_on_grade_mps: F64  # top speed on `grade`
    envelope: Envelope
    launch: dict[str, float] | None = None  # an automatic's converter at a full-load launch (:func:`launch`)

    def summary(self, i: int = 0) -> dict[str, Any]:
        def f(x):
            v = float(np.ravel(x)[i])
            return None if not np.isfinite(v) else v
        return {"vehicle": self.vehicle, "t_0_100_kmh_s": f(self.t_0_100_kmh_s), "t_0_60_mph_s": f(self.t_0_60_mph_s),
                "quarter_mile_s": f(self.quarter_mile_s), "quarter_mile_speed_mps": f(self.quarter_mile_speed_mps),
                "top_speed_mps": f(self.top_speed_mps), "grade_speed_mps": self.grade_speed_mps,
                "max_grade": f(self.max_grade), "grade": self.grade, "speed_on_grade_mps": f(self.speed_on_grade_mps),
                **(self.launch or {})}


def _gears(veh: Vehicle, nd: int):
    """Stage parameters with the gears on a leading axis of ``nd + 1`` dimensions."""
    shape = (veh.gear_ratios.size,) + (1,) * nd
    c = _stage_params(veh)
    eff = veh.gearbox.efficiency
    gb = replace(veh.gearbox, efficiency=np.reshape(eff, shape)) if np.ndim(eff) else veh.gearbox
    m_rot = np.reshape(np.broadcast_to(veh.road.rotating_mass_kg, veh.gear_ratios.shape), shape)
    return replace(c, gearbox=gb, gear_ratio=veh.gear_ratios.reshape(shape)), m_rot


def _stage_params(veh: Vehicle) -> Stages:
    one = SimpleNamespace(speed_mps=np.array([10.0]), dt_s=np.array([1.0]), time_s=np.array([1.0]), extra={})
    aux = aux_stage.evaluate(veh.auxiliaries, one, np.zeros(1, dtype=bool))
    el = veh.accessories.electrical_power_w + np.ravel(aux_stage.bus_power(aux))[0]
    if registry.of(veh).electric_traction:
        const = el + veh.accessories.mechanical_power_w
    else:  # engine shaft power for the loads (electric ones through the alternator)
        const = veh.accessories.mechanical_power_w + el / veh.accessories.alternator_efficiency
    return Stages(veh=veh, road=veh.road, gearbox=veh.gearbox, gear_ratio=1.0, m_eff_kg=np.nan,
                   radius_m=veh.wheel.radius_m, const_load_w=float(const))


def envelope(vehicle: Vehicle | str, speed_mps: F64, grade_rad: float | F64 = 0.0) -> Envelope:
    """Maximum tractive force and acceleration over ``speed_mps`` (module docstring)."""
    veh = load_vehicle(vehicle)
    v = np.maximum(np.asarray(speed_mps, dtype=float), 1e-9)
    c, m_rot = _gears(veh, 2)  # gears (G, 1, 1) ahead of variants (N or 1) and speeds (K)
    w_w = v / c.radius_m
    w_in = w_w * veh.final_drive_ratio * c.gear_ratio  # (G, …, K)
    if registry.of(veh).electric_traction:
        m = veh.motor
        t_max, _ = torque_limits(m, w_in)
        t_max = np.where(w_in <= m.max_speed_radps * (1 + 1e-12), np.maximum(t_max, 0.0), 0.0)
        p_avail = veh.battery.max_discharge_power_w - c.const_load_w
        if veh.genset is not None:
            p_avail = p_avail + veh.genset.line.max_power_w
        if np.isfinite(p_avail):
            t_max = solve_increasing(lambda t: elec_power(m, w_in, t), np.full(np.shape(t_max), p_avail),
                                     np.zeros(np.shape(t_max)), t_max)
        t_in = t_max
    else:
        e = veh.engine
        grid_w = np.linspace(e.idle_speed_radps, e.max_speed_radps, 400)
        w_peak = float(grid_w[np.argmax(e.max_torque(grid_w))])
        first = (np.arange(veh.gear_ratios.size) == 0).reshape((-1,) + (1,) * (np.ndim(w_in) - 1))
        w_e = np.where(first & (w_in < w_peak), w_peak, w_in)  # first-gear launch on a slipping clutch
        ok = (w_e >= e.idle_speed_radps) & (w_e <= e.max_speed_radps)
        t_in = np.where(ok, np.maximum(e.max_torque(w_e) * e.torque_scale - c.const_load_w / w_e, 0.0), 0.0)
        if veh.automatic is not None:  # a torque converter: in every gear, open (multiplying) or locked
            locked_ok = (w_in >= e.idle_speed_radps) & (w_in <= e.max_speed_radps)
            t_locked = np.where(locked_ok, np.maximum(e.max_torque(w_in) * e.torque_scale - c.const_load_w
                                                      / np.maximum(w_in, 1e-9), 0.0), 0.0)
            t_in = np.maximum(t_locked, converter_launch(veh, w_in, c.const_load_w)[0])
    t_w = wheel_torque(c, t_in, w_w)
    f = t_w / c.radius_m
    if veh.wheel.adhesion_coefficient is not None:
        f = np.minimum(f, wheel(veh.wheel, f, v).adhesion_limit_n)
    f_res = road_load(replace(veh.road, rotating_mass_kg=0.0), v, 0.0, grade_rad, 0.0).total_force_n
    a = (f - f_res) / (veh.road.mass_kg + m_rot)
    best = np.argmax(a, axis=0)
    pick = lambda x: np.take_along_axis(np.broadcast_to(x, a.shape), best[None], 0)[0]
    return Envelope(speed_mps=np.asarray(speed_mps, dtype=float), force_n=pick(f), accel_mps2=pick(a), gear=best + 1)


def _speed_cap(veh: Vehicle) -> float:
    """A speed no gear can exceed (machine or engine maximum speed in the tallest gear)."""
    w = veh.motor.max_speed_radps if registry.of(veh).electric_traction else veh.engine.max_speed_radps
    if not np.isfinite(w):
        w = 2000.0
    return float(w * np.max(veh.wheel.radius_m) / (veh.final_drive_ratio * veh.gear_ratios.min()))


def _top_speed(v: F64, a: F64) -> F64:
    """First speed where the acceleration reaches 0 (linear interpolation); ``v[-1]`` if never."""
    neg = a <= 0.0
    k = np.where(neg.any(axis=-1), np.argmax(neg, axis=-1), v.size - 1)
    k0 = np.maximum(k - 1, 0)
    a0 = np.take_along_axis(a, k0[..., None], -1)[..., 0]
    a1 = np.take_along_axis(a, k[..., None], -1)[..., 0]
    frac = np.where((a0 > 0) & (a0 != a1), a0 / np.where(a0 != a1, a0 - a1, 1.0), 0.0)
    top = v[k0] + frac * (v[k] - v[k0])
    return np.where(neg[..., 0], 0.0, np.where(neg.any(axis=-1), top, v[-1]))


def _cross(x: F64, y: F64, level: float) -> F64:
    """``y`` where the increasing ``x`` first reaches ``level`` (nan if never), along the last axis."""
    above = x >= level
    k = np.argmax(above, axis=-1)
    k0 = np.maximum(k - 1, 0)
    x0, x1 = (np.take_along_axis(x, j[..., None], -1)[..., 0] for j in (k0, k))
    y0, y1 = (np.take_along_axis(y, j[..., None], -1)[..., 0] for j in (k0, k))
    frac = np.where(x1 > x0, (level - x0) / np.where(x1 > x0, x1 - x0, 1.0), 0.0)
    return np.where(above.any(axis=-1), y0 + frac * (y1 - y0), np.nan)


def converter_launch(veh: Vehicle, turbine_speed_radps: F64, const_load_w: float) -> tuple[F64, F64, F64]:
    """(turbine torque, pump torque, pump speed) of an open torque converter at full load for the
    turbine's speed: the pump speed where the converter absorbs what the engine gives,
    ``C(ω_t/ω_p)·ω_p²/k² = T_max(ω_p) − P_const/ω_p`` (an increasing difference: solved by
    :func:`qsim.core.solve.solve_increasing`), the turbine torque ``TR(ν)·T_p``; zero where the
    converter cannot take the engine's torque at any pump speed above the turbine's."""
    from qsim.stages.converter import NU_END

    e, a = veh.engine, veh.automatic
    assert e is not None and a is not None
    c, k2 = a.curves, np.asarray(a.k_scale, dtype=float) ** 2
    w_t = np.asarray(turbine_speed_radps, dtype=float)

    def avail(w: F64) -> F64:
        return np.maximum(e.max_torque(w) * e.torque_scale - const_load_w / w, 0.0)

    def excess(w: F64) -> F64:  # absorbed − available: increasing in the pump speed
        return np.interp(w_t / w, c.nu, c.capacity) / k2 * w * w - avail(w)

    lo = np.broadcast_to(np.maximum(w_t / NU_END, e.idle_speed_radps), np.shape(w_t))
    hi = np.full(np.shape(lo), float(e.max_speed_radps))
    w_p = solve_increasing(excess, np.zeros(np.shape(lo)), lo, np.maximum(hi, lo))
    t_p = np.interp(w_t / w_p, c.nu, c.capacity) / k2 * w_p * w_p
    ok = (lo < hi) & (excess(lo) <= 0.0)  # (else: the converter would absorb more than the engine gives)
    t_p = np.where(ok, np.minimum(t_p, avail(w_p)), 0.0)
    return np.interp(w_t / w_p, c.nu, c.torque_ratio) * t_p, t_p, w_p


def launch(vehicle: Vehicle | str) -> dict[str, float] | None:
    """An automatic's full-load launch from rest in first gear through the open converter: the stall
    speed, the engine (pump) torque, the turbine torque and their ratio (the converter's torque
    multiplication); ``None`` without a converter."""
    veh = load_vehicle(vehicle)
    if veh.automatic is None:
        return None
    const = _stage_params(veh).const_load_w
    t_t, t_p, w_p = (float(np.ravel(x)[0]) for x in converter_launch(veh, np.zeros(1), const))
    return {"stall_speed_radps": w_p, "launch_engine_torque_nm": t_p, "launch_turbine_torque_nm": t_t,
            "launch_torque_multiplication": t_t / t_p if t_p > 0 else float("nan")}


def performance(vehicle: Vehicle | str, *, grade_speed_mps: float = 30 * KMH, grade: float = 0.06,
                dv_mps: float = 0.01) -> Performance:
    """Acceleration, top speed and gradeability of ``vehicle`` (module docstring)."""
    veh = load_vehicle(vehicle)
    cap = _speed_cap(veh) * 1.02
    v = np.arange(0.0, cap + dv_mps, dv_mps)
    env = envelope(veh, v)
    a = env.accel_mps2
    top = _top_speed(v, a)
    # integrate up to the top speed only: t(v) and x(v) from the trapezoid rule on 1/a
    below = v < top[..., None] if np.ndim(top) else v < top
    inv = np.where(below & (a > 0), 1.0 / np.where(a > 0, a, 1.0), np.inf)
    seg = 0.5 * (inv[..., 1:] + inv[..., :-1]) * np.diff(v)
    t = np.concatenate((np.zeros(np.shape(a)[:-1] + (1,)), np.cumsum(seg, axis=-1)), axis=-1)
    segx = 0.5 * (inv[..., 1:] * v[1:] + inv[..., :-1] * v[:-1]) * np.diff(v)
    x = np.concatenate((np.zeros(np.shape(a)[:-1] + (1,)), np.cumsum(segx, axis=-1)), axis=-1)
    vv = np.broadcast_to(v, np.shape(t))
    t100 = _cross(vv, t, 100 * KMH)
    t60 = _cross(vv, t, 60 * MPH)
    xf = np.where(np.isfinite(x), x, -np.inf)
    tq = _cross(xf, t, QUARTER_MILE_M)
    vq = _cross(xf, vv, QUARTER_MILE_M)
    # not covered before (nearly) top speed: the remaining distance at the speed reached
    near = np.isfinite(t) & np.isfinite(x)
    k_last = np.maximum(np.sum(near, axis=-1) - 1, 0)
    t_end, x_end, v_end = (np.take_along_axis(np.broadcast_to(z, np.shape(t)), k_last[..., None], -1)[..., 0]
                           for z in (t, x, vv))
    short = np.isnan(tq) & (v_end > 0)
    tq = np.where(short, t_end + (QUARTER_MILE_M - x_end) / np.where(v_end > 0, v_end, 1.0), tq)
    vq = np.where(short, v_end, vq)
    # gradeability at a speed: F_max(v) = F_res(v, θ)
    e1 = envelope(veh, np.array([grade_speed_mps]))
    f_max = e1.force_n[..., 0]
    road0 = replace(veh.road, rotating_mass_kg=0.0)
    theta = solve_increasing(lambda th: road_load(road0, np.full(np.shape(th), max(grade_speed_mps, 1e-9)), 0.0, th,
                                                  0.0).total_force_n,
                             f_max, np.zeros(np.shape(f_max)), np.full(np.shape(f_max), np.pi / 4))
    eg = envelope(veh, v, np.arctan(grade))
    return Performance(vehicle=veh.name, t_0_100_kmh_s=t100, t_0_60_mph_s=t60, quarter_mile_s=tq,
                       quarter_mile_speed_mps=vq, top_speed_mps=top, grade_speed_mps=grade_speed_mps,
                       max_grade=np.tan(theta), grade=grade, speed_on_grade_mps=_top_speed(v, eg.accel_mps2),
                       envelope=env, launch=launch(veh) if np.ndim(veh.road.mass_kg) == 0 else None)
