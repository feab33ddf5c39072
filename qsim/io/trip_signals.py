"""The signal steps of a recorded trip: distances and bearings on the sphere, speed, distance,
grade, heading and curvature from GPS fixes, and the checks that find invalid fixes, jumps and gaps.

Pure functions over numpy arrays; :func:`qsim.io.trip.build_trip` chains them (the order and the
conventions are in :mod:`qsim.io.trip`). Distances are horizontal, along WGS84 geodesics
(:func:`geodesic_m`, pyproj; on the sphere of radius :data:`EARTH_RADIUS_M` where pyproj is not
installed); ``heading_rad`` is counter-clockwise from east; ``grade`` is rise over run.
"""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]

EARTH_RADIUS_M = 6_371_008.8
"""Mean Earth radius (IUGG), used for the spherical distance and bearing formulas."""

GRADE_GRID_STEP_M = 1.0
"""Spacing of the distance grid on which elevation is smoothed (see :func:`grade_from_elevation`)."""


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
# Geometry on the WGS84 ellipsoid (pyproj's geodesics, Karney 2013), the sphere where pyproj is missing


def _geod():
    """pyproj's WGS84 geodesic solver, or None without pyproj (the ``qsim-vehicle[geo]`` extra)."""
    global _GEOD
    if _GEOD is False:
        try:
            from pyproj import Geod
        except ImportError:
            _GEOD = None
        else:
            _GEOD = Geod(ellps="WGS84")
    return _GEOD


_GEOD: object = False  # (not looked up yet)

SPHERE_NOTE = ("distances on a sphere (pyproj missing: pip install 'qsim-vehicle[geo]' for WGS84 geodesics, "
               "which differ by up to ±0.5 %)")


def ellipsoidal() -> bool:
    """Whether :func:`geodesic_m` and :func:`course_rad` work on the WGS84 ellipsoid (pyproj installed)."""
    return _geod() is not None


def _inverse(lat1_deg, lon1_deg, lat2_deg, lon2_deg):
    geod = _geod()
    shape = np.broadcast_shapes(*(np.shape(a) for a in (lat1_deg, lon1_deg, lat2_deg, lon2_deg)))
    args = [np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), shape)).ravel()
            for a in (lon1_deg, lat1_deg, lon2_deg, lat2_deg)]
    az12, az21, dist = geod.inv(*args)  # type: ignore[union-attr]
    return (np.reshape(az12, shape), np.reshape(az21, shape), np.reshape(dist, shape))


def geodesic_m(lat1_deg: ArrayLike, lon1_deg: ArrayLike, lat2_deg: ArrayLike, lon2_deg: ArrayLike) -> F64:
    """Length of the WGS84 geodesic between two points (pyproj ``Geod.inv``, accurate to nanometres);
    :func:`haversine_m` where pyproj is not installed."""
    if _geod() is None:
        return haversine_m(lat1_deg, lon1_deg, lat2_deg, lon2_deg)
    return np.asarray(_inverse(lat1_deg, lon1_deg, lat2_deg, lon2_deg)[2], dtype=float)


def course_rad(lat1_deg: ArrayLike, lon1_deg: ArrayLike, lat2_deg: ArrayLike, lon2_deg: ArrayLike,
               at_end: bool = False) -> F64:
    """Direction of the WGS84 geodesic from point 1 to point 2 as an ENU yaw (counter-clockwise from
    east), at point 1 (or, ``at_end``, at point 2); :func:`bearing_rad` on the sphere without pyproj."""
    if _geod() is None:
        if at_end:
            return bearing_rad(lat2_deg, lon2_deg, lat1_deg, lon1_deg) + math.pi
        return bearing_rad(lat1_deg, lon1_deg, lat2_deg, lon2_deg)
    az12, az21, _ = _inverse(lat1_deg, lon1_deg, lat2_deg, lon2_deg)
    azimuth = np.radians(az21 + 180.0 if at_end else az12)  # clockwise from north
    return np.asarray(np.pi / 2 - azimuth, dtype=float)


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
    return math.floor(window / (2.0 * step) + 0.5 - 1e-9)


def speed_from_positions(time_s: ArrayLike, lat_deg: ArrayLike, lon_deg: ArrayLike) -> F64:
    """Speed at each sample from the great-circle steps ``dₖ`` between consecutive fixes.

    ``vₖ = (dₖ₋₁ + dₖ) / (tₖ₊₁ − tₖ₋₁)`` inside, ``v₀ = d₀/Δt₀`` and ``v_{n−1} = d_{n−2}/Δt_{n−2}`` at the
    ends. On a uniform grid the trapezoid integral of this speed equals the path length Σ dₖ exactly.
    """
    t = np.asarray(time_s, dtype=float)
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    d = geodesic_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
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
    return geodesic_m(lat[lo], lon[lo], lat[hi], lon[hi]) < min_speed_mps * (t[hi] - t[lo])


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
    n_grid = math.ceil((s_u[-1] - s_u[0]) / GRADE_GRID_STEP_M) + 1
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
    chord = geodesic_m(lat[lo], lon[lo], lat[hi], lon[hi])
    moved = (chord >= min_speed_mps * (t[hi] - t[lo])) & (0.5 * (v[:-1] + v[1:]) >= min_speed_mps)
    if not np.any(moved):
        return np.zeros(n), np.zeros(n)
    idx = np.where(moved, k, 0)
    np.maximum.accumulate(idx, out=idx)
    idx[: int(np.argmax(moved))] = int(np.argmax(moved))
    forward = course_rad(lat[lo], lon[lo], lat[hi], lon[hi])  # course at the chord's start
    arrival = course_rad(lat[lo], lon[lo], lat[hi], lon[hi], at_end=True)  # course at its end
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
    ok = geodesic_m(lat[:-1], lon[:-1], lat[1:], lon[1:]) <= max_speed_mps * np.diff(t)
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
                d = float(geodesic_m(lat[anchor], lon[anchor], lat[i], lon[i]))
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
    return [slice(int(a), int(b)) for a, b in pairwise(bounds)]
