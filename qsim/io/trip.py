"""Recorded trips: from time-stamped GPS fixes (or a logged speed trace) to a 1 Hz qsim cycle.

Pure functions over numpy arrays; reading and writing files is in :mod:`qsim.io.trip_io`.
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
:data:`EARTH_RADIUS_M`); ``grade`` is rise over run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.core.errors import QsimError

F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]

EARTH_RADIUS_M = 6_371_008.8
"""Mean Earth radius (IUGG), used for the spherical distance and bearing formulas."""

GRADE_GRID_STEP_M = 1.0
"""Spacing of the distance grid on which elevation is smoothed (see :func:`grade_from_elevation`)."""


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
        limits = {
            "smooth_s": (self.smooth_s, 0.0, True),
            "grade_window_m": (self.grade_window_m, 0.0, True),
            "max_grade": (self.max_grade, 0.0, False),
            "max_speed_mps": (self.max_speed_mps, 0.0, False),
            "gap_s": (self.gap_s, 1.0, True),
            "min_speed_mps": (self.min_speed_mps, 0.0, True),
            "max_curvature_1pm": (self.max_curvature_1pm, 0.0, False),
        }
        for name, (value, low, inclusive) in limits.items():
            ok = math.isfinite(value) and (value >= low if inclusive else value > low)
            if not ok:
                sign = ">=" if inclusive else ">"
                raise TripError(f"option {name} must be {sign} {low:g} (got {value:g})",
                                fix=f"give a finite {name} {sign} {low:g}")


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
# Geometry on the sphere


def haversine_m(lat1_deg: ArrayLike, lon1_deg: ArrayLike, lat2_deg: ArrayLike,
                lon2_deg: ArrayLike) -> F64:
    """Great-circle distance between two points (haversine formula).

    ``d = 2R·asin√(sin²(Δφ/2) + cos φ₁ cos φ₂ sin²(Δλ/2))`` with latitude φ, longitude λ and
    ``R`` = :data:`EARTH_RADIUS_M`. Well conditioned for the metre-scale steps of a 1 Hz track.
    """
    p1, p2 = np.radians(lat1_deg), np.radians(lat2_deg)
    dlam = np.radians(np.asarray(lon2_deg, dtype=float) - np.asarray(lon1_deg, dtype=float))
    a = np.sin(0.5 * (p2 - p1)) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(0.5 * dlam) ** 2
    return 2.0 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


def bearing_rad(lat1_deg: ArrayLike, lon1_deg: ArrayLike, lat2_deg: ArrayLike,
                lon2_deg: ArrayLike) -> F64:
    """Direction of travel from point 1 to point 2 as an ENU yaw angle (counter-clockwise from east).

    The initial great-circle course (clockwise from north) is
    ``β = atan2(sin Δλ cos φ₂, cos φ₁ sin φ₂ − sin φ₁ cos φ₂ cos Δλ)``; the yaw is ``ψ = π/2 − β``,
    wrapped to (−π, π].
    """
    p1, p2 = np.radians(lat1_deg), np.radians(lat2_deg)
    dlam = np.radians(np.asarray(lon2_deg, dtype=float) - np.asarray(lon1_deg, dtype=float))
    east = np.sin(dlam) * np.cos(p2)
    north = np.cos(p1) * np.sin(p2) - np.sin(p1) * np.cos(p2) * np.cos(dlam)
    return np.arctan2(north, east)  # atan2(north, east) = π/2 − atan2(east, north)


# --------------------------------------------------------------------------------------------
# Signals


def moving_average(x: ArrayLike, half_width: int) -> F64:
    """Centered moving average over ``2·half_width + 1`` samples.

    ``x̄ₖ = Σ_{|j−k|≤hₖ} xⱼ / (2hₖ + 1)`` with ``hₖ = min(half_width, k, n−1−k)``: the window shrinks
    symmetrically at the ends, so end values are kept and a linear trend passes unchanged.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if half_width <= 0 or n < 3:
        return x.copy()
    k = np.arange(n)
    h = np.minimum(half_width, np.minimum(k, n - 1 - k))
    c = np.concatenate(([0.0], np.cumsum(x - x[0])))  # offset keeps the running sum small
    return (c[k + h + 1] - c[k - h]) / (2 * h + 1) + x[0]


