"""Forward mode: the vehicle's speed along a route from a driving strategy, and tuning to a lap time.

A backward run prescribes the speed; here the driver prescribes something else and the speed
follows from the longitudinal dynamics ``(m + m_rot)·dv/dt = F_w − F_res`` with ``F_res`` the road
load at zero acceleration (aero with wind, rolling, grade; :func:`qsim.stages.roadload.road_load`) and
``F_w`` the tractive force the strategy produces through the machine and driveline. Strategies
(:class:`Strategy`, one scalar ``value`` each — an array of values runs that many variants at once):

* ``torque``: constant motor shaft torque ``value`` (N·m), within the machine's envelope;
* ``power``: constant battery terminal power ``value`` (W): the machine takes ``value`` less the
  constant electric loads (accessories; auxiliaries on a straight road, not braking) and its torque
  solves ``T·ω + P_loss(ω, T) = P`` (within the envelope; at low speed the torque limit governs);
* ``speed``: hold ``value`` (m/s): each step the force that reaches the set speed at the step's end,
  ``a = (v_set² − v²)/(2Δs)``, within the envelope; braking downhill is shared between regeneration
  and the friction brakes exactly as in the backward chain;
* ``duty``: a DC-machine controller (``motor.model = "dc"``) applying the duty ``value`` ∈ [0, 1] of
  the supply voltage to the armature: the machine's envelope at supply ``d·V`` (current limit
  included; :func:`qsim.stages.motor.torque_limits` with the reduced voltage).

Where a strategy asks for less than the machine's zero-power torque (``torque``/``power``/``duty``
while coasting, or a duty below the back-EMF) the controller is off: the machine draws no electric
power and its own losses (friction, no-load and iron loss) brake the shaft — the *coast torque*
``T_c`` solving ``T_c·ω + P_loss(ω, T_c) = 0`` (for the DC model ``−K·I₀``). Traction is capped by
the adhesion limit. Machine, driveline, road load and battery use the stage functions of the
backward chain; the driveline is inverted (motor torque → wheel torque) by Newton steps on
:func:`qsim.stages.driveline.gear_stage`, exact for constant efficiencies. A BEV's first gear is used.

**Integrator** (sequential by nature, confined to :func:`_integrate`; vectorised over variants):
distance ``s`` is the independent variable and ``e = v²`` the state, ``de/ds = 2a(s, v)``, which
is regular at a standing start (``dt/ds = 1/v`` is not). Fixed steps no longer than ``step_m``,
each inside one route section (route points are step boundaries, so grade and wind are constant
over a step), integrated with Heun's method (explicit trapezoid, 2nd order):
``e* = e₀ + 2a(v₀)Δs``, ``e₁ = e₀ + (a(v₀) + a(√e*))Δs``; the step's time is
``Δt = 2Δs/(v₀ + v₁)`` (exact for constant acceleration) and its electric power the mean of the two
stages. Where the vehicle is slow a step is cut into substeps of at most 1 s (a crawl up a climb)
and a standing start's first step is graded geometrically (``Δs·2⁻¹⁰ … Δs/2``: the speed grows like
a root of distance there). Forces are evaluated as if moving at the instant of starting (rolling
resistance and a DC machine's no-load current switch on with motion; stepping over those jumps
would cost the method its order). Tolerance, measured on the bundled ``hilly_circuit`` with the
three-wheeler: halving the 2 m default step changes lap time and lap energy by < 1e-5 (relative)
for every strategy; on a 600 m loop, where the standing start weighs more, by < 1e-4
(``tests/studies/test_route_forward.py``). A variant that cannot finish a step (``e₁ ≤ 0``: it stops on a
climb) is marked ``stalled``. The battery (the vehicle's model, vectorised over the run) is
evaluated once on the resulting power trace (per step: mean power over the step time).

:func:`tune` finds the strategy value whose mean lap time equals a target (root finding on a
monotone function: a vectorised bracketing scan, then secant steps).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.battery.rint import BatteryFlow
from qsim.core.errors import OptionError
from qsim.io.route import Route, grid, load_route
from qsim.io.vehicle import Vehicle, load_vehicle
from qsim.stages import auxiliaries as aux_stage
from qsim.studies.forward_stages import Stages, forces, stages_of

F64 = NDArray[np.float64]
KINDS = ("torque", "power", "speed", "duty")
UNITS = {"torque": "N·m", "power": "W", "speed": "m/s", "duty": "-"}


@dataclass(frozen=True)
class Strategy:
    """A driving strategy: ``kind`` and its scalar ``value`` (or an array of values: variants)."""

    kind: str
    value: float | F64

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise OptionError(f"unknown strategy {self.kind!r}", fix=f"use one of {', '.join(KINDS)}")
        v = np.asarray(self.value, dtype=float)
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise OptionError(f"strategy {self.kind}: value must be a finite number >= 0 (got {self.value!r})",
                              fix=f"give the {self.kind} in {UNITS[self.kind]}")
        if self.kind == "duty" and np.any(v > 1):
            raise OptionError(f"strategy duty: value must be in [0, 1] (got {self.value!r})",
                              fix="give the duty cycle as a fraction")


# ------------------------------------------------------------------------------------ result


@dataclass(frozen=True)
class ForwardResult:
    """A forward run of ``N`` strategy variants over ``M`` steps (leading axis: variants)."""

    vehicle: str
    route: str
    kind: str
    value: F64  # (N,)
    distance_m: F64  # (M + 1,) step boundaries
    time_s: F64  # (N, M + 1)
    speed_mps: F64  # (N, M + 1)
    step_time_s: F64  # (N, M)
    motor_torque_nm: F64  # (N, M), step means
    motor_speed_radps: F64
    motor_elec_power_w: F64
    wheel_force_n: F64
    friction_brake_w: F64
    bus_power_w: F64
    battery: BatteryFlow
    stalled: NDArray[np.bool_]  # (N,)
    stall_distance_m: F64  # (N,), nan where not stalled
    lap_start: NDArray[np.intp]  # (laps,) index of each lap's first step
    laps: int
    lap_length_m: float
    extra: dict[str, Any] = field(default_factory=dict)

    def _per_lap(self, x: F64) -> F64:
        return np.add.reduceat(x, self.lap_start, axis=-1)

    @property
    def lap_time_s(self) -> F64:
        """(N, laps); inf for a stalled variant."""
        return np.where(self.stalled[:, None], np.inf, self._per_lap(np.where(np.isfinite(self.step_time_s),
                                                                                self.step_time_s, 0.0)))

    @property
    def mean_lap_time_s(self) -> F64:
        return self.lap_time_s.mean(axis=-1)

    @property
    def lap_energy_j(self) -> F64:
        """Battery (electrochemical, ∫OCV·I dt) energy per lap, (N, laps); nan where stalled."""
        e = self.battery.chemical_power_w * np.where(np.isfinite(self.step_time_s), self.step_time_s, 0.0)
        e = self._per_lap(e)
        return np.where(self.stalled[:, None], np.nan, e)

    def summary(self, i: int = 0) -> dict[str, Any]:
        """Figures of variant ``i``: lap times and energies (Wh, Wh/km, km/kWh), speeds, SOC."""
        laps_t = self.lap_time_s[i]
        e_wh = self.lap_energy_j[i] / 3600.0
        km = self.lap_length_m / 1000.0
        total_wh = float(np.sum(e_wh))
        v = self.speed_mps[i]
        stalled = bool(self.stalled[i])
        return {
            "vehicle": self.vehicle, "route": self.route, "strategy": self.kind, "value": float(self.value[i]),
            "value_unit": UNITS[self.kind], "laps": self.laps, "lap_length_m": self.lap_length_m,
            "stalled": stalled,
            "stall_distance_m": float(self.stall_distance_m[i]) if stalled else None,
            "lap_time_s": [float(x) for x in laps_t] if not stalled else None,
            "mean_lap_time_s": float(np.mean(laps_t)) if not stalled else None,
            "energy_wh_per_lap": [float(x) for x in e_wh] if not stalled else None,
            "energy_wh": total_wh if not stalled else None,
            "wh_per_km": total_wh / (km * self.laps) if not stalled else None,
            "km_per_kwh": (km * self.laps) / (total_wh / 1000.0) if not stalled and total_wh > 0 else None,
            "mean_speed_mps": km * 1000.0 * self.laps / float(np.sum(laps_t)) if not stalled else None,
            "max_speed_mps": float(np.max(v)),
            "min_speed_mps": _min_after_start(v),
            "soc_end": float(self.battery.soc[i, -1]) if not stalled else None,
            "max_motor_power_w": float(np.max(self.motor_elec_power_w[i])),
        }

    def profile(self, i: int = 0) -> dict[str, F64]:
        """The speed profile of variant ``i`` at the step boundaries (SI columns)."""
        edge = lambda x: np.concatenate(([x[0]], x))  # step values at their end point
        return {"distance_m": self.distance_m, "time_s": self.time_s[i], "speed_mps": self.speed_mps[i],
                "motor_torque_nm": edge(self.motor_torque_nm[i]), "motor_elec_power_w": edge(self.motor_elec_power_w[i]),
                "battery_power_w": edge(self.battery.terminal_power_w[i]), "soc": edge(self.battery.soc[i])}


def _min_after_start(v: F64) -> float:
    """Lowest speed once the vehicle has first reached 90 % of its mean speed (the start excluded)."""
    reached = np.flatnonzero(v >= 0.9 * np.mean(v))
    return float(np.min(v[reached[0]:])) if reached.size else float(np.min(v))


# ------------------------------------------------------------------------------------ running


def _graded_start(g, levels: int = 10):
    """The first step cut geometrically (``Δs·2⁻ᵏ``, k = levels … 1) for a standing start, where
    the speed grows like a root of distance (``v ∝ √s`` at constant force, ``∝ s^⅓`` at constant
    power) and a uniform step would lose the integrator's order."""
    first = g.edges_m[1] - g.edges_m[0]
    cuts = g.edges_m[0] + first * 2.0 ** -np.arange(levels, 0, -1)
    k = np.zeros(levels, dtype=np.intp)
    return replace(g, edges_m=np.concatenate(([g.edges_m[0]], cuts, g.edges_m[1:])),
                   grade_rad=np.concatenate((g.grade_rad[k], g.grade_rad)),
                   wind_mps=np.concatenate((g.wind_mps[k], g.wind_mps)),
                   curvature_1pm=np.concatenate((g.curvature_1pm[k], g.curvature_1pm)),
                   steps_per_lap=-1)


