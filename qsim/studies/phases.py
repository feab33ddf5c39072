"""Phases of a drive cycle, and a run's totals and loss lines per phase.

Where a cycle's phases come from (:func:`sample_phases`), in this order:

1. a joined cycle (``a+b``): each part is a phase named after it; a part listed in the bundled
   ``cycles/phases.toml`` is split further into ``part/phase`` (``udds+hwfet`` → ``udds/bag_1``,
   ``udds/bag_2``, ``hwfet``);
2. a ``phase`` column in the cycle CSV (one label per sample, used as given);
3. the bundled ``cycles/phases.toml`` entry of a bundled cycle name (WLTC classes 1–3b, FTP-75,
   UDDS, NEDC), when the cycle's duration matches the table.

A cycle with none of these has no phases (:class:`~qsim.core.errors.CycleError`).

Assignment rule: interval ``k`` (samples ``k-1 → k``) belongs to the phase of its **end** sample
``k``, the same sample whose prescribed gear the interval uses (:func:`qsim.core.cycle.discretise`). In
``phases.toml`` a sample at time ``t`` belongs to the first phase whose ``end_s ≥ t``; so a
boundary at ``t_b`` puts the interval ending at ``t_b`` into the phase that ends there. At a join
of two cycles the joining step (the last sample of one part to the first of the next) belongs to
the next part. Every interval is in exactly one phase, so every additive quantity of a phase
(energies, masses, distance, duration, trace-miss time) sums over the phases to the cycle's total
— up to floating-point summation order (≈1e-16 relative); the loss lines are integrated exactly as
:func:`qsim.core.audit.audit` does, Σ P·Δt over the phase's intervals.

A phase name that occurs more than once (the second Low1 of WLTC class 1; ``udds+udds``) is
reported once, summed over its occurrences (``occurrences`` says how many).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.audit import GROUPS, SINKS, SOURCES
from qsim.core.cycle import Cycle
from qsim.core.errors import CycleError
from qsim.io.resources import data_dir

F64 = NDArray[np.float64]

PHASE_FILE = "phases.toml"
_TIME_TOL_S = 1e-6  # a table fits a cycle when the durations agree to this


@dataclass(frozen=True)
class PhaseTable:
    """The phases of one bundled cycle: names in order and the time of each phase's last sample."""

    names: tuple[str, ...]
    end_s: tuple[float, ...]
    source: str = ""

    def labels(self, time_s: F64) -> list[str]:
        """Phase label per sample, for sample times ``time_s`` (relative to the first sample)."""
        rel = np.asarray(time_s, dtype=float) - float(time_s[0])
        idx = np.searchsorted(np.asarray(self.end_s) + _TIME_TOL_S, rel, side="left")
        idx = np.minimum(idx, len(self.names) - 1)
        return [self.names[i] for i in idx]

    def fits(self, time_s: F64) -> bool:
        return abs(float(time_s[-1] - time_s[0]) - self.end_s[-1]) <= _TIME_TOL_S


@lru_cache(maxsize=4)
def _read_tables(path: str, mtime: float) -> dict[str, PhaseTable]:
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise CycleError(f"cannot read the phase table: {exc}", file=path, fix="fix or restore the file") from None
    tables = {}
    for name, entry in raw.items():
        names, ends = entry.get("phases"), entry.get("end_s")
        if (not isinstance(names, list) or not isinstance(ends, list) or len(names) != len(ends) or not names
                or not all(isinstance(n, str) and n for n in names)
                or not all(isinstance(e, (int, float)) for e in ends)):
            raise CycleError(f"[{name}]: needs lists phases (names) and end_s (numbers) of the same length",
                             file=path, fix="correct the phase table")
        if any(b <= a for a, b in pairwise(ends)) or ends[0] <= 0:
            raise CycleError(f"[{name}]: end_s must be positive and increase", file=path,
                             fix="correct the phase table")
        tables[name] = PhaseTable(names=tuple(names), end_s=tuple(float(e) for e in ends),
                                  source=str(entry.get("source", "")))
    return tables


def bundled_phase_tables() -> dict[str, PhaseTable]:
    """The phase tables of the bundled cycles (``cycles/phases.toml``), by cycle name."""
    path = data_dir("cycles") / PHASE_FILE
    if not path.is_file():
        return {}
    return _read_tables(str(path), path.stat().st_mtime)