def half_width_samples(window: float, step: float) -> int:
    """Half width (in samples) of a centered window of length ``window`` at sample spacing ``step``:
    ``⌊window / (2·step) + ½⌋``; a 5 s window at 1 Hz is 5 samples (half width 2)."""
    return int(math.floor(window / (2.0 * step) + 0.5 - 1e-9))


def speed_from_positions(time_s: ArrayLike, lat_deg: ArrayLike, lon_deg: ArrayLike) -> F64:
    """Speed at each sample from the great-circle steps ``dₖ`` between consecutive fixes.

    ``vₖ = (dₖ₋₁ + dₖ) / (tₖ₊₁ − tₖ₋₁)`` inside, ``v₀ = d₀/Δt₀`` and ``v_{n−1} = d_{n−2}/Δt_{n−2}`` at the
    ends. On a uniform grid the trapezoid integral of this speed equals the path length Σ dₖ exactly.
    """
    t = np.asarray(time_s, dtype=float)
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    d = haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
    v = np.empty(t.size)
    v[0] = d[0] / (t[1] - t[0])
    v[-1] = d[-1] / (t[-1] - t[-2])
    v[1:-1] = (d[:-1] + d[1:]) / (t[2:] - t[:-2])
    return v


def at_rest(time_s: ArrayLike, lat_deg: ArrayLike, lon_deg: ArrayLike, min_speed_mps: float,
            half_width: int) -> Mask:
    """True where the vehicle stands still: the net displacement across the window is too small.

    With ``lo = max(0, k − h)`` and ``hi = min(n − 1, k + h)`` (``h ≥ 1``), sample ``k`` is at rest when
    ``d(p_lo, p_hi) < min_speed_mps · (t_hi − t_lo)``. Position jitter of σ adds about σ√π per step to
    the path length (a false creep speed) but only about σ√2 to the net displacement, so this test
    stops jitter from turning a stop into slow driving, while a moving vehicle passes it.
    """
    t = np.asarray(time_s, dtype=float)
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    k = np.arange(t.size)
    h = max(1, half_width)
    lo, hi = np.maximum(k - h, 0), np.minimum(k + h, t.size - 1)
    return haversine_m(lat[lo], lon[lo], lat[hi], lon[hi]) < min_speed_mps * (t[hi] - t[lo])


def distance_from_speed(time_s: ArrayLike, speed_mps: ArrayLike) -> F64:
    """Travelled distance, the cumulative trapezoid integral ``sₖ = Σᵢ≤ₖ ½(vᵢ + vᵢ₋₁)(tᵢ − tᵢ₋₁)``, s₀ = 0."""
    t, v = np.asarray(time_s, dtype=float), np.asarray(speed_mps, dtype=float)
    return np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))


def grade_from_elevation(distance_m: ArrayLike, elevation_m: ArrayLike,
                         window_m: float) -> tuple[F64, F64]:
    """Smoothed elevation and grade (rise over run) from altitude over travelled distance.

    Elevation is interpolated onto a uniform distance grid (step ≤ :data:`GRADE_GRID_STEP_M`; samples
    at the same distance, i.e. at standstill, are averaged first) and smoothed there with a
    triangular window of base ``L = window_m``: two passes of the centered moving average over
    ``L/2`` (:func:`moving_average`). Its central-difference derivative is

        ``g(s) = dh̄/ds = (mean of h over [s, s + L/2] − mean over [s − L/2, s]) / (L/2)``,

    so a constant grade is reproduced exactly wherever it holds for ``L/2`` on either side, and white
    altitude noise σ at N samples per window gives a grade noise of about ``4σ / (L√N)`` (a single
    box window would leave ``√2·σ / L``: it only differences the two samples at its edges). Grade
    and smoothed elevation are interpolated back to the samples. Returns ``(grade, elevation_m)``.
    """
    s = np.asarray(distance_m, dtype=float)
    h = np.asarray(elevation_m, dtype=float)
    s_u, inverse = np.unique(s, return_inverse=True)
    h_u = np.bincount(inverse, weights=h) / np.bincount(inverse)
    if s_u.size < 2 or s_u[-1] - s_u[0] < GRADE_GRID_STEP_M:
        return np.zeros(s.size), np.full(s.size, float(np.mean(h)))
    n_grid = int(math.ceil((s_u[-1] - s_u[0]) / GRADE_GRID_STEP_M)) + 1
    s_grid, step = np.linspace(s_u[0], s_u[-1], n_grid, retstep=True)
    half = half_width_samples(0.5 * window_m, step)
    h_grid = moving_average(moving_average(np.interp(s_grid, s_u, h_u), half), half)
    g_grid = np.gradient(h_grid, step)
    return np.interp(s, s_grid, g_grid), np.interp(s, s_grid, h_grid)


