"""The result of a run: summary totals, loss lines and time series (built once, immutable)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from qsim._version import __version__
from qsim.core.audit import SINKS, Audit
from qsim.core.cycle import Cycle
from qsim.core.flows import Flows
from qsim.core.summary import columns, single
from qsim.core.vehicle import Vehicle
from qsim.powertrains import registry

if TYPE_CHECKING:
    import pandas as pd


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
        """The run's totals (the same content as ``qsim run --format json``): the columns of
        :func:`qsim.core.summary.columns` for this one run, as Python scalars."""
        veh = self.vehicle
        out: dict[str, Any] = {
            "qsim_version": __version__,
            "vehicle": veh.name,
            "vehicle_source": veh.source,
            "vehicle_sha256": veh.sha256,
            "powertrain": veh.powertrain,
            "cycle": self.prescribed.name,
            "cycle_sha256": self.prescribed.sha256,
            "cycle_source": self.prescribed.source,
        }
        out.update(single(columns(self.flows, self.audit, veh, self.cycle, None), self.audit))
        out["trace_miss_mode"] = self.options.get("trace_miss", "flag")
        if self.follow is not None:
            out.update(self.follow)
        pt = registry.of(veh)
        if pt.summary is not None:  # e.g. a hybrid's strategy, engine starts, CS-corrected fuel
            out.update(pt.summary(self.flows))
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
        if fl.converter is not None:  # an automatic: the converter's state
            cols.update(converter_locked=fl.converter.locked, converter_speed_ratio=fl.converter.speed_ratio)
        if fl.shift_demand is not None:
            cols["shift_demand"] = fl.shift_demand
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