MAX_SUBSTEP_S = 1.0  # a step is cut into substeps so that none lasts longer than this at the current speed
MAX_SUBSTEPS = 64


def _integrate(c: Stages, kind: str, value: F64, g, v0: float, max_speed_mps: float = np.inf):
    """Heun's method in distance over the step grid (module docstring). The only sequential loop."""
    n, m = value.size, g.grade_rad.size
    ds = g.step_m
    speed = np.empty((n, m + 1))
    speed[:, 0] = v0
    out = {k: np.zeros((n, m)) for k in ("t", "w", "p", "f", "fr", "dt")}
    stalled = np.zeros(n, dtype=bool)
    stall_at = np.full(n, np.nan)
    v = np.full(n, float(v0))
    for k in range(m):
        theta, wind, step = float(g.grade_rad[k]), float(g.wind_mps[k]), float(ds[k])
        # slow (a standing start, a crawl up a climb): substeps of at most MAX_SUBSTEP_S
        v_low = float(np.min(v[~stalled])) if (~stalled).any() else 1.0
        n_sub = int(min(MAX_SUBSTEPS, max(1, np.ceil(step / (max(v_low, 1e-6) * MAX_SUBSTEP_S)))))
        h = step / n_sub
        acc = {key: np.zeros(n) for key in ("t", "w", "p", "f", "fr")}
        dt_sum = np.zeros(n)
        for j in range(n_sub):
            a0, *q0 = forces(c, kind, value, v, theta, wind, h, max_speed_mps)
            e_pred = v * v + 2.0 * a0 * h
            v1p = np.sqrt(np.maximum(e_pred, 0.0))
            a1, *q1 = forces(c, kind, value, v1p, theta, wind, h, max_speed_mps)
            e1 = v * v + h * (a0 + a1)
            stop = (e1 <= 0.0) & ~stalled
            stall_at = np.where(stop, g.edges_m[k] + j * h, stall_at)
            stalled |= stop
            v1 = np.where(stalled, 0.0, np.sqrt(np.maximum(e1, 0.0)))
            vs = v + v1
            dt = np.where(vs > 0, 2.0 * h / np.where(vs > 0, vs, 1.0), 0.0)
            for key, x0, x1 in zip(("t", "w", "p", "f", "fr"), q0, q1):
                acc[key] += 0.5 * (x0 + x1) * dt
            dt_sum += dt
            v = v1
        live = (dt_sum > 0) & ~stalled
        safe = np.where(live, dt_sum, 1.0)
        for key, total in acc.items():  # time-weighted step means (so mean power × step time = the step's energy)
            out[key][:, k] = np.where(live, total / safe, 0.0)
        out["dt"][:, k] = np.where(live, dt_sum, np.inf)
        speed[:, k + 1] = v
    return speed, out, stalled, stall_at