def heading_and_curvature(time_s: ArrayLike, lat_deg: ArrayLike, lon_deg: ArrayLike,
                          speed_mps: ArrayLike, min_speed_mps: float,
                          half_width: int) -> tuple[F64, F64]:
    """Heading (ENU yaw, unwrapped) and signed path curvature from positions and speed.

    The direction of step ``k → k+1`` is the direction at mid-chord (mean of the :func:`bearing_rad`
    at both ends) of the chord from ``p_{k−h}`` to ``p_{k+1+h}`` (``h = min(half_width, k, n−2−k)``),
    i.e. the direction of the summed step vectors
    over the window: short jitter steps weigh little, and on a circular arc a symmetric chord points
    along the tangent at mid-step, so a steady turn passes unchanged. Where the vehicle stands
    (that chord shorter than ``min_speed_mps`` times its duration, or a mean speed below
    ``min_speed_mps``) the direction is noise: the last moving direction is held (the first one
    before any). The heading at a sample is the mean of its two adjacent steps (extrapolated at the
    ends). Curvature is yaw rate over speed,

        ``κₖ = ψ̇ₖ / vₖ``  with  ``ψ̇ₖ = (ψₖ₊½ − ψₖ₋½) / ((tₖ₊₁ − tₖ₋₁)/2)``,

    so ``∫κ ds`` over the output distance equals the heading change, and a steady turn of radius
    ``R`` gives ``κ = 1/R`` (positive to the left). Samples with ``vₖ < min_speed_mps`` get κ = 0; end
    samples copy their neighbour. The yaw is measured against local east, so along a great circle it
    drifts by the meridian convergence ``sin β·tan φ / R`` per metre (1e-7 1/m at 48°), which is left in.
    Returns ``(heading_rad, curvature_1pm)``.
    """
    t = np.asarray(time_s, dtype=float)
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    n = t.size
    k = np.arange(n - 1)
    h = np.minimum(half_width, np.minimum(k, n - 2 - k))
    lo, hi = k - h, k + 1 + h
    chord = haversine_m(lat[lo], lon[lo], lat[hi], lon[hi])
    moved = (chord >= min_speed_mps * (t[hi] - t[lo])) & (0.5 * (v[:-1] + v[1:]) >= min_speed_mps)
    if not np.any(moved):
        return np.zeros(n), np.zeros(n)
    idx = np.where(moved, k, 0)
    np.maximum.accumulate(idx, out=idx)
    idx[: int(np.argmax(moved))] = int(np.argmax(moved))
    forward = bearing_rad(lat[lo], lon[lo], lat[hi], lon[hi])  # course at the chord's start
    arrival = bearing_rad(lat[hi], lon[hi], lat[lo], lon[lo]) + math.pi  # course at its end
    middle = forward + 0.5 * (np.mod(arrival - forward + math.pi, 2 * math.pi) - math.pi)
    psi = np.unwrap(middle[idx])
    heading = np.empty(n)
    heading[1:-1] = 0.5 * (psi[:-1] + psi[1:])
    if n >= 3:
        heading[0], heading[-1] = 1.5 * psi[0] - 0.5 * psi[1], 1.5 * psi[-1] - 0.5 * psi[-2]
    else:
        heading[:] = psi[0]
    curvature = np.zeros(n)
    if n >= 3:
        yaw_rate = np.diff(psi) / (0.5 * (t[2:] - t[:-2]))
        inner = v[1:-1]
        curvature[1:-1] = np.where(inner >= min_speed_mps, yaw_rate / np.maximum(inner, 1e-12), 0.0)
        curvature[0], curvature[-1] = curvature[1], curvature[-2]
    curvature[v < min_speed_mps] = 0.0
    return heading, curvature


