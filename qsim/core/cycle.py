"""Drive cycles: reading, validation, concatenation and the quasi-static discretisation.

A cycle is a sampled speed trace. ``T`` samples give ``T - 1`` intervals; each interval is evaluated
at its average operating point (see :func:`discretise`):

* speed ``v̄ₖ = (vₖ + vₖ₋₁) / 2`` (aerodynamic drag uses ``v̄²``),
* acceleration ``aₖ = (vₖ - vₖ₋₁) / Δtₖ``,
* grade and wind averaged over the interval (mean of the two samples),
* the prescribed gear of sample ``k`` (the interval's end).

With this choice ``Σ m·aₖ·v̄ₖ·Δtₖ = ½m(v_T² - v_0²)`` exactly, so the kinetic-energy line of the
energy audit is exact for any time step.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from qsim.core.errors import CycleError, QsimError
from qsim.io.csv_table import CsvTable, read_csv_table
from qsim.io.resources import resolve

F64 = NDArray[np.float64]

SPEED_COLUMNS = {"speed_mps": 1.0, "speed_kmh": 1.0 / 3.6, "speed_kph": 1.0 / 3.6, "speed_mph": 0.44704}
TRACK_SUFFIXES = (".gpx", ".tcx", ".fit")  # recorded GPS tracks: `qsim trip import` makes cycles of them
GRADE_COLUMNS = ("grade", "grade_pct", "grade_rad", "elevation_m")
KNOWN_COLUMNS = {"time_s", *SPEED_COLUMNS, *GRADE_COLUMNS, "gear", "wind_mps", "phase"}


@dataclass(frozen=True)
class Cycle:
    """A validated, sampled drive cycle (all arrays have one value per sample)."""

    name: str
    time_s: F64
    speed_mps: F64
    grade: F64 | None = None  # rise over run (tan θ) per sample
    elevation_m: F64 | None = None
    wind_mps: F64 | None = None  # head wind positive
    gear: NDArray[np.int64] | None = None  # prescribed gear, 0 = neutral
    source: str = ""
    sha256: str = ""
    phase: tuple[str, ...] | None = None  # phase label per sample, if given
    extra: dict[str, F64] = field(default_factory=dict)  # further numeric columns (e.g. curvature_1pm)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @functools.cached_property
    def distance_m(self) -> float:
        """Trapezoid integral of the speed trace (computed once: a cycle is immutable)."""
        return float(np.sum(0.5 * (self.speed_mps[1:] + self.speed_mps[:-1]) * np.diff(self.time_s)))

    def stats(self) -> dict[str, float | int | str]:
        """Name, duration, distance, max and mean speed, number of stops."""
        v = self.speed_mps
        moving = v > 0.0
        # a stop: the vehicle comes to rest after moving (samples at rest after motion)
        stops = int(np.count_nonzero(moving[:-1] & ~moving[1:]))
        return {
            "name": self.name,
            "duration_s": self.duration_s,
            "distance_m": self.distance_m,
            "max_speed_mps": float(v.max()),
            "mean_speed_mps": self.distance_m / self.duration_s if self.duration_s > 0 else 0.0,
            "stops": stops,
        }


@dataclass(frozen=True)
class Intervals:
    """The quasi-static operating points of a cycle: one value per interval (time on the last axis)."""

    time_s: F64  # time at the end of the interval
    dt_s: F64
    speed_mps: F64  # mean speed
    accel_mps2: F64
    grade_rad: F64
    wind_mps: F64
    gear: NDArray[np.int64] | None  # prescribed gear of the interval's end sample
    extra: dict[str, F64] = field(default_factory=dict)  # further cycle columns, per-interval means

    @property
    def n(self) -> int:
        n: int = self.dt_s.shape[-1]
        return n


def discretise(cycle: Cycle) -> Intervals:
    """Average operating point of each interval (see the module docstring)."""
    t, v = cycle.time_s, cycle.speed_mps
    dt = t[1:] - t[:-1]  # (np.diff, without its fixed overhead)
    v_mean = 0.5 * (v[1:] + v[:-1])
    accel = (v[1:] - v[:-1]) / dt
    if cycle.elevation_m is not None:
        grade_rad = _grade_from_elevation(cycle.elevation_m, v_mean * dt)
    elif cycle.grade is not None:
        g = cycle.grade
        grade_rad = np.arctan(0.5 * (g[1:] + g[:-1]))
    else:
        grade_rad = np.zeros_like(dt)
    if cycle.wind_mps is not None:
        w = cycle.wind_mps
        wind = 0.5 * (w[1:] + w[:-1])
    else:
        wind = np.zeros_like(dt)
    gear = cycle.gear[1:] if cycle.gear is not None else None
    extra = {k: 0.5 * (x[1:] + x[:-1]) for k, x in cycle.extra.items()}  # e.g. curvature_1pm, ambient_temp_c
    return Intervals(time_s=t[1:], dt_s=dt, speed_mps=v_mean, accel_mps2=accel,
                     grade_rad=grade_rad, wind_mps=wind, gear=gear, extra=extra)


def _grade_from_elevation(elevation_m: F64, distance_m: F64) -> F64:
    """Grade angle per interval from the elevation change over the travelled distance.

    ``θₖ = asin(Δhₖ/Δsₖ)`` with ``Δs = v̄·Δt`` the distance travelled along the road (the speed trace
    is along the road), so the grade line ``Σ m·g·sin θ·Δs`` is exactly ``m·g·Δh``; a rise larger than
    the distance (noisy altitude) is clipped to ±90°. Intervals at standstill (Δs = 0) keep the last
    grade (the first one, if the cycle starts at rest, takes the first grade of a moving interval).
    """
    dh = np.diff(elevation_m)
    moving = distance_m > 0.0
    theta = np.zeros_like(distance_m)
    theta[moving] = np.arcsin(np.clip(dh[moving] / distance_m[moving], -1.0, 1.0))
    if not moving.any():
        return theta
    idx = np.where(moving, np.arange(theta.size), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(moving))
    idx[:first] = first
    return theta[idx]


# --------------------------------------------------------------------------------------------
# Reading


def _file_hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


#: The ranges a cycle's columns must lie in: beyond them a trace is a mistake (a unit, a typo), not a
#: drive, and its numbers would overflow or mislead (a speed of 3e8 m/s "ran" with an energy balance
#: off by 5e8 J). 150 m/s = 540 km/h.
MAX_SPEED_MPS = 150.0
MAX_WIND_MPS = 100.0
MAX_GRADE = 1.0  # rise over run: a 100 % (45°) slope
MAX_ELEVATION_M = 10_000.0
MAX_TIME_S = 1e9
MAX_GEAR = 32


def _within(table: CsvTable, column: str, x: F64, limit: float, unit: str) -> None:
    far = np.flatnonzero(np.abs(x) > limit)
    if far.size:
        k = int(far[0])
        raise table.fail(k, column, f"{x[k]:g} is beyond ±{limit:g}{' ' + unit if unit else ''}",
                         f"give values in -{limit:g} … {limit:g}")


def read_cycle_csv(path: str | Path, name: str | None = None) -> Cycle:
    """Read and validate a cycle CSV (see the README for the accepted columns)."""
    path = Path(path)
    label = str(path)
    if path.suffix.lower() in TRACK_SUFFIXES:
        raise CycleError(f"a recorded {path.suffix.lower()[1:].upper()} track, not a cycle CSV", file=label,
                         fix=f"convert it first: qsim trip import {path} -o {path.stem}.csv")
    table = read_csv_table(path, CycleError, "time_s,speed_mps")
    header, n_rows, cols, raw = table.header, table.n_rows, table.columns, table.raw
    if "time_s" not in cols:
        hint = "a column time_s is required"
        raise CycleError("no time_s column", file=label, fix=hint + f"; the header is {','.join(header)}")
    speed_cols = [c for c in SPEED_COLUMNS if c in cols]
    if not speed_cols:
        raise CycleError("no speed column", file=label,
                         fix="give exactly one of speed_mps, speed_kmh (or speed_kph), speed_mph")
    if len(speed_cols) > 1:
        raise CycleError(f"two speed columns ({', '.join(speed_cols)})", file=label,
                         fix="keep exactly one of speed_mps, speed_kmh, speed_mph")
    grade_cols = [c for c in GRADE_COLUMNS if c in cols]
    if len(grade_cols) > 1:
        raise CycleError(f"two grade columns ({', '.join(grade_cols)})", file=label,
                         fix="keep one of grade, grade_pct, grade_rad, elevation_m")
    if n_rows < 2:
        raise CycleError(f"{n_rows} data row(s); a cycle needs at least two", file=label,
                         fix="add rows: T samples make T-1 intervals")
    column = table.numbers

    t = column("time_s")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise table.fail(k, "time_s", f"time {t[k]:g} does not increase (previous {t[k - 1]:g})",
                         "sort the rows and remove duplicate times")
    far = np.flatnonzero(np.abs(t) > MAX_TIME_S)
    if far.size:
        raise table.fail(int(far[0]), "time_s", f"time {t[far[0]]:g} s is beyond ±{MAX_TIME_S:g} s",
                         "give times in seconds from the cycle's start")
    sc = speed_cols[0]
    v = column(sc) * SPEED_COLUMNS[sc]
    neg = np.flatnonzero(v < 0)
    if neg.size:
        k = int(neg[0])
        raise table.fail(k, sc, f"negative speed {v[k] / SPEED_COLUMNS[sc]:g}",
                         "speeds must be >= 0 (qsim models forward driving)")
    fast = np.flatnonzero(v > MAX_SPEED_MPS)
    if fast.size:
        k = int(fast[0])
        raise table.fail(k, sc, f"speed {v[k] / SPEED_COLUMNS[sc]:g} is above {MAX_SPEED_MPS / SPEED_COLUMNS[sc]:g} "
                         f"({MAX_SPEED_MPS:g} m/s)", f"give speeds in 0 … {MAX_SPEED_MPS / SPEED_COLUMNS[sc]:g} "
                         f"{sc.removeprefix('speed_')}")
    grade = elevation = None
    if grade_cols:
        gc = grade_cols[0]
        g = column(gc)
        if gc == "elevation_m":
            elevation = g
        elif gc == "grade_pct":
            grade = g / 100.0
        elif gc == "grade_rad":
            if np.any(np.abs(g) >= math.pi / 2):
                raise CycleError("column grade_rad: |grade| must be below π/2", file=label,
                                 fix="give the road angle in radians")
            grade = np.tan(g)
        else:
            grade = g
        _within(table, gc, g, MAX_ELEVATION_M if gc == "elevation_m" else 100.0 * MAX_GRADE if gc == "grade_pct"
                else MAX_GRADE, "m" if gc == "elevation_m" else "%" if gc == "grade_pct" else "")
    wind = column("wind_mps") if "wind_mps" in cols else None
    if wind is not None:
        _within(table, "wind_mps", wind, MAX_WIND_MPS, "m/s")
    gear = None
    if "gear" in cols:
        gf = column("gear")
        if np.any(gf < 0) or np.any(gf != np.round(gf)) or np.any(gf > MAX_GEAR):
            k = int(np.flatnonzero((gf < 0) | (gf != np.round(gf)) | (gf > MAX_GEAR))[0])
            raise table.fail(k, "gear", f"{gf[k]:g} is not a gear number",
                             f"give whole numbers 0 … {MAX_GEAR}: 0 = neutral, 1 = first gear, …")
        gear = gf.astype(np.int64)
    phase = None
    if "phase" in cols:
        phase = table.text("phase")
    extra = {}
    for h in header:
        if h not in KNOWN_COLUMNS:
            try:
                extra[h] = column(h)
            except CycleError:
                continue  # non-numeric extra columns are ignored
    return Cycle(name=name or path.stem, time_s=t, speed_mps=v, grade=grade, elevation_m=elevation,
                 wind_mps=wind, gear=gear, source=label, sha256=_file_hash(raw), phase=phase, extra=extra)


def concatenate(cycles: list[Cycle]) -> Cycle:
    """Join cycles end to end; each next cycle starts one time step after the previous one ends.

    The time step is the last step of the previous cycle. Elevations are shifted to continue.
    Grade and wind present in only some parts are zero in the others; a gear column must be given
    for every part or for none. The parts' names become the joined cycle's phase labels.
    """
    if len(cycles) == 1:
        return cycles[0]
    times: list[F64] = []
    speeds: list[F64] = []
    grades: list[F64] = []
    elevs: list[F64] = []
    winds: list[F64] = []
    gears: list[NDArray[np.int64]] = []
    phases: list[str] = []
    offset = 0.0
    elev_offset = 0.0
    has_elev = any(c.elevation_m is not None for c in cycles)
    has_grade = any(c.grade is not None for c in cycles)
    has_gear = [c.gear is not None for c in cycles]
    if any(has_gear) and not all(has_gear):
        raise CycleError("cannot join cycles with and without a gear column",
                         file="+".join(c.name for c in cycles), fix="give gears for every part or none")
    for i, c in enumerate(cycles):
        if i > 0:
            prev = cycles[i - 1]
            step = float(prev.time_s[-1] - prev.time_s[-2])
            offset = times[-1][-1] + step - c.time_s[0]
        times.append(c.time_s + offset)
        speeds.append(c.speed_mps)
        if has_elev:
            if c.elevation_m is not None:
                e = c.elevation_m - c.elevation_m[0] + elev_offset
            else:
                e = np.full_like(c.time_s, elev_offset)
            elev_offset = float(e[-1])
            elevs.append(e)
        elif has_grade:
            grades.append(c.grade if c.grade is not None else np.zeros_like(c.time_s))
        winds.append(c.wind_mps if c.wind_mps is not None else np.zeros_like(c.time_s))
        if c.gear is not None:
            gears.append(c.gear)
        phases.extend(c.phase if c.phase is not None else (c.name,) * c.time_s.size)
    name = "+".join(c.name for c in cycles)
    digest = hashlib.sha256("".join(c.sha256 for c in cycles).encode()).hexdigest()
    return Cycle(name=name, time_s=np.concatenate(times), speed_mps=np.concatenate(speeds),
                 grade=np.concatenate(grades) if grades else None,
                 elevation_m=np.concatenate(elevs) if elevs else None,
                 wind_mps=np.concatenate(winds) if any(c.wind_mps is not None for c in cycles) else None,
                 gear=np.concatenate(gears) if gears else None,
                 source="+".join(c.source for c in cycles), sha256=digest, phase=tuple(phases))


def load_cycle(name_or_path: str | Path | Cycle) -> Cycle:
    """Load a cycle from a path or a bundled name; ``a+b`` joins cycles end to end."""
    if isinstance(name_or_path, Cycle):
        return name_or_path
    text = str(name_or_path)
    if not _is_file(text) and "+" in text:
        parts = [p for p in text.split("+")]
        if any(not p for p in parts):
            raise CycleError("empty part in a joined cycle name", file=text, fix="write e.g. us06+hwfet")
        return concatenate([load_cycle(p) for p in parts])
    try:
        path = resolve(text, "cycles")
    except QsimError as exc:
        raise CycleError(exc.what, file=exc.file, fix=exc.fix) from None
    return read_cycle_csv(path, name=path.stem)


def _is_file(text: str) -> bool:
    """Whether ``text`` names a file (a name too long for the file system is none)."""
    try:
        return Path(text).is_file()
    except (OSError, ValueError):
        return False


def with_speed(cycle: Cycle, speed_mps: F64) -> Cycle:
    """The same cycle with another speed trace (used by trace-miss follow mode)."""
    return replace(cycle, speed_mps=np.asarray(speed_mps, dtype=float))
