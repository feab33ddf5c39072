"""Per-variant totals of a stacked run: the columns of a sweep's result rows.

The same quantities as :meth:`qsim.core.result.Result.summary`, computed along the last (time)
axis for every variant row of an array pass (:func:`summaries`) or taken from the compiled totals
of battery-electric variants (:func:`compiled_summaries`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qsim.core.audit import GROUPS, SINKS, SOURCES, Audit, balance, integrate
from qsim.core.cycle import Cycle
from qsim.core.flows import Flows
from qsim.io.vehicle import Vehicle
from qsim.powertrains import registry


def _col(x: Any, n: int, dtype=float) -> np.ndarray:
    """A per-variant column of length ``n`` from a scalar or an ``(n,)``, ``(n, 1)`` or ``(1,)`` value."""
    a = np.asarray(x, dtype=dtype)
    if a.size == n:
        return a.reshape(n).copy()
    if a.size == 1:
        return np.full(n, a.reshape(()), dtype=dtype)
    raise ValueError(f"expected {n} values per variant, got shape {a.shape}")


#: Scalar totals of :meth:`Result.summary` computed per variant by :func:`summaries`.
TOTALS = ("duration_s", "distance_m", "test_mass_kg", "fuel_j", "fuel_g", "fuel_l", "fuel_l_per_100km",
          "co2_g_per_km", "battery_j", "battery_terminal_j", "electric_wh_per_km", "soc_start", "soc_end",
          "regen_j", "traction_j", "balance_residual_j", "throughput_j", "trace_miss_s", "trace_miss_intervals",
          "trace_miss_worst_shortfall_w", "trace_miss_worst_time_s")


#: Hybrid columns (NaN for the other powertrains): the charge-sustaining-corrected fuel of
#: :mod:`qsim.strategies.cs_correction`, as in a single run's summary, so that variants ending at different
#: SOCs compare fairly.
HYBRID = ("cs_factor", "fuel_cs_corrected_j", "fuel_cs_corrected_l_per_100km")


def _hybrid_columns(flows: Flows, batch: Vehicle, fuel_j: np.ndarray, km: float, n: int) -> dict[str, np.ndarray]:
    if not registry.of(batch).strategies:  # (the hybrids' columns: their fuel is charge-sustaining corrected)
        return {c: np.full(n, np.nan) for c in HYBRID}
    single = flows.hybrid.summary if flows.hybrid is not None else None
    if single is not None:  # one variant: exactly the single run's figures
        return {c: _col(single[c], n) for c in HYBRID}
    from qsim.strategies.cs_correction import cs_factors

    ctl, b = batch.control, batch.battery
    target = ctl.soc_target if ctl.soc_target is not None else batch.soc_init
    k = cs_factors(b, batch.genset.line, target, b.max_charge_power_w, n)
    fuel_cs_j = fuel_j + k * _col(integrate(flows.battery.stored_power_w, flows.intervals.dt_s), n)
    litres = fuel_cs_j / _col(batch.engine.lhv_jpkg, n) / _col(batch.engine.density_kgpl, n)
    return {"cs_factor": k, "fuel_cs_corrected_j": fuel_cs_j,
            "fuel_cs_corrected_l_per_100km": litres / km * 100.0 if km > 0 else np.zeros(n)}


def summaries(flows: Flows, au: Audit, batch: Vehicle, cycle: Cycle, n: int) -> dict[str, np.ndarray]:
    """Per-variant totals of a stacked run, with the keys of :meth:`qsim.core.result.Result.summary`.

    Scalar totals keep their names; ``losses_j[line]`` becomes ``loss_<line>_j``,
    ``loss_groups_j[g]`` ``loss_group_<g>_j`` and ``sources_j[k]`` ``source_<k>_j`` (lines the
    powertrain does not have are NaN); ``trace_miss_limit`` is the most frequent limiting
    component of the missed intervals (``None`` where the trace is met). Every column has length
    ``n``.
    """
    iv = flows.intervals
    dt = iv.dt_s
    km = cycle.distance_m / 1000.0
    zero = np.zeros(n)

    def tot(power) -> np.ndarray:
        return _col(integrate(power, dt), n)

    part: dict[str, Any] = {"fuel_g": tot(flows.engine.fuel_rate_gps) if flows.engine is not None else None}
    fuel_j = _col(au.energy_j["fuel"], n) if "fuel" in au.energy_j else zero
    part["hybrid"] = _hybrid_columns(flows, batch, fuel_j, km, n)
    if flows.battery is not None:
        b = flows.battery
        part.update(battery_j=tot(b.chemical_power_w), battery_terminal_j=tot(b.terminal_power_w),
                    soc_start=_col(b.soc_start, n), soc_end=_col(np.asarray(b.soc)[..., -1], n))
    part["regen_j"] = tot(np.maximum(-flows.motor.mech_power_w, 0.0)) if flows.motor is not None else zero
    part["traction_j"] = tot(np.maximum(flows.wheel.power_w, 0.0))
    part["trace_miss"] = _trace_miss(flows, n)
    return _assemble(part, au, batch, cycle, n)


def _trace_miss(flows: Flows, n: int) -> dict[str, np.ndarray]:
    """The trace-miss columns of :func:`summaries` (see there)."""
    iv = flows.intervals
    lim = flows.limits
    missed = np.broadcast_to(lim.missed, (n, iv.n))
    any_miss = missed.any(axis=-1)
    if not any_miss.any():
        return _trace_met(n)
    out: dict[str, np.ndarray] = {"trace_miss_s": integrate(missed, iv.dt_s),
                                  "trace_miss_intervals": np.count_nonzero(missed, axis=-1).astype(np.int64)}
    shortfall = np.broadcast_to(lim.shortfall_w, (n, iv.n))
    worst = np.argmax(shortfall, axis=-1)
    rows = np.arange(n)
    out["trace_miss_worst_shortfall_w"] = np.where(any_miss, shortfall[rows, worst], 0.0)
    out["trace_miss_worst_time_s"] = np.where(any_miss, np.broadcast_to(iv.time_s, (n, iv.n))[rows, worst], np.nan)
    limiting = np.broadcast_to(lim.limiting, (n, iv.n))
    counts = np.stack([np.count_nonzero(limiting == i, axis=-1) for i in range(len(lim.names))], axis=-1)
    names = np.array(lim.names, dtype=object)
    out["trace_miss_limit"] = np.where(any_miss, names[np.argmax(counts, axis=-1)], None)
    return out


def _trace_met(n: int) -> dict[str, np.ndarray]:
    """The trace-miss columns of ``n`` variants that meet the trace."""
    return {"trace_miss_s": np.zeros(n), "trace_miss_intervals": np.zeros(n, dtype=np.int64),
            "trace_miss_worst_shortfall_w": np.zeros(n), "trace_miss_worst_time_s": np.full(n, np.nan),
            "trace_miss_limit": np.full(n, None, dtype=object)}


def _assemble(part: dict[str, Any], au: Audit, batch: Vehicle, cycle: Cycle, n: int) -> dict[str, np.ndarray]:
    """The columns of :func:`summaries` from the audit and the flows' totals ``part`` (fuel mass or
    None, hybrid columns, battery totals where there is a battery, regeneration, traction, trace miss)."""
    e = au.energy_j
    km = cycle.distance_m / 1000.0
    nan = np.full(n, np.nan)
    zero = np.zeros(n)
    out: dict[str, np.ndarray] = {
        "duration_s": np.full(n, cycle.duration_s),
        "distance_m": np.full(n, cycle.distance_m),
        "test_mass_kg": _col(batch.road.mass_kg, n),
    }
    fuel_j = _col(e["fuel"], n) if "fuel" in e else zero
    fuel_g = fuel_l = co2_g = zero
    if part["fuel_g"] is not None:
        fuel_g = part["fuel_g"]
        fuel_l = fuel_g / 1000.0 / _col(batch.engine.density_kgpl, n)
        co2_g = fuel_g * _col(batch.engine.co2_gpg, n)
    out.update(fuel_j=fuel_j, fuel_g=fuel_g, fuel_l=fuel_l,
               fuel_l_per_100km=fuel_l / km * 100.0 if km > 0 else zero,
               co2_g_per_km=co2_g / km if km > 0 else zero)
    out.update(part["hybrid"])
    battery_j = part.get("battery_j", zero)
    out.update(battery_j=battery_j, battery_terminal_j=part.get("battery_terminal_j", zero),
               electric_wh_per_km=battery_j / 3600.0 / km if km > 0 else zero,
               soc_start=part.get("soc_start", nan), soc_end=part.get("soc_end", nan))
    out["regen_j"] = part["regen_j"]
    out["traction_j"] = part["traction_j"]
    out["balance_residual_j"] = _col(au.residual_j, n)
    out["throughput_j"] = _col(au.throughput_j, n)
    out.update(part["trace_miss"])
    losses = {k: _col(e[k], n) for k in SINKS if k in e}
    for k in SINKS:
        out[f"loss_{k}_j"] = losses.get(k, nan)
    for g, ks in GROUPS.items():
        out[f"loss_group_{g}_j"] = sum((losses[k] for k in ks if k in losses), zero)
    for k in SOURCES:
        out[f"source_{k}_j"] = _col(e[k], n) if k in e else nan
    return out


def compiled_summaries(tot: dict[str, np.ndarray], batch: Vehicle, cycle: Cycle, n: int) -> dict[str, np.ndarray]:
    """The columns of :func:`summaries` from the compiled totals of battery-electric variants that
    meet the trace (:func:`qsim.kernels.bev.totals`)."""
    from qsim.kernels.bev import LINES

    energy = {k: tot[f"{k}_j"] for k in LINES[:13]}  # the audit lines of qsim.powertrains.bev.evaluate, in its order
    au = balance(energy, tot["stored_magnitude_j"])
    part = {"fuel_g": None, "hybrid": {c: np.full(n, np.nan) for c in HYBRID},
            "battery_j": tot["chemical_j"], "battery_terminal_j": tot["terminal_j"],
            "soc_start": _col(batch.soc_init, n), "soc_end": tot["soc_end"], "regen_j": tot["regen_j"],
            "traction_j": tot["traction_j"], "trace_miss": _trace_met(n)}
    return _assemble(part, au, batch, cycle, n)


def summary_columns() -> list[str]:
    """Names of the columns :func:`summaries` returns, in order."""
    return ([*TOTALS, "trace_miss_limit", *HYBRID] + [f"loss_{k}_j" for k in SINKS]
            + [f"loss_group_{g}_j" for g in GROUPS] + [f"source_{k}_j" for k in SOURCES])


def empty_column(name: str, n: int) -> np.ndarray:
    """A column of ``n`` variants without results (a failed variant's row)."""
    if name == "trace_miss_limit":
        return np.full(n, None, dtype=object)
    if name == "trace_miss_intervals":
        return np.zeros(n, dtype=np.int64)
    return np.full(n, np.nan)
