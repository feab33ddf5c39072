"""The result of a run: summary totals, loss lines and time series (built once, immutable)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim._version import __version__
from qsim.core.audit import GROUPS, SINKS, Audit, integrate, sum_lines
from qsim.core.flows import Flows
from qsim.core.cycle import Cycle
from qsim.powertrains import registry
from qsim.core.vehicle import Vehicle, required

if TYPE_CHECKING:
    import pandas as pd


def _f(x: ArrayLike) -> float:
    return float(np.asarray(x))


@dataclass(frozen=True)
class Result:
    vehicle: Vehicle
    cycle: Cycle  # the cycle evaluated (the achieved trace in follow mode)
    prescribed: Cycle
    flows: Flows
    audit: Audit
    options: dict[str, Any] = field(default_factory=dict)
    follow: dict[str, Any] | None = None  # follow mode's figures (qsim.core.follow)

    # ---------------------------------------------------------------- totals
    def losses(self) -> dict[str, float]:
        """Loss (sink) lines in J, in cascade order; lines the powertrain does not have are omitted."""
        e = self.audit.energy_j
        return {k: float(e[k]) for k in SINKS if k in e}

    def summary(self) -> dict[str, Any]:
        """The run's totals (the same content as ``qsim run --format json``)."""
        fl, e, veh = self.flows, self.audit.energy_j, self.vehicle
        iv = fl.intervals
        distance = self.cycle.distance_m
        km = distance / 1000.0
        fuel_j = _f(e.get("fuel", 0.0))
        fuel_g = fuel_l = co2_g = 0.0
        if fl.engine is not None:
            fuel_g = _f(integrate(fl.engine.fuel_rate_gps, iv.dt_s))
            engine = required(veh, veh.engine, "engine")  # (it has an engine flow)
            fuel_l = fuel_g / 1000.0 / engine.density_kgpl
            co2_g = fuel_g * engine.co2_gpg
        battery_j = battery_terminal_j = 0.0
        soc_start = soc_end = None
        regen_j = 0.0
        if fl.battery is not None:
            b = fl.battery
            battery_j = _f(integrate(b.chemical_power_w, iv.dt_s))
            battery_terminal_j = _f(integrate(b.terminal_power_w, iv.dt_s))
            soc_start = _f(b.soc_start)
            soc_end = _f(b.soc[..., -1])
        if fl.motor is not None:
            regen_j = _f(integrate(np.maximum(-fl.motor.mech_power_w, 0.0), iv.dt_s))
        lim = fl.limits
        missed = lim.missed
        any_missed = bool(missed.any())
        miss_s, n_missed, worst_w, worst = 0.0, 0, 0.0, -1
        limiting = None
        if any_missed:
            miss_s = _f(integrate(missed, iv.dt_s))
            n_missed = int(np.count_nonzero(missed))
            shortfall = lim.shortfall_w
            worst = int(np.argmax(shortfall))
            worst_w = _f(shortfall[worst])
            first = lim.limiting  # (a property: computed once here, not once per name)
            counts = {n: int(np.count_nonzero(first == i)) for i, n in enumerate(lim.names)}
            limiting = max(counts, key=counts.__getitem__)
        losses = self.losses()
        out: dict[str, Any] = {
            "qsim_version": __version__,
            "vehicle": veh.name,
            "vehicle_source": veh.source,
            "vehicle_sha256": veh.sha256,
            "powertrain": veh.powertrain,
            "cycle": self.prescribed.name,
            "cycle_sha256": self.prescribed.sha256,
            "cycle_source": self.prescribed.source,
            "duration_s": self.cycle.duration_s,
            "distance_m": distance,
            "test_mass_kg": veh.test_mass_kg,
            "fuel_j": fuel_j,
            "fuel_g": fuel_g,
            "fuel_l": fuel_l,
            "fuel_l_per_100km": fuel_l / km * 100.0 if km > 0 else 0.0,
            "co2_g_per_km": co2_g / km if km > 0 else 0.0,
            "battery_j": battery_j,
            "battery_terminal_j": battery_terminal_j,
            "electric_wh_per_km": battery_j / 3600.0 / km if km > 0 else 0.0,
            "soc_start": soc_start,
            "soc_end": soc_end,
            "regen_j": regen_j,
            "traction_j": _f(integrate(np.maximum(fl.wheel.power_w, 0.0), iv.dt_s)),
            "losses_j": losses,
            "loss_groups_j": {g: sum_lines(losses, ks) for g, ks in GROUPS.items()},  # (0 for a group it lacks)
            "sources_j": {k: _f(e[k]) for k in ("fuel", "battery_stored", "unserved") if k in e},
            "balance_residual_j": _f(self.audit.residual_j),
            "throughput_j": _f(self.audit.throughput_j),
            "trace_miss_s": miss_s,
            "trace_miss_intervals": n_missed,
            "trace_miss_worst_shortfall_w": worst_w,
            "trace_miss_worst_time_s": _f(iv.time_s[worst]) if worst >= 0 else None,
            "trace_miss_limit": limiting,
            "trace_miss_mode": self.options.get("trace_miss", "flag"),
        }
        if self.follow is not None:
            out.update(self.follow)
        pt = registry.of(veh)
        if pt.summary is not None:  # e.g. a hybrid's strategy, engine starts, CS-corrected fuel
            out.update(pt.summary(fl))
        return out

    # ---------------------------------------------------------------- time series
    def timeseries_arrays(self) -> dict[str, NDArray[Any]]:
        """One row per interval, SI column names (see the README's glossary)."""
        fl = self.flows
        iv = fl.intervals
        cols: dict[str, NDArray[Any] | float] = {
            "time_s": iv.time_s, "dt_s": iv.dt_s, "speed_mps": iv.speed_mps, "accel_mps2": iv.accel_mps2,
            "grade_rad": iv.grade_rad, "wind_mps": iv.wind_mps,
            "tractive_force_n": fl.road.total_force_n, "wheel_torque_nm": fl.wheel.torque_nm,
            "wheel_speed_radps": fl.wheel.speed_radps, "wheel_power_w": fl.wheel.power_w,
            "gear": fl.gear,
        }
        if fl.motor is not None:
            cols.update(motor_torque_nm=fl.motor.torque_nm, motor_speed_radps=fl.motor.speed_radps,
                        motor_mech_power_w=fl.motor.mech_power_w, motor_elec_power_w=fl.motor.elec_power_w)
        if fl.engine is not None:
            cols.update(engine_torque_nm=fl.engine.torque_nm, engine_speed_radps=fl.engine.speed_radps,
                        fuel_rate_gps=fl.engine.fuel_rate_gps, engine_on=fl.engine.on)
        if fl.battery is not None:
            b = fl.battery
            cols.update(battery_current_a=b.current_a, battery_voltage_v=b.terminal_voltage_v,
                        battery_ocv_v=b.ocv_v, battery_power_w=b.terminal_power_w, soc=b.soc)
        if fl.hybrid is not None:  # genset power, generator operating point, bus demand
            cols.update(fl.hybrid.timeseries)
        for k, v in fl.power_w.items():
            cols[f"{'loss' if k in SINKS else 'source'}_{k}_w"] = v
        if self.cycle is not self.prescribed:  # follow mode: the trace the vehicle was asked to drive
            v = self.prescribed.speed_mps
            cols["prescribed_speed_mps"] = 0.5 * (v[1:] + v[:-1])
        cols["trace_miss"] = fl.limits.missed
        names = np.array(("",) + fl.limits.names)
        cols["limit"] = names[fl.limits.limiting + 1]
        n = iv.n
        return {k: np.broadcast_to(np.asarray(v), (n,)).copy() if np.ndim(v) <= 1 else np.asarray(v)
                for k, v in cols.items()}

    def timeseries(self) -> pd.DataFrame:
        """The time series as a pandas DataFrame (imports pandas)."""
        import pandas as pd

        return pd.DataFrame(self.timeseries_arrays())