def _no_phases(cycle: Cycle) -> CycleError:
    names = ", ".join(sorted(bundled_phase_tables()))
    return CycleError(f"cycle '{cycle.name}' has no phases", file=None,
                      fix=f"use a cycle with phases ({names}), a joined cycle such as us06+hwfet, "
                          "or a cycle CSV with a phase column")


def sample_phases(cycle: Cycle) -> tuple[str, ...]:
    """Phase label of every sample of ``cycle`` (see the module docstring); raises if it has none."""
    tables = bundled_phase_tables()
    t = cycle.time_s
    joined = "+" in cycle.name
    if cycle.phase is not None:
        labels = list(cycle.phase)
        if len(labels) != t.size:
            raise CycleError(f"phase column has {len(labels)} labels for {t.size} samples", file=cycle.source,
                             fix="give one phase label per sample")
        if any(not lab for lab in labels):
            k = next(i for i, lab in enumerate(labels) if not lab)
            raise CycleError(f"line {k + 2}, column phase: empty phase label", file=cycle.source,
                             fix="give every sample a phase label")
        if joined:  # split the parts that have a bundled phase table
            parts = set(cycle.name.split("+"))
            out: list[str] = []
            for start, stop in _runs(labels):
                lab = labels[start]
                table = tables.get(lab)
                if lab in parts and table is not None and table.fits(t[start:stop]):
                    out.extend(f"{lab}/{p}" for p in table.labels(t[start:stop]))
                else:
                    out.extend(labels[start:stop])
            labels = out
        return tuple(labels)
    table = tables.get(cycle.name)
    if table is None or not table.fits(t):
        raise _no_phases(cycle)
    return tuple(table.labels(t))


def interval_phases(cycle: Cycle) -> NDArray[np.str_]:
    """Phase label of every interval: the label of its end sample."""
    return np.asarray(sample_phases(cycle)[1:])


def has_phases(cycle: Cycle) -> bool:
    try:
        sample_phases(cycle)
    except CycleError:
        return False
    return True


def _runs(labels) -> list[tuple[int, int]]:
    """``(start, stop)`` index ranges of runs of equal consecutive labels."""
    out, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            out.append((start, i))
            start = i
    return out


def phase_order(labels) -> list[str]:
    """Distinct labels in order of first appearance."""
    seen: dict[str, None] = {}
    for lab in labels:
        seen.setdefault(str(lab), None)
    return list(seen)


# --------------------------------------------------------------------------------------------
# Per-phase results


def _masked_sum(x, mask, dt=None) -> float | F64:
    x = np.asarray(x, dtype=float)
    if dt is not None:
        x = x * dt
    return np.sum(np.where(mask, x, 0.0), axis=-1)


def _val(x):
    a = np.asarray(x)
    return float(a) if a.ndim == 0 else a


