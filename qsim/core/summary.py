"""The totals of a run, per design variant: one builder for a single run's summary and a sweep's rows.

:func:`columns` computes every total along the last (time) axis as an ``(n,)`` column, one entry per
variant row of an array pass (``n = 1`` for a single run); :func:`assemble` builds the same columns
from totals computed elsewhere (the compiled battery-electric pass, :mod:`qsim.sweeps.summaries`).
:func:`single` turns one variant's columns into the totals of :meth:`qsim.core.result.Result.summary`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray

from qsim.core.audit import GROUPS, SINKS, SOURCES, Audit, integrate
from qsim.core.cycle import Cycle
from qsim.core.flows import Flows
from qsim.core.vehicle import Vehicle, required
from qsim.powertrains import registry

Column = NDArray[Any]

#: Scalar totals of :meth:`Result.summary` that are columns of the same name.
TOTALS = ("duration_s", "distance_m", "test_mass_kg", "fuel_j", "fuel_g", "fuel_l", "fuel_l_per_100km",
          "co2_g_per_km", "battery_j", "battery_terminal_j", "electric_wh_per_km", "soc_start", "soc_end",
          "regen_j", "traction_j", "balance_residual_j", "throughput_j", "trace_miss_s", "trace_miss_intervals",
          "trace_miss_worst_shortfall_w", "trace_miss_worst_time_s")

#: Columns a powertrain adds through its declaration's ``columns`` hook (NaN for the others, so that
#: every sweep row has them): the hybrids' charge-sustaining-corrected fuel
#: (:mod:`qsim.strategies.cs_correction`), so that variants ending at different SOCs compare fairly.
EXTRA = ("cs_factor", "fuel_cs_corrected_j", "fuel_cs_corrected_l_per_100km")

# totals a single run reports as None where their column is NaN (no battery; the trace is met)
_NULLABLE = ("soc_start", "soc_end", "trace_miss_worst_time_s")


_NUMBERS = (float, int, np.float64)


def _fill(n: int | None, value: float) -> Any:
    """``np.full(n, value)``; ``n`` None (one run): the number itself, a Python float."""
    if n is None:
        return float(value)
    return np.array((value,)) if n == 1 else np.full(n, value)


def _number(x: Any) -> float:
    """One run's total as a Python float (what :func:`col` gives for ``n`` None, in one call)."""
    return float(x) if type(x) in _NUMBERS else float(np.asarray(x, dtype=float).reshape(()))


def col(x: Any, n: int | None, dtype: DTypeLike = float) -> Any:
    """A per-variant column of length ``n`` from a scalar or an ``(n,)``, ``(n, 1)`` or ``(1,)`` value;
    ``n`` None (one run): the value as a Python float."""
    if dtype is float and type(x) in _NUMBERS:  # (one number: the common case, made cheaply)
        return _fill(n, float(x))
    if n is None:
        return float(np.asarray(x, dtype=dtype).reshape(()))
    a = np.asarray(x, dtype=dtype)
    if a.size == n:
        return a.reshape(n).copy()
    if a.size == 1:
        return np.full(n, a.reshape(()), dtype=dtype)
    raise ValueError(f"expected {n} values per variant, got shape {a.shape}")


def columns(flows: Flows, au: Audit, vehicle: Vehicle, cycle: Cycle, n: int | None) -> dict[str, Any]:
    """Per-variant totals of a run over ``cycle`` (the evaluated trace), keyed as in
    :meth:`qsim.core.result.Result.summary`.

    Scalar totals keep their names; ``losses_j[line]`` becomes ``loss_<line>_j``,
    ``loss_groups_j[g]`` ``loss_group_<g>_j`` and ``sources_j[k]`` ``source_<k>_j`` (lines the
    powertrain does not have are NaN); ``trace_miss_limit`` is the most frequent limiting
    component of the missed intervals (``None`` where the trace is met); :data:`EXTRA` come from
    the powertrain's declaration. Every column has length ``n``; ``n`` None: one run's totals as
    Python numbers (what :func:`single` presents), computed by the same code, without :data:`EXTRA`
    and without the loss lines the run does not have.
    """
    dt = flows.intervals.dt_s

    def tot(power: Any) -> Any:  # (integrated as it is: broadcasting first would round differently)
        return _number(integrate(power, dt)) if n is None else col(integrate(power, dt), n)

    part: dict[str, Any] = {"fuel_g": tot(flows.engine.fuel_rate_gps) if flows.engine is not None else None}
    pt = registry.of(vehicle)
    part["extra"] = pt.columns(vehicle, flows, n) if pt.columns is not None and n is not None else {}
    if flows.battery is not None:
        b = flows.battery
        part.update(battery_j=tot(b.chemical_power_w), battery_terminal_j=tot(b.terminal_power_w),
                    soc_start=col(b.soc_start, n), soc_end=col(np.asarray(b.soc)[..., -1], n))
    part["regen_j"] = tot(np.maximum(-flows.motor.mech_power_w, 0.0)) if flows.motor is not None else _fill(n, 0.0)
    part["traction_j"] = tot(np.maximum(flows.wheel.power_w, 0.0))
    part["trace_miss"] = trace_miss(flows, n)
    return assemble(part, au, vehicle, cycle, n)