def run(vehicle: Vehicle | str, route: Route | str, strategy: Strategy, *, laps: int | None = None,
        initial_speed_mps: float = 0.0, step_m: float = 2.0, soc_init: float | None = None,
        max_speed_mps: float | None = None) -> ForwardResult:
    """Drive ``route`` with ``strategy`` from ``initial_speed_mps`` (module docstring); with
    ``max_speed_mps`` the driver brakes to stay below it (e.g. for the corners)."""
    veh = load_vehicle(vehicle)
    rt = load_route(route, laps)
    c = stages_of(veh)
    if not initial_speed_mps >= 0:
        raise OptionError(f"initial speed must be >= 0 (got {initial_speed_mps})", fix="give a speed in m/s")
    g = grid(rt, step_m)
    if initial_speed_mps == 0.0:
        g = _graded_start(g)
    value = np.atleast_1d(np.asarray(strategy.value, dtype=float)).ravel()
    cap = np.inf if max_speed_mps is None else float(max_speed_mps)
    if not cap > 0:
        raise OptionError(f"maximum speed must be > 0 (got {max_speed_mps})", fix="give a speed in m/s")
    speed, o, stalled, stall_at = _integrate(c, strategy.kind, value, g, initial_speed_mps, cap)
    dt = o["dt"]
    live = np.isfinite(dt)
    t = np.concatenate((np.zeros((value.size, 1)), np.cumsum(np.where(live, dt, np.inf), axis=1)), axis=1)
    # auxiliaries on the achieved profile (brake lamps where the friction brakes or regeneration act)
    v_mean = 0.5 * (speed[:, 1:] + speed[:, :-1])
    dt_safe = np.where(live, dt, 1.0)
    iv = SimpleNamespace(speed_mps=v_mean, dt_s=dt_safe, time_s=np.where(live, t[:, 1:], np.cumsum(dt_safe, axis=1)),
                         extra={"curvature_1pm": g.curvature_1pm})
    aux = aux_stage.evaluate(veh.auxiliaries, iv, (o["fr"] > 0.0) | (o["t"] < 0.0))
    bus = o["p"] + veh.accessories.electrical_power_w + veh.accessories.mechanical_power_w + aux_stage.bus_power(aux)
    bus = np.where(live, bus, 0.0)
    from qsim.powertrains.common import battery_flow  # the vehicle's battery model, as in the backward chain

    soc0 = veh.soc_init if soc_init is None else soc_init
    bat = battery_flow(veh, bus, dt_safe, soc0)
    return ForwardResult(vehicle=veh.name, route=rt.name, kind=strategy.kind, value=value, distance_m=g.edges_m,
                         time_s=t, speed_mps=speed, step_time_s=dt, motor_torque_nm=o["t"], motor_speed_radps=o["w"],
                         motor_elec_power_w=o["p"], wheel_force_n=o["f"], friction_brake_w=o["fr"], bus_power_w=bus,
                         battery=bat, stalled=stalled, stall_distance_m=stall_at,
                         lap_start=np.searchsorted(g.edges_m, np.arange(g.laps) * rt.lap_length_m - 1e-9),
                         laps=g.laps, lap_length_m=rt.lap_length_m,
                         extra={"auxiliaries": aux} if aux is not None else {})


