"""Recorded trips: from time-stamped GPS fixes (or a logged speed trace) to a 1 Hz qsim cycle.

Pure functions over numpy arrays; the signal steps (geometry, speed, grade, heading, jumps, gaps)
are in :mod:`qsim.io.trip_signals`, reading and writing files is in :mod:`qsim.io.trip_io`.
The pipeline of :func:`build_trip` is, in this order:

1. **Invalid rows** (no time, no fix: NaN, latitude outside ±90°, longitude outside ±180°, or the
   "null island" 0°/0° many receivers write without a fix) are dropped and counted.
2. **Time must not go backwards** (a :class:`TripError` names the first such point).
3. **Duplicate timestamps** (Δt = 0): the first fix of the second is kept, the others dropped.
4. **GPS jumps**: fixes whose implied speed from the last accepted fix exceeds ``max_speed_mps``
   are removed (see :func:`find_jumps`). A logged speed above it (or below 0) is treated the same.
   The hole left is bridged by the resampling (step 6) unless it is longer than ``gap_s``.
5. **Gaps**: where consecutive fixes are more than ``gap_s`` apart the trip is split into valid
   segments; nothing is interpolated inside a gap (see :func:`split_segments`).
6. **Resampling to 1 Hz** inside each segment, on the grid ``t₀ + k`` s (``t₀`` = the first valid
   fix), by linear interpolation in time of every channel (latitude, longitude, altitude, speed …).
   Altitude, grade, heading or curvature missing at some points (NaN) are first interpolated in
   time from the points that have them (reported in the notes).
7. **Speed** from positions: ``vₖ = (dₖ₋₁ + dₖ) / (tₖ₊₁ − tₖ₋₁)`` (central difference of the great-circle
   path length, one-sided at the ends), then a centered moving average over ``smooth_s`` seconds;
   it is set to 0 below ``min_speed_mps`` and where the vehicle is at rest (:func:`at_rest`: GPS
   jitter at standstill is not driving). A logged speed passes through unchanged.
8. **Distance**: the trapezoid integral of the speed, ``sₖ = Σ ½(vᵢ + vᵢ₋₁)·Δtᵢ`` (the same
   integral qsim's cycle discretisation uses).
9. **Grade** from altitude over distance with a distance-based window (:func:`grade_from_elevation`),
   clipped to ``±max_grade``.
10. **Heading and curvature** from the directions of chords spanning ``smooth_s``
    (:func:`heading_and_curvature`): ``κ = ψ̇ / v`` (yaw rate over speed), 0 at standstill, clipped
    to ``±max_curvature_1pm``.

Conventions: ``heading_rad`` is the ENU / ISO 8855 yaw angle, counter-clockwise from east
(0 = east, π/2 = north), unwrapped so it is continuous within a segment; ``curvature_1pm`` is
positive in left turns. Distances are horizontal (on the sphere of radius
:data:`qsim.io.trip_signals.EARTH_RADIUS_M`); ``grade`` is rise over run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.core.errors import QsimError
from qsim.io.trip_signals import (
    F64,
    SPHERE_NOTE,
    at_rest,
    distance_from_speed,
    ellipsoidal,
    find_jumps,
    geodesic_m,
    grade_from_elevation,
    half_width_samples,
    heading_and_curvature,
    moving_average,
    speed_from_positions,
    split_segments,
    valid_fix,
)


class TripError(QsimError):
    """A recorded trip cannot be turned into a cycle."""


@dataclass(frozen=True)
class TripOptions:
    """Cleaning and smoothing settings of :func:`build_trip` (defaults are the CLI defaults)."""

    smooth_s: float = 5.0  # centered moving-average window for speed and positions (heading)
    grade_window_m: float = 200.0  # distance window of the elevation smoothing
    max_grade: float = 0.3  # |grade| is clipped to this (rise over run)
    max_speed_mps: float = 70.0  # implied speeds above this are GPS jumps
    gap_s: float = 5.0  # a time step longer than this splits the trip
    min_speed_mps: float = 0.3  # below this the vehicle is at rest (speed 0, curvature 0)
    max_curvature_1pm: float = 0.2  # |curvature| is clipped to this (5 m turning radius)

    def __post_init__(self) -> None:
        # (value, lowest, lowest allowed itself, highest): the highest keep the arithmetic finite
        # (a grade window of 1e308 m overflowed) and are far beyond any sensible setting
        limits = {
            "smooth_s": (self.smooth_s, 0.0, True, 3600.0),
            "grade_window_m": (self.grade_window_m, 0.0, True, 100_000.0),
            "max_grade": (self.max_grade, 0.0, False, 10.0),
            "max_speed_mps": (self.max_speed_mps, 0.0, False, 150.0),
            "gap_s": (self.gap_s, 1.0, True, 86_400.0),
            "min_speed_mps": (self.min_speed_mps, 0.0, True, 10.0),
            "max_curvature_1pm": (self.max_curvature_1pm, 0.0, False, 10.0),
        }
        for name, (value, low, inclusive, high) in limits.items():
            ok = math.isfinite(value) and (value >= low if inclusive else value > low)
            if not ok:
                sign = ">=" if inclusive else ">"
                raise TripError(f"option {name} must be {sign} {low:g} (got {value:g})",
                                fix=f"give a finite {name} {sign} {low:g}")
            if value > high:
                raise TripError(f"option {name} must be <= {high:g} (got {value:g})",
                                fix=f"give {name} in {low:g} … {high:g}")


@dataclass(frozen=True)
class Gap:
    """A stretch without fixes longer than ``gap_s``; no output samples lie inside it."""

    start_s: float  # time of the last fix before the gap (s since the first valid fix)
    end_s: float  # time of the first fix after it
    point: int  # 1-based number (in the input) of the first fix after the gap
    distance_m: float | None  # straight (great-circle) distance across the gap; None without positions

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class TripReport:
    """What cleaning removed, split or clipped; times are seconds since the first valid fix."""

    source: str  # "positions" (speed from GPS) or "speed" (logged speed)
    n_points: int  # input points
    n_invalid: int  # without time or without a valid fix
    duplicate_times_s: tuple[float, ...]  # dropped points repeating the previous timestamp
    jump_times_s: tuple[float, ...]  # points removed as GPS jumps / implausible speeds
    gaps: tuple[Gap, ...]
    n_segments: int  # valid segments resampled
    n_short_segments: int  # segments too short for two 1 Hz samples (dropped)
    n_grade_clipped: int
    n_curvature_clipped: int
    n_samples: int  # output samples
    notes: tuple[str, ...] = ()

    @property
    def n_duplicates(self) -> int:
        return len(self.duplicate_times_s)

    @property
    def n_jumps(self) -> int:
        return len(self.jump_times_s)


@dataclass(frozen=True)
class Trip:
    """A cleaned trip sampled at 1 Hz inside its valid segments (arrays are read-only).

    ``time_s`` is strictly increasing with steps of 1 s, except across a reported gap.
    Channels that could not be derived and were not given are ``None``.
    """

    time_s: F64
    speed_mps: F64
    distance_m: F64
    grade: F64 | None
    elevation_m: F64 | None
    heading_rad: F64 | None
    curvature_1pm: F64 | None
    report: TripReport = field(repr=False)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])


# --------------------------------------------------------------------------------------------
# The pipeline


def _as_channel(name: str, x: ArrayLike | None, n: int) -> F64 | None:
    if x is None:
        return None
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}; expected ({n},) like time_s")
    return a


def _resample_segment(t: F64, channels: dict[str, F64], t_grid: F64) -> dict[str, F64]:
    """Linear interpolation in time of every channel onto ``t_grid`` (inside ``[t₀, t_end]``)."""
    return {name: np.interp(t_grid, t, x) for name, x in channels.items()}


def _segment(t_grid: F64, ch: dict[str, F64], o: TripOptions) -> dict[str, F64]:
    """Speed, distance, grade, elevation, heading, curvature of one resampled segment."""
    has_pos = "lat" in ch
    out: dict[str, F64] = {}
    h = half_width_samples(o.smooth_s, 1.0)
    if "speed" in ch:
        v = ch["speed"]
    else:
        v = moving_average(speed_from_positions(t_grid, ch["lat"], ch["lon"]), h)
        v[(v < o.min_speed_mps) | at_rest(t_grid, ch["lat"], ch["lon"], o.min_speed_mps, h)] = 0.0
    out["speed"] = v
    out["distance"] = distance_from_speed(t_grid, v)
    if "elevation" in ch:
        out["grade"], out["elevation"] = grade_from_elevation(out["distance"], ch["elevation"],
                                                              o.grade_window_m)
    if "grade" in ch:
        out["grade"] = ch["grade"]
    if has_pos:
        out["heading"], out["curvature"] = heading_and_curvature(t_grid, ch["lat"], ch["lon"], v,
                                                                 o.min_speed_mps, h)
    else:
        for name in ("heading", "curvature"):
            if name in ch:
                out[name] = ch[name]
        if "curvature" in out:
            out["curvature"] = np.where(v < o.min_speed_mps, 0.0, out["curvature"])
    return out


def _frozen(x: F64 | None) -> F64 | None:
    if x is not None:
        x.setflags(write=False)
    return x


def _clean(t_all: F64, channels: dict[str, F64],
           o: TripOptions) -> tuple[NDArray[np.intp], float, int, tuple[float, ...], tuple[float, ...]]:
    """Steps 1–4 of :func:`build_trip`: indices of the points kept, and what was dropped.

    Returns ``(kept, t0, n_invalid, duplicate_times_s, jump_times_s)``; ``t0`` is the time of the
    first valid point, from which the reported times count.
    """
    has_pos = "lat" in channels
    n = t_all.size
    # 1. invalid rows
    valid = np.isfinite(t_all)
    if has_pos:
        valid &= valid_fix(channels["lat"], channels["lon"])
    if "speed" in channels:
        valid &= np.isfinite(channels["speed"])
    n_invalid = int(n - np.count_nonzero(valid))
    if not np.any(valid):
        what = "no valid GPS fix" if has_pos else "no valid speed sample"
        raise TripError(f"{what} in {n} point(s)",
                        fix="give time stamps and latitude/longitude in degrees (NaN or 0/0 means no fix)"
                        if has_pos else "give time stamps and finite speeds")
    idx = np.flatnonzero(valid)
    t = t_all[idx]
    t0 = float(t[0])

    # 2. time order
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        k = int(back[0]) + 1
        raise TripError(f"time goes backwards at point {idx[k] + 1} ({t[k] - t0:g} s after the first fix,"
                        f" previous {t[k - 1] - t0:g} s)",
                        fix="sort the points by time or fix the time stamps")
    if idx.size < 2:
        raise TripError("only 1 valid point; a trip needs at least 2",
                        fix="give a longer track (at least two fixes with different times)")

    # 3. duplicate timestamps: keep the first
    dup = np.concatenate(([False], np.diff(t) == 0.0))
    duplicate_times = tuple(float(x) for x in t[dup] - t0)
    idx = idx[~dup]

    # 4. jumps / implausible logged speeds
    t = t_all[idx]
    if has_pos:
        jump = find_jumps(t, channels["lat"][idx], channels["lon"][idx], o.max_speed_mps)
    else:
        sp = channels["speed"][idx]
        jump = (sp > o.max_speed_mps) | (sp < 0.0)
    n_jump = int(np.count_nonzero(jump))
    if 2 * n_jump > idx.size or idx.size - n_jump < 2:
        raise TripError(f"impossible speeds: {n_jump} of {idx.size} points imply more than"
                        f" {o.max_speed_mps:g} m/s",
                        fix="check that time is in seconds and positions in degrees, or raise max_speed_mps")
    return idx[~jump], t0, n_invalid, duplicate_times, tuple(float(x) for x in t[jump] - t0)


def _fill_missing(channels: dict[str, F64], t_all: F64, idx: NDArray[np.intp]) -> list[str]:
    """Interpolate optional channels (altitude, grade, heading, curvature) in time where they are NaN
    at kept points (a GPX point without ``<ele>``); drop a channel missing everywhere. Returns notes."""
    notes = []
    for name in ("elevation", "grade", "heading", "curvature"):
        if name not in channels:
            continue
        x = channels[name][idx]
        finite = np.isfinite(x)
        if not np.any(finite):
            del channels[name]
            notes.append(f"{name} is missing at every point: ignored")
        elif not np.all(finite):
            filled = channels[name].copy()
            filled[idx] = np.interp(t_all[idx], t_all[idx][finite], x[finite])
            channels[name] = filled
            notes.append(f"{name} missing at {np.count_nonzero(~finite)} point(s): interpolated in time")
    return notes


def build_trip(time_s: ArrayLike, *, lat_deg: ArrayLike | None = None, lon_deg: ArrayLike | None = None,
               elevation_m: ArrayLike | None = None, speed_mps: ArrayLike | None = None,
               grade: ArrayLike | None = None, heading_rad: ArrayLike | None = None,
               curvature_1pm: ArrayLike | None = None,
               options: TripOptions | None = None) -> Trip:
    """Clean, split, resample and differentiate a recorded trip (see the module docstring).

    ``time_s`` is in seconds on any origin. Give positions (``lat_deg`` and ``lon_deg``), a logged
    ``speed_mps``, or both; where both are given the logged speed is used and the positions give
    heading and curvature. ``grade``, if given, is used (clipped) instead of the grade from
    ``elevation_m``; ``heading_rad`` and ``curvature_1pm`` are accepted only without positions (then
    resampled and passed through). Missing samples are NaN. Raises :class:`TripError` (without a
    file name; the reader adds it) when no usable trip remains.
    """
    o = options or TripOptions()
    t_all = np.asarray(time_s, dtype=float)
    if t_all.ndim != 1:
        raise ValueError("time_s must be one-dimensional")
    n = t_all.size
    if (lat_deg is None) != (lon_deg is None):
        raise ValueError("give both lat_deg and lon_deg, or neither")
    has_pos = lat_deg is not None
    if has_pos and (heading_rad is not None or curvature_1pm is not None):
        raise ValueError("heading_rad and curvature_1pm are derived from positions; give them only without")
    given = {"lat": lat_deg, "lon": lon_deg, "elevation": elevation_m, "speed": speed_mps,
             "grade": grade, "heading": heading_rad, "curvature": curvature_1pm}
    channels = {k: a for k, x in given.items() if (a := _as_channel(k, x, n)) is not None}
    if n == 0:
        raise TripError("no data points", fix="give a track with time stamps and positions")
    if not has_pos and "speed" not in channels:
        raise TripError("no positions and no speed",
                        fix="give latitude and longitude, or a logged speed (speed_mps or speed_kmh)")

    idx, t0, n_invalid, duplicate_times, jump_times = _clean(t_all, channels, o)
    t = t_all[idx] - t0
    notes = _fill_missing(channels, t_all, idx)
    if has_pos and not ellipsoidal():
        notes.append(SPHERE_NOTE)

    # 5.–10. per valid segment
    gaps: list[Gap] = []
    pieces: list[tuple[F64, dict[str, F64]]] = []
    n_short = 0
    for seg in split_segments(t, o.gap_s):
        if seg.start > 0:
            a, b = idx[seg.start - 1], idx[seg.start]
            dist = (float(geodesic_m(channels["lat"][a], channels["lon"][a], channels["lat"][b],
                                      channels["lon"][b])) if has_pos else None)
            gaps.append(Gap(start_s=float(t[seg.start - 1]), end_s=float(t[seg.start]), point=int(b) + 1,
                            distance_m=dist))
        ts = t[seg]
        grid = np.arange(math.ceil(ts[0] - 1e-9), math.floor(ts[-1] + 1e-9) + 1, dtype=float)
        if grid.size < 2:
            n_short += 1
            continue
        seg_ch = {k: x[idx[seg]] for k, x in channels.items()}
        if has_pos:
            seg_ch["lon"] = np.unwrap(seg_ch["lon"], period=360.0)
        pieces.append((grid, _segment(grid, _resample_segment(ts, seg_ch, grid), o)))
    if not pieces:
        raise TripError(f"no stretch of at least 1 s without gaps longer than {o.gap_s:g} s",
                        fix="give a denser track or raise gap_s")

    time_out = np.concatenate([g for g, _ in pieces])
    speed = np.concatenate([p["speed"] for _, p in pieces])
    # distance continues across a gap by the same trapezoid qsim integrates there
    distance = distance_from_speed(time_out, speed)

    def joined(name: str) -> F64 | None:
        return np.concatenate([p[name] for _, p in pieces]) if name in pieces[0][1] else None

    grade_out, elevation, heading, curvature = (joined(k) for k in ("grade", "elevation", "heading",
                                                                     "curvature"))
    n_grade_clipped = n_curv_clipped = 0
    if grade_out is not None:
        n_grade_clipped = int(np.count_nonzero(np.abs(grade_out) > o.max_grade))
        grade_out = np.clip(grade_out, -o.max_grade, o.max_grade)
    if curvature is not None:
        n_curv_clipped = int(np.count_nonzero(np.abs(curvature) > o.max_curvature_1pm))
        curvature = np.clip(curvature, -o.max_curvature_1pm, o.max_curvature_1pm)

    if grade_out is None:
        notes.append("no altitude or grade: no grade column (qsim assumes a flat road)")
    if has_pos and "speed" in channels:
        notes.append("speed from the logged speed column; positions give heading and curvature")
    report = TripReport(
        source="speed" if "speed" in channels else "positions", n_points=n, n_invalid=n_invalid,
        duplicate_times_s=duplicate_times, jump_times_s=jump_times, gaps=tuple(gaps),
        n_segments=len(pieces), n_short_segments=n_short, n_grade_clipped=n_grade_clipped,
        n_curvature_clipped=n_curv_clipped, n_samples=int(time_out.size), notes=tuple(notes))
    return Trip(time_s=_frozen(time_out), speed_mps=_frozen(speed), distance_m=_frozen(distance),
                grade=_frozen(grade_out), elevation_m=_frozen(elevation), heading_rad=_frozen(heading),
                curvature_1pm=_frozen(curvature), report=report)