def trace_miss(flows: Flows, n: int | None) -> dict[str, Any]:
    """The trace-miss columns of :func:`columns` (see there)."""
    iv = flows.intervals
    lim = flows.limits
    if n is None:  # one run: the same figures along its one time axis
        if not lim.missed.any():
            return trace_met(None)
        # the largest power shortfall; where none has one (a speed limit), the first missed interval
        worst = int(np.argmax(np.where(lim.missed, lim.shortfall_w, -1.0)))
        limiting = lim.limiting  # (a property: computed once here)
        tally = [int(np.count_nonzero(limiting == i)) for i in range(len(lim.names))]
        return {"trace_miss_s": float(integrate(lim.missed, iv.dt_s)),
                "trace_miss_intervals": int(np.count_nonzero(lim.missed)),
                "trace_miss_worst_shortfall_w": float(lim.shortfall_w[worst]),
                "trace_miss_worst_time_s": float(iv.time_s[worst]),
                "trace_miss_limit": lim.names[int(np.argmax(tally))]}
    missed = np.broadcast_to(lim.missed, (n, iv.n))
    any_miss = missed.any(axis=-1)
    if not any_miss.any():
        return trace_met(n)
    out: dict[str, Column] = {"trace_miss_s": col(integrate(lim.missed, iv.dt_s), n),
                              "trace_miss_intervals": np.count_nonzero(missed, axis=-1).astype(np.int64)}
    shortfall = np.broadcast_to(lim.shortfall_w, (n, iv.n))
    worst = np.argmax(np.where(missed, shortfall, -1.0), axis=-1)  # (as for one run)
    rows = np.arange(n)
    out["trace_miss_worst_shortfall_w"] = np.where(any_miss, shortfall[rows, worst], 0.0)
    out["trace_miss_worst_time_s"] = np.where(any_miss, np.broadcast_to(iv.time_s, (n, iv.n))[rows, worst], np.nan)
    limiting = np.broadcast_to(lim.limiting, (n, iv.n))  # (a property: computed once here)
    counts = np.stack([np.count_nonzero(limiting == i, axis=-1) for i in range(len(lim.names))], axis=-1)
    names = np.array(lim.names, dtype=object)
    limit = names[np.argmax(counts, axis=-1)]  # (a new array: fancy indexing copies)
    limit[~any_miss] = None
    out["trace_miss_limit"] = limit
    return out


def trace_met(n: int | None) -> dict[str, Any]:
    """The trace-miss columns of ``n`` variants that meet the trace (``n`` None: one run's figures)."""
    if n is None:
        return {"trace_miss_s": 0.0, "trace_miss_intervals": 0, "trace_miss_worst_shortfall_w": 0.0,
                "trace_miss_worst_time_s": math.nan, "trace_miss_limit": None}
    return {"trace_miss_s": np.zeros(n), "trace_miss_intervals": np.zeros(n, dtype=np.int64),
            "trace_miss_worst_shortfall_w": np.zeros(n), "trace_miss_worst_time_s": np.full(n, np.nan),
            "trace_miss_limit": np.full(n, None, dtype=object)}