def value_range(vehicle: Vehicle | str, kind: str) -> tuple[float, float]:
    """The range a strategy value is searched in by :func:`tune`."""
    veh = load_vehicle(vehicle)
    c = stages_of(veh)
    d = veh.derived
    w_top = veh.motor.max_speed_radps if np.isfinite(veh.motor.max_speed_radps) else 1500.0
    v_top = w_top * c.radius_m / (veh.final_drive_ratio * c.gear_ratio)
    hi = {"torque": d["motor_peak_torque_nm"],
          "power": min(d["motor_peak_power_w"] + c.const_load_w, veh.battery.max_discharge_power_w),
          "speed": 0.999 * v_top, "duty": 1.0}[kind]
    return 0.01 * hi, hi


def tune(vehicle: Vehicle | str, route: Route | str, kind: str, target_lap_time_s: float, *, laps: int | None = None,
         initial_speed_mps: float = 0.0, step_m: float = 2.0, soc_init: float | None = None, points: int = 12,
         tol_s: float = 0.01, max_speed_mps: float | None = None) -> ForwardResult:
    """The run of strategy ``kind`` whose mean lap time is ``target_lap_time_s`` (within ``tol_s``).

    Lap time falls monotonically with the strategy value: a vectorised scan of ``points`` values
    brackets the target, a second scan narrows the bracket, secant steps finish.
    """
    Strategy(kind, 0.0)
    veh = load_vehicle(vehicle)
    rt = load_route(route, laps)
    if not target_lap_time_s > 0:
        raise OptionError(f"target lap time must be > 0 s (got {target_lap_time_s})", fix="give seconds")
    lo, hi = value_range(veh, kind)
    kw = {"initial_speed_mps": initial_speed_mps, "step_m": step_m, "soc_init": soc_init,
          "max_speed_mps": max_speed_mps}
    if kind == "speed" and max_speed_mps is not None:
        hi = min(hi, float(max_speed_mps))
    values = np.linspace(lo, hi, points)
    for scan in range(2):
        res = run(veh, rt, Strategy(kind, values), **kw)
        times = res.mean_lap_time_s
        ok = times <= target_lap_time_s
        if not ok.any():
            best = float(np.min(times))
            raise OptionError(f"strategy {kind} cannot reach a mean lap time of {target_lap_time_s:g} s on "
                              f"{rt.name} (fastest {best:.1f} s at {kind} = {values[-1]:.4g} {UNITS[kind]})",
                              fix="give a longer target lap time")
        j = int(np.argmax(ok))
        if j == 0:
            raise OptionError(f"strategy {kind} laps {rt.name} in {times[0]:.1f} s even at {kind} = "
                              f"{values[0]:.4g} {UNITS[kind]}, faster than the target {target_lap_time_s:g} s",
                              fix="give a shorter target lap time")
        a, b, ta, tb = values[j - 1], values[j], times[j - 1], times[j]
        if scan == 0:
            values = np.linspace(a, b, points)
    # secant (regula falsi) on the final bracket, in 1/time (closer to linear in the value)
    for _ in range(8):
        if np.isfinite(ta):
            x = a + (b - a) * (1 / target_lap_time_s - 1 / ta) / (1 / tb - 1 / ta)
        else:
            x = 0.5 * (a + b)
        res = run(veh, rt, Strategy(kind, x), **kw)
        tx = float(res.mean_lap_time_s[0])
        if abs(tx - target_lap_time_s) <= tol_s:
            return res
        if tx > target_lap_time_s:
            a, ta = x, tx
        else:
            b, tb = x, tx
    return res


def compare(vehicle: Vehicle | str, route: Route | str, strategies: list[Strategy | str], *,
            target_lap_time_s: float | None = None, **kw) -> list[dict[str, Any]]:
    """Side-by-side summaries: a :class:`Strategy` runs as given; a kind alone is tuned to the target."""
    veh = load_vehicle(vehicle)
    rt = load_route(route, kw.pop("laps", None))
    rows = []
    for s in strategies:
        if isinstance(s, Strategy):
            res = run(veh, rt, s, **kw)
        else:
            if target_lap_time_s is None:
                raise OptionError(f"strategy {s} has no value", fix=f"give {s}=VALUE or a target lap time")
            res = tune(veh, rt, s, target_lap_time_s, **kw)
        rows.append(res.summary(0))
    return rows
