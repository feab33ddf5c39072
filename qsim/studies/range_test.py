"""Range and charge depletion of a battery-electric vehicle: repeat a cycle from full charge.

**Procedure.** The battery starts full (``battery.soc_max``). The cycle is simulated lap by lap,
each lap one vectorised :func:`qsim.simulate` run that starts at the SOC the previous lap ended
with (the Rint battery's only state is its SOC, so carrying it over is exact). The test ends

* when the SOC reaches the lower limit ``battery.soc_min`` — the point where qsim's battery stops
  delivering power, i.e. where the vehicle can no longer follow the trace for lack of charge. The
  last lap is cut inside the interval where the SOC crosses the limit: with constant power, hence
  constant current, inside an interval (the quasi-static discretisation) the SOC, the energies
  and the distance (at the interval's mean speed) are linear in time there, so the fraction
  ``f = (SOC_before − soc_min) / (SOC_before − SOC_after)`` of that interval is added and the test
  ends exactly at ``soc_min``;
* or, with ``stop_on_miss``, at the start of the first interval where the vehicle misses the trace
  for any other reason (motor torque or power, adhesion, battery power, current or voltage): the
  range is the distance driven before it.

Without ``stop_on_miss``, intervals the vehicle cannot follow are still evaluated on the prescribed
trace (``trace_miss="flag"``), so the range is that of the prescribed trace; the first lap with a
miss, its time and limit are reported either way.

**Reported.** Range; energy drawn from the battery (``usable_energy_j``: the release of stored
energy Σ OCV·ΔQ over the test, ≈ ∫OCV dQ from soc_max to soc_min; the table value
``usable_energy_nominal_j`` beside it; the DC energy at the terminals ``battery_terminal_j``,
what SAE J1634 measures as usable battery energy); per lap its distance, electrochemical energy,
Wh/km and SOC; the battery energy per km (electrochemical, as ``qsim run``'s
``electric_wh_per_km``) and the wall energy per km: the AC energy to recharge from the final SOC
back to full (:mod:`qsim.stages.charger`) divided by the range, as J1634 does (recharge energy / range).

**Cycles.** Any cycle; ``mct`` is built by :func:`mct_cycle`; ``us06+hwfet`` by joining.

**MCT.** Built like the Multi-Cycle Test of SAE J1634 (sequence as in 40 CFR 600.116-12(a)(2)):
``UDDS1, 15 s key-on pause, HWFET1, UDDS2, CSC_M, UDDS3, 15 s key-on pause, HWFET2, UDDS4, CSC_E``,
the dynamic segments from the bundled ``udds.csv`` and ``hwfet.csv``. The constant-speed cycles
(CSC) run at 65 mph (29.0576 m/s, J1634's CSC speed). What qsim chooses itself: each CSC ramps
from rest to 65 mph and back in 29 s (≈1.0 m/s²) and holds 65 mph for 1800 s (J1634 sizes the
mid-test CSC per vehicle from its estimated range, and the end-of-test CSC runs until the battery
is empty; a simulation repeats a fixed sequence instead); the 10-min and optional 30-min key-off
soaks draw no energy in a quasi-static model and are left out. One MCT lap: 10752 s, 187.267 km.
The phases (``udds1`` … ``csc_e``) are labelled, so consumption per segment is reported.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Cycle, load_cycle
from qsim.core.errors import OptionError, VehicleError
from qsim.core.simulation import simulate
from qsim.io.vehicle import Vehicle, load_vehicle
from qsim.powertrains import registry
from qsim.stages.charger import Recharge, charger_params, recharge
from qsim.studies.phases import has_phases, interval_phases, phase_order

F64 = NDArray[np.float64]

MPH_MPS = 0.44704
M_PER_MI = 1609.344
CSC_SPEED_MPS = 65.0 * MPH_MPS
CSC_RAMP_S = 29
CSC_HOLD_S = 1800
KEY_ON_PAUSE_S = 15
MCT_SEQUENCE = ("udds1", "key_on_pause", "hwfet1", "udds2", "csc_m", "udds3", "key_on_pause", "hwfet2",
                "udds4", "csc_e")
RANGE_CYCLES = ("udds", "hwfet", "wltc_class3b", "mct", "us06+hwfet")
SOC_LIMIT = "battery_soc"  # the limit the SOC-limit rule handles itself


def csc_speed(speed_mps: float = CSC_SPEED_MPS, hold_s: int = CSC_HOLD_S, ramp_s: int = CSC_RAMP_S) -> F64:
    """1 Hz speed samples of a constant-speed cycle: linear ramp up, hold, linear ramp down."""
    up = np.linspace(0.0, speed_mps, ramp_s + 1)
    return np.concatenate([up, np.full(hold_s, speed_mps), up[::-1][1:]])


def mct_cycle(csc_speed_mps: float = CSC_SPEED_MPS, csc_hold_s: int = CSC_HOLD_S, csc_ramp_s: int = CSC_RAMP_S,
              pause_s: int = KEY_ON_PAUSE_S) -> Cycle:
    """The multi-cycle test sequence (see the module docstring), 1 Hz, with its phases labelled.

    Segments share their boundary sample (each starts and ends at rest), so a segment of ``n``
    intervals adds ``n`` seconds; every interval is labelled with its segment (the phase rule of
    :mod:`qsim.studies.phases`).
    """
    udds, hwfet = load_cycle("udds"), load_cycle("hwfet")
    for c in (udds, hwfet):
        if c.speed_mps[0] != 0.0 or c.speed_mps[-1] != 0.0 or np.any(np.diff(c.time_s) != 1.0):
            raise OptionError(f"bundled cycle {c.name} must start and end at rest on a 1 Hz grid for the MCT")
    parts = {"udds": udds.speed_mps, "hwfet": hwfet.speed_mps, "key_on_pause": np.zeros(pause_s + 1),
             "csc": csc_speed(csc_speed_mps, csc_hold_s, csc_ramp_s)}
    speeds, labels = [np.zeros(1)], [MCT_SEQUENCE[0]]
    for seg in MCT_SEQUENCE:
        v = parts["csc" if seg.startswith("csc") else seg.rstrip("1234")]
        speeds.append(v[1:])
        labels.extend([seg] * (v.size - 1))
    v = np.concatenate(speeds)
    digest = hashlib.sha256((udds.sha256 + hwfet.sha256 +
                             f"{csc_speed_mps!r},{csc_hold_s},{csc_ramp_s},{pause_s}").encode()).hexdigest()
    return Cycle(name="mct", time_s=np.arange(v.size, dtype=float), speed_mps=v,
                 source="qsim.studies.range_test.mct_cycle (udds.csv, hwfet.csv, 65 mph CSCs)", sha256=digest,
                 phase=tuple(labels))


def range_cycle(name_or_path: str | Cycle) -> Cycle:
    """``mct`` → :func:`mct_cycle` (unless a file of that name exists: a path is used as given);
    anything else through :func:`qsim.load_cycle`."""
    if isinstance(name_or_path, str) and name_or_path == "mct" and not Path(name_or_path).is_file():
        return mct_cycle()
    return load_cycle(name_or_path)


@dataclass(frozen=True)
class Lap:
    lap: int  # 1-based
    fraction: float  # share of the lap's duration driven (1 for a complete lap)
    distance_m: float
    duration_s: float
    battery_j: float  # electrochemical, Σ OCV·I·Δt
    battery_terminal_j: float
    stored_j: float  # release of stored energy, Σ OCV·ΔQ
    soc_start: float
    soc_end: float
    trace_miss_s: float
    first_miss_time_s: float | None  # from the lap's start
    first_miss_limit: str | None

    @property
    def electric_wh_per_km(self) -> float:
        return self.battery_j / 3.6 / self.distance_m if self.distance_m > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"lap": self.lap, "fraction": self.fraction, "distance_m": self.distance_m,
                "duration_s": self.duration_s, "battery_j": self.battery_j,
                "battery_terminal_j": self.battery_terminal_j, "electric_wh_per_km": self.electric_wh_per_km,
                "soc_start": self.soc_start, "soc_end": self.soc_end, "trace_miss_s": self.trace_miss_s,
                "first_miss_time_s": self.first_miss_time_s, "first_miss_limit": self.first_miss_limit}


@dataclass(frozen=True)
class RangeResult:
    vehicle: str
    cycle: str
    cycle_distance_m: float
    soc_start: float
    soc_min: float
    laps: tuple[Lap, ...]
    ended_by: str  # "soc_limit" or "trace_miss"
    usable_energy_nominal_j: float
    recharge: Recharge
    stop_on_miss: bool
    phases: tuple[dict[str, Any], ...] = field(default_factory=tuple)

    @property
    def range_m(self) -> float:
        return float(sum(lap.distance_m for lap in self.laps))

    @property
    def battery_j(self) -> float:
        return float(sum(lap.battery_j for lap in self.laps))

    @property
    def first_miss(self) -> Lap | None:
        return next((lap for lap in self.laps if lap.first_miss_time_s is not None), None)

    def summary(self) -> dict[str, Any]:
        rng = self.range_m
        km = rng / 1000.0
        last = self.laps[-1]
        miss = self.first_miss
        wall = self.recharge.ac_energy_j
        return {
            "vehicle": self.vehicle,
            "cycle": self.cycle,
            "cycle_distance_m": self.cycle_distance_m,
            "ended_by": self.ended_by,
            "stop_on_miss": self.stop_on_miss,
            "laps": len(self.laps) - 1 + last.fraction,
            "laps_completed": sum(1 for lap in self.laps if lap.fraction >= 1.0),
            "end_lap": last.lap,
            "end_time_in_lap_s": last.duration_s,
            "range_m": rng,
            "range_km": km,
            "range_mi": rng / M_PER_MI,
            "duration_s": float(sum(lap.duration_s for lap in self.laps)),
            "soc_start": self.soc_start,
            "soc_end": last.soc_end,
            "soc_min": self.soc_min,
            "usable_energy_j": float(sum(lap.stored_j for lap in self.laps)),
            "usable_energy_nominal_j": self.usable_energy_nominal_j,
            "battery_j": self.battery_j,
            "battery_terminal_j": float(sum(lap.battery_terminal_j for lap in self.laps)),
            "electric_wh_per_km": self.battery_j / 3600.0 / km if km > 0 else 0.0,
            "wall_energy_j": wall,
            "wall_wh_per_km": wall / 3600.0 / km if km > 0 else 0.0,
            "recharge": self.recharge.as_dict(),
            "first_miss_lap": miss.lap if miss else None,
            "first_miss_time_s": miss.first_miss_time_s if miss else None,
            "first_miss_limit": miss.first_miss_limit if miss else None,
            "trace_miss_s": float(sum(lap.trace_miss_s for lap in self.laps)),
            "lap_results": [lap.as_dict() for lap in self.laps],
            "phases": list(self.phases),
        }


def _miss_mask(limits) -> tuple[NDArray[np.bool_], NDArray[np.intp], tuple[str, ...]]:
    """Trace misses other than the SOC limit; index of the first violated kept limit per interval."""
    keep = [i for i, n in enumerate(limits.names) if n != SOC_LIMIT]
    masks = np.asarray(limits.masks)[keep]
    missed = masks.any(axis=0)
    return missed, np.argmax(masks, axis=0), tuple(limits.names[i] for i in keep)


def run_range(vehicle: Vehicle | str, cycle: str | Cycle = "udds", *, stop_on_miss: bool = False,
              max_laps: int = 1000, charger_efficiency: float | None = None) -> RangeResult:
    """Range test of ``vehicle`` on ``cycle`` (see the module docstring)."""
    veh = load_vehicle(vehicle)
    if veh.battery is None:
        raise VehicleError(f"vehicle '{veh.name}' has no battery: a range test needs a battery-electric vehicle",
                           file=veh.source, fix="give a vehicle with a [battery], e.g. compact_bev")
    if not registry.of(veh).battery_only:
        raise VehicleError(f"vehicle '{veh.name}' is a {veh.powertrain}: a range test covers battery-electric "
                           "vehicles (an engine keeps this battery charged)", file=veh.source,
                           fix="give a 'bev' vehicle, e.g. compact_bev")
    if max_laps < 1:
        raise OptionError(f"max_laps must be >= 1 (got {max_laps})", fix="give a positive number of laps")
    cyc = range_cycle(cycle)
    bat = veh.battery
    soc_max, soc_min = float(bat.soc_max), float(bat.soc_min)
    charger = charger_params(veh, charger_efficiency)
    labels = interval_phases(cyc) if has_phases(cyc) else None
    names = phase_order(labels) if labels is not None else []
    ph_dist = dict.fromkeys(names, 0.0)
    ph_batt = dict.fromkeys(names, 0.0)
    laps: list[Lap] = []
    soc = soc_max
    ended_by = None
    # the laps run with the pack's lower SOC limit opened: the test ends at soc_min itself, inside
    # the interval that crosses it (qsim.battery.limits would stop the pack there and leave no
    # crossing to interpolate)
    from dataclasses import replace

    lap_veh = replace(veh, battery=replace(bat, soc_min=-np.inf))
    for n in range(1, max_laps + 1):
        res = simulate(lap_veh, cyc, soc_init=soc)
        fl = res.flows
        b, iv = fl.battery, fl.intervals
        soc_end = np.asarray(b.soc, dtype=float)
        if soc_end.ndim != 1:
            raise OptionError("a range test takes one vehicle, not design variants",
                              fix="give scalar vehicle parameters")
        dt = np.asarray(iv.dt_s, dtype=float)
        soc_before = np.concatenate([[soc], soc_end[:-1]])
        missed, first_limit, limit_names = _miss_mask(fl.limits)
        below = np.flatnonzero(soc_end <= soc_min)
        c = int(below[0]) if below.size else None
        misses = np.flatnonzero(missed[: (c + 1) if c is not None else None])
        m = int(misses[0]) if misses.size else None
        w = np.ones_like(dt)  # share of each interval driven
        if stop_on_miss and m is not None:
            w[m:] = 0.0
            ended_by = "trace_miss"
        elif c is not None:
            w[c] = (soc_before[c] - soc_min) / (soc_before[c] - soc_end[c])
            w[c + 1:] = 0.0
            ended_by = "soc_limit"
        wdt = w * dt
        counted = w > 0
        t0 = float(res.prescribed.time_s[0])
        lap = Lap(
            lap=n, fraction=float(np.sum(wdt) / np.sum(dt)),
            distance_m=float(np.sum(iv.speed_mps * wdt)), duration_s=float(np.sum(wdt)),
            battery_j=float(np.sum(b.chemical_power_w * wdt)),
            battery_terminal_j=float(np.sum(b.terminal_power_w * wdt)),
            stored_j=float(np.sum(b.stored_power_w * wdt)),
            soc_start=soc,
            soc_end=soc_min if ended_by == "soc_limit" else (float(soc_before[m]) if ended_by else float(soc_end[-1])),
            trace_miss_s=float(np.sum(np.where(missed & counted, dt, 0.0))),
            first_miss_time_s=float(iv.time_s[m] - dt[m] - t0) if m is not None else None,
            first_miss_limit=limit_names[int(first_limit[m])] if m is not None else None)
        laps.append(lap)
        if labels is not None:
            for name in names:
                sel = labels == name
                ph_dist[name] += float(np.sum(np.where(sel, iv.speed_mps * wdt, 0.0)))
                ph_batt[name] += float(np.sum(np.where(sel, b.chemical_power_w * wdt, 0.0)))
        if ended_by:
            break
        drop = soc - lap.soc_end
        if drop <= 1e-12:
            raise OptionError(f"{veh.name} does not deplete its battery on {cyc.name} (SOC {soc:.4f} → "
                              f"{lap.soc_end:.4f} over a lap): its range is unbounded",
                              fix="use a cycle on which the vehicle consumes energy")
        if n == 1 and (soc_max - soc_min) / drop > max_laps + 1:
            raise OptionError(f"about {(soc_max - soc_min) / drop:.0f} laps of {cyc.name} needed, more than "
                              f"max_laps = {max_laps}", fix="raise --max-laps")
        soc = lap.soc_end
    else:
        raise OptionError(f"the battery is not empty after {max_laps} laps of {cyc.name}", fix="raise --max-laps")
    rc = recharge(bat, charger, laps[-1].soc_end, soc_max)
    phases = tuple({"phase": k, "distance_m": ph_dist[k], "battery_j": ph_batt[k],
                    "electric_wh_per_km": ph_batt[k] / 3.6 / ph_dist[k] if ph_dist[k] > 0 else 0.0}
                   for k in names)
    return RangeResult(vehicle=veh.name, cycle=cyc.name, cycle_distance_m=cyc.distance_m, soc_start=soc_max,
                       soc_min=soc_min, laps=tuple(laps), ended_by=ended_by,
                       usable_energy_nominal_j=float(veh.derived.get("battery_usable_energy_j",
                                                                     bat.stored_energy_j(soc_min, soc_max))),
                       recharge=rc, stop_on_miss=stop_on_miss, phases=phases)