def phase_summaries(result) -> list[dict[str, Any]]:
    """Every total and loss line of ``result`` per phase of its (prescribed) cycle.

    Each entry carries the additive keys of :meth:`qsim.core.result.Result.summary` restricted to the
    phase (``duration_s``, ``distance_m``, ``fuel_j``, ``fuel_g``, ``fuel_l``, ``battery_j``,
    ``battery_terminal_j``, ``regen_j``, ``traction_j``, ``losses_j``, ``loss_groups_j``,
    ``sources_j``, ``balance_residual_j``, ``throughput_j``, ``trace_miss_s``,
    ``trace_miss_intervals``, ``soc_change``), the per-km figures of the phase (``fuel_l_per_100km``,
    ``co2_g_per_km``, ``electric_wh_per_km``) and where it lies (``start_s``, ``end_s``,
    ``occurrences``; ``soc_start``/``soc_end`` for a phase that occurs once).
    """
    fl, veh = result.flows, result.vehicle
    iv = fl.intervals
    dt = iv.dt_s
    labels = interval_phases(result.prescribed)
    if labels.size != np.shape(dt)[-1]:
        raise CycleError(f"{labels.size} phase labels for {np.shape(dt)[-1]} intervals",
                         fix="the phases must come from the evaluated cycle")
    t_end = np.asarray(iv.time_s, dtype=float)
    t_start = t_end - dt
    power = fl.power_w
    out = []
    for name in phase_order(labels):
        mask = labels == name
        idx = np.flatnonzero(mask)
        runs = int(np.count_nonzero(np.diff(idx) > 1)) + 1
        e = {k: _masked_sum(v, mask, dt) for k, v in power.items()}
        losses = {k: _val(e[k]) for k in SINKS if k in e}
        sources = {k: _val(e[k]) for k in ("fuel", "battery_stored", "unserved") if k in e}
        src_total = sum(e.get(k, 0.0) for k in SOURCES)
        sink_total = sum(e.get(k, 0.0) for k in SINKS)
        stored = power.get("battery_stored")
        throughput = e.get("fuel", 0.0) + (_masked_sum(np.abs(stored), mask, dt) if stored is not None else 0.0)
        distance = _val(_masked_sum(iv.speed_mps, mask, dt))
        km = distance / 1000.0
        fuel_g = fuel_l = co2_g = 0.0
        if fl.engine is not None:
            fuel_g = _val(_masked_sum(fl.engine.fuel_rate_gps, mask, dt))
            fuel_l = fuel_g / 1000.0 / veh.engine.density_kgpl
            co2_g = fuel_g * veh.engine.co2_gpg
        battery_j = battery_terminal_j = 0.0
        soc_start = soc_end = soc_change = None
        if fl.battery is not None:
            b = fl.battery
            battery_j = _val(_masked_sum(b.chemical_power_w, mask, dt))
            battery_terminal_j = _val(_masked_sum(b.terminal_power_w, mask, dt))
            soc_end_k = np.asarray(b.soc, dtype=float)
            soc0 = np.asarray(b.soc_start, dtype=float)
            soc_before = np.concatenate([np.broadcast_to(soc0[..., None] if soc0.ndim else soc0,
                                                         soc_end_k.shape[:-1] + (1,)),
                                         soc_end_k[..., :-1]], axis=-1)
            soc_change = _val(_masked_sum(soc_end_k - soc_before, mask))
            if runs == 1:
                soc_start = _val(soc_before[..., idx[0]])
                soc_end = _val(soc_end_k[..., idx[-1]])
        regen_j = 0.0
        if fl.motor is not None:
            regen_j = _val(_masked_sum(np.maximum(-np.asarray(fl.motor.mech_power_w), 0.0), mask, dt))
        missed = np.asarray(fl.limits.missed)
        out.append({
            "phase": name,
            "occurrences": runs,
            "start_s": float(t_start[idx[0]]),
            "end_s": float(t_end[idx[-1]]),
            "intervals": int(idx.size),
            "duration_s": _val(_masked_sum(np.broadcast_to(dt, np.shape(dt)), mask)),
            "distance_m": distance,
            "fuel_j": _val(e.get("fuel", 0.0)),
            "fuel_g": fuel_g,
            "fuel_l": fuel_l,
            "fuel_l_per_100km": fuel_l / km * 100.0 if np.all(km > 0) else 0.0,
            "co2_g_per_km": co2_g / km if np.all(km > 0) else 0.0,
            "battery_j": battery_j,
            "battery_terminal_j": battery_terminal_j,
            "electric_wh_per_km": battery_j / 3600.0 / km if np.all(km > 0) else 0.0,
            "soc_start": soc_start,
            "soc_end": soc_end,
            "soc_change": soc_change,
            "regen_j": regen_j,
            "traction_j": _val(_masked_sum(np.maximum(np.asarray(fl.wheel.power_w), 0.0), mask, dt)),
            "losses_j": losses,
            "loss_groups_j": {g: sum(losses.get(k, 0.0) for k in ks) for g, ks in GROUPS.items()},
            "sources_j": sources,
            "balance_residual_j": _val(src_total - sink_total),
            "throughput_j": _val(throughput),
            "trace_miss_s": _val(_masked_sum(np.where(missed, 1.0, 0.0), mask, dt)),
            "trace_miss_intervals": int(np.count_nonzero(missed & mask)),
        })
    return out


ADDITIVE_KEYS = ("duration_s", "distance_m", "fuel_j", "fuel_g", "fuel_l", "battery_j", "battery_terminal_j",
                 "regen_j", "traction_j", "throughput_j", "trace_miss_s", "trace_miss_intervals")
"""Keys of :func:`phase_summaries` that add up over the phases to the cycle's summary value (so do
every entry of ``losses_j``, ``loss_groups_j`` and ``sources_j``). ``balance_residual_j`` is
round-off in every phase (each interval balances) rather than a quantity that adds up."""