def assemble(part: dict[str, Any], au: Audit, vehicle: Vehicle, cycle: Cycle, n: int | None) -> dict[str, Any]:
    """The columns of :func:`columns` from the audit and the flows' totals ``part``: fuel mass (or
    None), ``extra`` (any of :data:`EXTRA`), battery totals where there is a battery, regeneration,
    traction and the trace-miss columns."""
    e = au.energy_j
    num: Any = _number if n is None else (lambda x: col(x, n))  # (one run: Python floats, one call each)
    km = cycle.distance_m / 1000.0
    nan = _fill(n, np.nan)
    zero = _fill(n, 0.0)
    out: dict[str, Any] = {
        "duration_s": _fill(n, cycle.duration_s),
        "distance_m": _fill(n, cycle.distance_m),
        "test_mass_kg": num(vehicle.road.mass_kg),
    }
    fuel_j = num(e["fuel"]) if "fuel" in e else zero
    fuel_g = fuel_l = co2_g = zero
    if part["fuel_g"] is not None:
        engine = required(vehicle, vehicle.engine, "engine")  # (it has an engine flow)
        fuel_g = part["fuel_g"]
        fuel_l = fuel_g / 1000.0 / num(engine.density_kgpl)
        co2_g = fuel_g * num(engine.co2_gpg)
    out.update(fuel_j=fuel_j, fuel_g=fuel_g, fuel_l=fuel_l,
               fuel_l_per_100km=fuel_l / km * 100.0 if km > 0 else zero,
               co2_g_per_km=co2_g / km if km > 0 else zero)
    out.update({c: part["extra"].get(c, nan) for c in EXTRA})
    battery_j = part.get("battery_j", zero)
    out.update(battery_j=battery_j, battery_terminal_j=part.get("battery_terminal_j", zero),
               electric_wh_per_km=battery_j / 3600.0 / km if km > 0 else zero,
               soc_start=part.get("soc_start", nan), soc_end=part.get("soc_end", nan))
    out["regen_j"] = part["regen_j"]
    out["traction_j"] = part["traction_j"]
    out["balance_residual_j"] = num(au.residual_j)
    out["throughput_j"] = num(au.throughput_j)
    out.update(part["trace_miss"])
    losses = {k: num(e[k]) for k in SINKS if k in e}
    if n is None:  # one run: only the lines it has (all that single() reads)
        for k, x in losses.items():
            out[_LOSS_KEY[k]] = x
    else:
        for k, key in _LOSS_KEYS:
            out[key] = losses.get(k, nan)
    for g, ks, key in _GROUP_KEYS:
        out[key] = sum([losses[k] for k in ks if k in losses], zero)
    for k, key in _SOURCE_KEYS:
        out[key] = num(e[k]) if k in e else nan
    return out


_LOSS_KEYS = tuple((k, f"loss_{k}_j") for k in SINKS)
_LOSS_KEY = dict(_LOSS_KEYS)
_GROUP_KEYS = tuple((g, ks, f"loss_group_{g}_j") for g, ks in GROUPS.items())
_SOURCE_KEYS = tuple((k, f"source_{k}_j") for k in SOURCES)


def single(cols: dict[str, Any], au: Audit) -> dict[str, Any]:
    """The totals of one run (:meth:`qsim.core.result.Result.summary`, in its order) from its
    columns (``n`` None: Python numbers already): None where a single run has no value, and the loss
    lines, groups and sources nested, holding the lines the run's audit has."""
    e = au.energy_j
    out = {k: cols[k] for k in _HEAD}
    out["losses_j"] = {k: cols[key] for k, key in _LOSS_KEYS if k in e}
    out["loss_groups_j"] = {g: cols[key] for g, _, key in _GROUP_KEYS}  # (0 for a group it lacks)
    out["sources_j"] = {k: cols[key] for k, key in _SOURCE_KEYS if k in e}
    for k in _TAIL:
        out[k] = cols[k]
    for k in _NULLABLE:
        if out[k] != out[k]:  # (NaN)
            out[k] = None
    out["trace_miss_limit"] = cols["trace_miss_limit"]
    return out


_HEAD = TOTALS[:TOTALS.index("balance_residual_j")]
_TAIL = TOTALS[TOTALS.index("balance_residual_j"):]


def column_names() -> list[str]:
    """Names of the columns :func:`columns` returns, in order."""
    return ([*TOTALS, "trace_miss_limit", *EXTRA] + [f"loss_{k}_j" for k in SINKS]
            + [f"loss_group_{g}_j" for g in GROUPS] + [f"source_{k}_j" for k in SOURCES])


def empty_column(name: str, n: int) -> Column:
    """A column of ``n`` variants without results (a failed variant's row)."""
    if name == "trace_miss_limit":
        return np.full(n, None, dtype=object)
    if name == "trace_miss_intervals":
        return np.zeros(n, dtype=np.int64)
    return np.full(n, np.nan)