# --------------------------------------------------------------------------------------------
# Cleaning


def valid_fix(lat_deg: ArrayLike, lon_deg: ArrayLike) -> Mask:
    """True where a fix is usable: finite, |lat| ≤ 90°, |lon| ≤ 180°, and not exactly 0°/0°."""
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)
    return ok & ~((lat == 0.0) & (lon == 0.0))


def find_jumps(time_s: ArrayLike, lat_deg: ArrayLike, lon_deg: ArrayLike, max_speed_mps: float) -> Mask:
    """True for fixes that are GPS jumps: reaching them would need a speed above ``max_speed_mps``.

    Time must be strictly increasing. The longest run of consecutive fixes whose step speeds
    ``dₖ/Δtₖ`` are all plausible is taken as certainly good (a jump is short: a spike, or a block of
    shifted fixes). From its ends the filter walks outwards, forward and backward, comparing each fix
    with the last *accepted* one: ``d(last, i) / |tᵢ − t_last| > max_speed_mps`` rejects ``i``. A spike
    is thus removed alone, a block of shifted fixes as a whole, and the walk recovers as soon as the
    track returns. The walk is sequential (each decision depends on the last accepted fix), so it is a
    loop; it visits only the fixes outside the longest good run.
    """
    t = np.asarray(time_s, dtype=float)
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    n = t.size
    if n < 2:
        return np.zeros(n, dtype=bool)
    ok = haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:]) <= max_speed_mps * np.diff(t)
    # longest run of True in ok: segments a..b-1 → points a..b
    padded = np.concatenate(([False], ok, [False])).astype(np.int8)
    starts = np.flatnonzero(np.diff(padded) == 1)
    ends = np.flatnonzero(np.diff(padded) == -1)
    keep = np.zeros(n, dtype=bool)
    if starts.size:
        best = int(np.argmax(ends - starts))
        first, last = int(starts[best]), int(ends[best])
    else:
        first = last = 0
    keep[first: last + 1] = True
    for order in (range(last + 1, n), range(first - 1, -1, -1)):
        step = order.step
        anchor = last if step == 1 else first
        for i in order:
            if anchor == i - step and ok[min(i, anchor)]:  # plausible step from the last accepted fix
                accept = True
            else:
                d = float(haversine_m(lat[anchor], lon[anchor], lat[i], lon[i]))
                accept = d <= max_speed_mps * abs(t[i] - t[anchor])
            if accept:
                keep[i] = True
                anchor = i
    return ~keep


def split_segments(time_s: ArrayLike, gap_s: float) -> list[slice]:
    """Slices of the valid segments: a step ``tₖ₊₁ − tₖ > gap_s`` ends one segment and starts the next.

    Decision: a gap is neither bridged by interpolation nor filled with a stop (the vehicle was
    moving, how is unknown). Each segment is resampled on its own; the gap stays visible as a step
    of more than 1 s in the output ``time_s`` and is listed in the report.
    """
    t = np.asarray(time_s, dtype=float)
    cuts = np.flatnonzero(np.diff(t) > gap_s) + 1
    bounds = np.concatenate(([0], cuts, [t.size]))
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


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

    # 5.–10. per valid segment
    gaps: list[Gap] = []
    pieces: list[tuple[F64, dict[str, F64]]] = []
    n_short = 0
    for seg in split_segments(t, o.gap_s):
        if seg.start > 0:
            a, b = idx[seg.start - 1], idx[seg.start]
            dist = (float(haversine_m(channels["lat"][a], channels["lon"][a], channels["lat"][b],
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
