"""Recorded trips (qsim.io.trip, qsim.io.trip_signals, qsim.io.trip_io, qsim trip import).

The synthetic routes are laid out in a local east/north plane, parameterised by arc length (so
distance, heading, curvature and elevation are known exactly), and put on the sphere with the
azimuthal-equidistant projection around a point near Munich (exact distance and bearing from the
centre; the distortion of a 1 km route is of order (1 km / R)² ≈ 1e-8, far below every tolerance).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta, timezone
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from qsim.cli.trip import trip as trip_group
from qsim.core.errors import QsimError
from qsim.io.trip import TripError, TripOptions, build_trip
from qsim.io.trip_io import ELEVATION_COLUMN, import_trip, parse_column_map, read_gpx, write_trip_csv
from qsim.io.trip_signals import EARTH_RADIUS_M, bearing_rad, haversine_m, moving_average

LAT0, LON0 = 48.137, 11.575


# --------------------------------------------------------------------------------------------
# Synthetic routes


def to_geo(east_m, north_m, lat0=LAT0, lon0=LON0):
    """Inverse azimuthal-equidistant projection: the point ``hypot(east, north)`` metres from (lat0, lon0)
    along the WGS84 geodesic of that course (pyproj's direct problem, the ellipsoid qsim measures on)."""
    from pyproj import Geod

    east_m, north_m = np.asarray(east_m, float), np.asarray(north_m, float)
    dist = np.hypot(east_m, north_m).ravel()
    az = np.degrees(np.arctan2(east_m, north_m)).ravel()
    lon, lat, _ = Geod(ellps="WGS84").fwd(np.full(dist.size, lon0), np.full(dist.size, lat0), az, dist)
    return np.reshape(lat, east_m.shape), np.reshape(lon, east_m.shape)


def to_geo_sphere(east_m, north_m, lat0=LAT0, lon0=LON0):
    """Inverse azimuthal-equidistant projection (spherical direct geodesic problem)."""
    east_m, north_m = np.asarray(east_m, float), np.asarray(north_m, float)
    delta = np.hypot(east_m, north_m) / EARTH_RADIUS_M
    course = np.arctan2(east_m, north_m)
    p1, l1 = math.radians(lat0), math.radians(lon0)
    p2 = np.arcsin(np.sin(p1) * np.cos(delta) + np.cos(p1) * np.sin(delta) * np.cos(course))
    l2 = l1 + np.arctan2(np.sin(course) * np.sin(delta) * np.cos(p1), np.cos(delta) - np.sin(p1) * np.sin(p2))
    return np.degrees(p2), np.degrees(l2)


def route_xy(s, pieces, heading0=math.pi / 2):
    """Position and heading at arc lengths ``s`` along pieces ``(length_m, curvature_1pm)``."""
    x, y, psi = np.zeros_like(s), np.zeros_like(s), np.zeros_like(s)
    x0 = y0 = s0 = 0.0
    p0 = heading0
    for length, k in pieces:
        m = (s >= s0) & (s <= s0 + length + 1e-9)
        u = s[m] - s0
        if k == 0.0:
            x[m], y[m], psi[m] = x0 + u * math.cos(p0), y0 + u * math.sin(p0), p0
            x0, y0 = x0 + length * math.cos(p0), y0 + length * math.sin(p0)
        else:
            x[m] = x0 + (np.sin(p0 + k * u) - math.sin(p0)) / k
            y[m] = y0 - (np.cos(p0 + k * u) - math.cos(p0)) / k
            psi[m] = p0 + k * u
            x0 += (math.sin(p0 + k * length) - math.sin(p0)) / k
            y0 -= (math.cos(p0 + k * length) - math.cos(p0)) / k
            p0 += k * length
        s0 += length
    return x, y, psi


def square_route(radius_m=30.0, side_m=500.0):
    """A closed rounded square driven clockwise: 4 right-angle right turns, starting mid-side."""
    pieces = [(side_m / 2 - radius_m, 0.0)]
    for _ in range(4):
        pieces += [(math.pi * radius_m / 2, -1.0 / radius_m), (side_m - 2 * radius_m, 0.0)]
    pieces[-1] = (side_m / 2 - radius_m, 0.0)
    return pieces


def drive(pieces, speed_mps=10.0, noise_m=0.0, seed=0):
    """1 Hz fixes at constant speed along ``pieces``: (time_s, lat, lon, true arc length)."""
    total = sum(p[0] for p in pieces)
    t = np.arange(0.0, math.floor(total / speed_mps) + 1.0)
    s = speed_mps * t
    x, y, _ = route_xy(s, pieces)
    if noise_m:
        rng = np.random.default_rng(seed)
        x, y = x + rng.normal(0, noise_m, x.size), y + rng.normal(0, noise_m, y.size)
    lat, lon = to_geo(x, y)
    return t, lat, lon, s


def episodes(curvature, threshold):
    """Runs of samples with |κ| > threshold and one sign: (start, stop, sign)."""
    sign = np.where(np.abs(curvature) > threshold, np.sign(curvature), 0.0)
    edges = np.flatnonzero(np.diff(np.concatenate(([0.0], sign, [0.0]))) != 0)
    runs = []
    for a, b in pairwise(edges):
        if sign[a] != 0:
            runs.append((int(a), int(b), float(sign[a])))
    return runs


def straight(n, speed_mps=10.0, course_rad=0.7):
    """n fixes at 1 Hz on a straight line with compass course ``course_rad`` (from north)."""
    s = speed_mps * np.arange(n, dtype=float)
    lat, lon = to_geo(s * math.sin(course_rad), s * math.cos(course_rad))
    return np.arange(n, dtype=float), lat, lon


# --------------------------------------------------------------------------------------------
# Geometry and signals


def test_haversine_and_bearing_reference_values():
    # one degree of latitude is R·π/180; a quarter meridian is R·π/2
    assert haversine_m(0.0, 0.0, 1.0, 0.0) == pytest.approx(EARTH_RADIUS_M * math.pi / 180, rel=1e-12)
    assert haversine_m(0.0, 0.0, 90.0, 0.0) == pytest.approx(EARTH_RADIUS_M * math.pi / 2, rel=1e-12)
    # Rosetta Code's haversine task: Nashville BNA → Los Angeles LAX = 2887.2599506 km at R = 6372.8 km
    bna_lax = haversine_m(36.12, -86.67, 33.94, -118.40) * 6372.8e3 / EARTH_RADIUS_M
    assert bna_lax == pytest.approx(2887259.9506, abs=1e-3)
    # the mean sphere vs the WGS-84 ellipsoid: a degree of latitude at 45° is 111 132.95 m (meridian arc)
    assert haversine_m(44.5, 7.0, 45.5, 7.0) == pytest.approx(111_132.95, rel=1e-3)
    # on the equator a degree of longitude is as long as a degree of latitude
    assert haversine_m(0.0, 10.0, 0.0, 11.0) == pytest.approx(haversine_m(0.0, 0.0, 1.0, 0.0), rel=1e-12)
    # ENU yaw: east 0, north π/2, west π, south −π/2
    assert bearing_rad(45.0, 0.0, 45.0, 0.001) == pytest.approx(0.0, abs=1e-5)
    assert bearing_rad(45.0, 0.0, 45.001, 0.0) == pytest.approx(math.pi / 2, abs=1e-12)
    assert abs(bearing_rad(45.0, 0.0, 45.0, -0.001)) == pytest.approx(math.pi, abs=1e-5)
    assert bearing_rad(45.0, 0.0, 44.999, 0.0) == pytest.approx(-math.pi / 2, abs=1e-12)


def test_moving_average_keeps_linear_trends_and_ends():
    x = 3.0 + 0.5 * np.arange(11.0)
    np.testing.assert_allclose(moving_average(x, 2), x, rtol=0, atol=1e-12)
    y = np.zeros(9)
    y[4] = 5.0
    np.testing.assert_allclose(moving_average(y, 2)[2:7], 1.0)  # 5 / (2·2 + 1)


# --------------------------------------------------------------------------------------------
# Synthetic routes: distance, elevation, turns, speed


def test_square_route_reproduces_distance_elevation_gain_and_grade():
    pieces = square_route()
    t, lat, lon, s_true = drive(pieces)
    # elevation: flat, +24 m over 300 m (grade 0.08), plateau of 300 m, −24 m over 400 m (−0.06), flat
    elevation = np.interp(s_true, [0, 300, 600, 900, 1300, 2000], [0, 0, 24, 24, 0, 0])
    trip = build_trip(t, lat_deg=lat, lon_deg=lon, elevation_m=elevation)

    # 1 Hz chords cut each 47 m turn by δ²/24 of its length (δ = v·1s/R = 1/3 rad): 0.9 m in 1940 m;
    # the moving average leaves a constant speed unchanged. Tolerance 0.1 %.
    assert trip.distance_m[-1] == pytest.approx(s_true[-1], rel=1e-3)
    np.testing.assert_allclose(trip.speed_mps, 10.0, rtol=6e-3)  # chord factor in turns: 0.46 %
    # the 200 m window keeps the plateau (300 m long) and averages a linear ramp exactly
    dh = np.diff(trip.elevation_m)
    assert dh[dh > 0].sum() == pytest.approx(24.0, abs=0.05)
    assert -dh[dh < 0].sum() == pytest.approx(24.0, abs=0.05)
    s = trip.distance_m
    # 100 m (half a window) inside each ramp the smoothed grade is the ramp's grade; 1e-3 covers the
    # 0.05 % distance error and the linear interpolation of 10 m-spaced samples onto the 1 m grid
    np.testing.assert_allclose(trip.grade[(s > 400) & (s < 500)], 0.08, atol=1e-3)
    np.testing.assert_allclose(trip.grade[(s > 1000) & (s < 1200)], -0.06, atol=1e-3)
    np.testing.assert_allclose(trip.grade[s < 190], 0.0, atol=1e-9)
    assert trip.report.n_grade_clipped == 0 and trip.report.n_jumps == 0 and not trip.report.gaps


def test_four_right_angle_turns_are_detected_from_curvature():
    pieces = square_route(radius_m=30.0)
    # 0.3 m white position noise: the curvature noise on the straights stays near 0.003 1/m
    t, lat, lon, _s_true = drive(pieces, noise_m=0.3, seed=7)
    trip = build_trip(t, lat_deg=lat, lon_deg=lon)
    k = trip.curvature_1pm
    # a "turn" is a sign-consistent episode with radius < 100 m (true radius 30 m: 1/R = 0.033)
    turns = episodes(k, threshold=0.01)
    assert len(turns) == 4
    assert all(sign < 0 for _, _, sign in turns)  # right turns are negative (ISO 8855)
    # heading change between the middles of consecutive straights is −π/2 (clockwise)
    per_side = 500.0 - 2 * 30.0 + math.pi * 30.0 / 2  # one straight and one quarter circle
    mids = [(i + 1) * per_side for i in range(3)]  # the middles of the 2nd…4th straights
    psi = np.interp(mids, trip.distance_m, trip.heading_rad)
    np.testing.assert_allclose(np.diff(psi), -math.pi / 2, atol=0.04)
    # ∫κ ds over the loop is −2π: κ = ψ̇/v is consistent with the output distance
    ds = np.gradient(trip.distance_m)
    assert np.sum(k * ds) == pytest.approx(-2 * math.pi, rel=0.02)
    # peak curvature is near 1/R; the 5 s smoothing spreads a 4.7 s turn and lowers its peak
    assert 0.7 / 30.0 < -k.min() < 1.1 / 30.0


def test_steady_left_circle_has_curvature_one_over_radius():
    radius = 50.0
    t, lat, lon, s_true = drive([(2 * math.pi * radius * 1.5, 1.0 / radius)], speed_mps=10.0)
    trip = build_trip(t, lat_deg=lat, lon_deg=lon)
    # chords of δ = 0.2 rad are 1 − δ²/24 = 0.17 % shorter than the arc: speed and so κ = ψ̇/v are off by that
    np.testing.assert_allclose(trip.curvature_1pm, 1.0 / radius, rtol=3e-3)
    np.testing.assert_allclose(trip.speed_mps, 10.0, rtol=3e-3)
    assert trip.heading_rad[-1] - trip.heading_rad[0] == pytest.approx(s_true[-1] / radius, rel=3e-3)


def test_constant_speed_on_a_straight_comes_out_constant():
    t, lat, lon = straight(120, speed_mps=13.9, course_rad=0.7)
    trip = build_trip(t, lat_deg=lat, lon_deg=lon)
    np.testing.assert_allclose(trip.speed_mps, 13.9, rtol=1e-7)
    assert trip.distance_m[-1] == pytest.approx(13.9 * 119, rel=1e-7)
    # a great circle is straight, but its yaw against local east drifts by the meridian convergence
    # dψ/ds = −sin β·tan φ / R (β compass course, φ latitude): 1.13e-7 1/m here, left in by design
    convergence = -math.sin(0.7) * math.tan(math.radians(LAT0)) / EARTH_RADIUS_M
    np.testing.assert_allclose(trip.curvature_1pm, convergence, rtol=0.01)
    # course 0.7 rad from north at the start, then the convergence drift
    np.testing.assert_allclose(trip.heading_rad, math.pi / 2 - 0.7 + convergence * trip.distance_m, atol=1e-6)
    np.testing.assert_array_equal(trip.time_s, t)
    assert trip.grade is None and trip.elevation_m is None


def test_speed_smoothing_reduces_position_noise():
    n, sigma = 400, 0.5
    s = 10.0 * np.arange(n)
    rng = np.random.default_rng(2)
    lat, lon = to_geo(s + rng.normal(0, sigma, n), rng.normal(0, sigma, n))
    trip = build_trip(np.arange(n, dtype=float), lat_deg=lat, lon_deg=lon)
    err = trip.speed_mps[3:-3] - 10.0
    # the 5-sample mean of central differences telescopes to (x₊₃ + x₊₂ − x₋₂ − x₋₃) / 10: noise σ/5
    # (0.1 m/s) instead of σ/√2 (0.35 m/s) unsmoothed; cross-track noise adds a bias of σ²/d ≈ 0.025 m/s
    assert np.sqrt(np.mean(err**2)) < 1.3 * sigma / 5
    assert abs(err.mean()) < 0.05


def test_a_stop_with_gps_jitter_is_standstill():
    rng = np.random.default_rng(3)
    # 40 s at 10 m/s, 30 s at rest with 0.3 m jitter, 40 s at 10 m/s, all due east
    s = np.concatenate((10.0 * np.arange(40), np.full(30, 400.0), 400.0 + 10.0 * np.arange(1, 41)))
    east = s + np.where((s == 400.0), rng.normal(0, 0.3, s.size), 0.0)
    north = np.where(s == 400.0, rng.normal(0, 0.3, s.size), 0.0)
    lat, lon = to_geo(east, north)
    trip = build_trip(np.arange(s.size, dtype=float), lat_deg=lat, lon_deg=lon)
    rest = slice(43, 67)  # the stop, away from the 5 s smoothing at its ends
    np.testing.assert_array_equal(trip.speed_mps[rest], 0.0)
    np.testing.assert_array_equal(trip.curvature_1pm[rest], 0.0)
    assert np.ptp(trip.distance_m[rest]) == 0.0
    np.testing.assert_allclose(trip.heading_rad[rest], 0.0, atol=0.05)  # held: still facing east
    # jitter adds no distance: 800 m driven; the smoothing at the stop's edges moves ~1 m
    assert trip.distance_m[-1] == pytest.approx(800.0, abs=2.0)


def test_route_across_the_antimeridian():
    s = 12.0 * np.arange(60)
    lat, lon = to_geo(s, 0.0 * s, lat0=10.0, lon0=179.997)  # eastwards through ±180°
    lon = np.where(lon > 180.0, lon - 360.0, lon)
    assert lon.min() < -179.0 < 179.0 < lon.max()
    trip = build_trip(np.arange(60.0), lat_deg=lat, lon_deg=lon)
    np.testing.assert_allclose(trip.speed_mps, 12.0, rtol=1e-6)
    assert trip.report.n_jumps == 0


def test_grade_smoothing_removes_altitude_noise():
    t, lat, lon = straight(500, speed_mps=10.0)
    sigma = 2.0  # white GPS altitude noise per fix, m
    h = 0.04 * 10.0 * t + np.random.default_rng(5).normal(0.0, sigma, t.size)
    trip = build_trip(t, lat_deg=lat, lon_deg=lon, elevation_m=h)
    s = trip.distance_m
    err = trip.grade[(s > 200) & (s < s[-1] - 200)] - 0.04  # away from the track's ends
    # triangular window L = 200 m over N = 20 fixes: expected noise 4σ/(L√N) = 0.0089 (see the
    # docstring); 1.4 allows for the scatter of one realisation. A raw Δh/Δs would have σ√2/10 m = 0.28.
    assert np.sqrt(np.mean(err**2)) < 1.4 * 4 * sigma / (200.0 * math.sqrt(20))
    assert abs(err.mean()) < 0.002


def test_grade_is_clipped_and_the_clipped_samples_counted():
    t, lat, lon = straight(200, speed_mps=5.0)
    s = 5.0 * t
    elevation = np.interp(s, [0, 300, 600, 1000], [0, 0, 150, 150])  # a 0.5 ramp (a wall)
    free = build_trip(t, lat_deg=lat, lon_deg=lon, elevation_m=elevation, options=TripOptions(max_grade=10))
    trip = build_trip(t, lat_deg=lat, lon_deg=lon, elevation_m=elevation)
    assert free.grade.max() == pytest.approx(0.5, abs=1e-3)
    assert trip.grade.max() == 0.3
    assert trip.report.n_grade_clipped == np.count_nonzero(free.grade > 0.3) > 40


# --------------------------------------------------------------------------------------------
# Cleaning


def test_duplicates_gap_and_jump_are_removed_and_reported():
    t, lat, lon = straight(120, speed_mps=10.0)
    lat, lon = lat.copy(), lon.copy()
    jlat, jlon = to_geo(np.array([300.0]), np.array([600.0]))  # point 30 jumps ~600 m aside
    lat[30], lon[30] = jlat[0], jlon[0]
    keep = np.r_[0:60, 71:120]  # fixes 60…70 missing: an 11 s gap from t = 59 to t = 71
    dup = [10, 90]  # two duplicated timestamps, the repeats 30 m off (a second fix in the same second)
    order = np.sort(np.concatenate((keep, dup)), kind="stable")
    lat, lon = lat[order], lon[order]
    repeats = np.flatnonzero(np.diff(order) == 0) + 1
    ahead = 10.0 * order[repeats] + 30.0
    lat[repeats], lon[repeats] = to_geo(ahead * math.sin(0.7), ahead * math.cos(0.7))
    trip = build_trip(t[order], lat_deg=lat, lon_deg=lon)
    r = trip.report
    assert r.n_duplicates == 2 and r.duplicate_times_s == (10.0, 90.0)
    assert r.n_jumps == 1 and r.jump_times_s == (30.0,)
    assert len(r.gaps) == 1
    gap = r.gaps[0]
    assert (gap.start_s, gap.end_s, gap.duration_s) == (59.0, 71.0, 12.0)
    assert gap.distance_m == pytest.approx(120.0, rel=1e-6)
    assert r.n_segments == 2
    # nothing is resampled inside the gap; 1 Hz elsewhere (the jump at t = 30 is re-interpolated)
    assert not np.any((trip.time_s > 59) & (trip.time_s < 71))
    np.testing.assert_array_equal(np.diff(trip.time_s)[np.diff(trip.time_s) != 1.0], [12.0])
    assert trip.time_s.size == 120 - 11
    # speed stays 10 m/s: the jump was removed, not smoothed into the trace
    np.testing.assert_allclose(trip.speed_mps, 10.0, rtol=1e-6)


def test_jump_at_the_first_fix_and_a_block_of_shifted_fixes():
    t, lat, lon = straight(60, speed_mps=10.0)
    lat, lon = lat.copy(), lon.copy()
    far_lat, far_lon = to_geo(np.array([-2000.0]), np.array([0.0]))
    lat[0], lon[0] = far_lat[0], far_lon[0]  # the very first fix is off by 2 km
    blat, blon = to_geo(10.0 * np.arange(20, 23) + 800.0, np.zeros(3))
    lat[20:23], lon[20:23] = blat, blon  # three fixes shifted 800 m
    trip = build_trip(t, lat_deg=lat, lon_deg=lon)
    assert trip.report.jump_times_s == (0.0, 20.0, 21.0, 22.0)
    assert trip.time_s[0] == 1.0  # time still counts from the first valid fix
    np.testing.assert_allclose(trip.speed_mps, 10.0, rtol=1e-6)


def test_missing_fixes_are_counted():
    t, lat, lon = straight(30)
    lat, lon = lat.copy(), lon.copy()
    lat[5], lon[6] = np.nan, np.nan
    lat[7], lon[7] = 0.0, 0.0  # "null island": no fix
    trip = build_trip(t, lat_deg=lat, lon_deg=lon)
    assert trip.report.n_invalid == 3 and not trip.report.gaps
    np.testing.assert_allclose(trip.speed_mps, 10.0, rtol=1e-6)


@pytest.mark.parametrize("make, message", [
    (lambda t, la, lo: (t, np.full_like(la, np.nan), lo), "no valid GPS fix"),
    (lambda t, la, lo: (t[:1], la[:1], lo[:1]), "only 1 valid point"),
    (lambda t, la, lo: (t[[0, 1, 3, 2, 4]], la[:5], lo[:5]), "time goes backwards at point 4"),
    (lambda t, la, lo: (t * 0.01, la, lo), "impossible speeds"),  # 10 m/s read as 1000 m/s
    (lambda t, la, lo: (t * 10.0, la, lo), "no stretch"),  # a fix every 10 s: all gaps
])
def test_bad_tracks_raise_trip_error(make, message):
    t, lat, lon = straight(30)
    tt, la, lo = make(t, lat, lon)
    with pytest.raises(TripError, match=message):
        build_trip(tt, lat_deg=la, lon_deg=lo)


def test_options_are_validated():
    with pytest.raises(TripError, match="gap_s must be >= 1"):
        TripOptions(gap_s=0.5)
    with pytest.raises(TripError, match="max_grade must be > 0"):
        TripOptions(max_grade=0.0)


# --------------------------------------------------------------------------------------------
# Files


def gpx_document(t, lat, lon, ele, ns="http://www.topografix.com/GPX/1/1", split=None):
    """A GPX track with two segments (split at index ``split``), times as ISO 8601 with Z."""
    split = split or len(t) // 2
    start = np.datetime64("2024-05-01T10:00:00")

    def pt(i):
        stamp = str(start + np.timedelta64(int(t[i] * 1000), "ms")) + "Z"
        return (f'<trkpt lat="{lat[i]:.9f}" lon="{lon[i]:.9f}"><ele>{ele[i]:.3f}</ele>'
                f"<time>{stamp}</time><extensions><speed>1</speed></extensions></trkpt>")

    xmlns = f' xmlns="{ns}"' if ns else ""
    segs = ["".join(pt(i) for i in range(split)), "".join(pt(i) for i in range(split, len(t)))]
    body = "".join(f"<trkseg>{s}</trkseg>" for s in segs)
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<gpx version="1.1" creator="test"{xmlns}'
            ' xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">'
            f"<metadata><time>2024-05-01T09:00:00Z</time></metadata><trk><name>t</name>{body}</trk></gpx>")


@pytest.mark.parametrize("ns", ["http://www.topografix.com/GPX/1/1", "http://www.topografix.com/GPX/1/0", ""])
def test_gpx_with_namespaces_and_segments(tmp_path, ns):
    t, lat, lon = straight(80, speed_mps=8.0)
    ele = 500.0 + 0.05 * 8.0 * t  # a 5 % climb
    path = tmp_path / "ride.gpx"
    path.write_text(gpx_document(t, lat, lon, ele, ns=ns))
    data, notes = read_gpx(path)
    np.testing.assert_allclose(data["time_s"] - data["time_s"][0], t)
    np.testing.assert_allclose(data["lat_deg"], lat, atol=1e-9)
    np.testing.assert_allclose(data["elevation_m"], ele, atol=1e-3)
    assert "80 track points in 2 segment(s)" in notes[0]
    trip = import_trip(path)
    # positions are written with 9 decimals (0.1 mm): 1e-5 relative on 8 m steps
    np.testing.assert_allclose(trip.speed_mps, 8.0, rtol=1e-5)
    np.testing.assert_allclose(trip.grade, 0.05, atol=1e-4)
    assert trip.distance_m[-1] == pytest.approx(8.0 * 79, rel=1e-6)


def test_speed_only_logger_csv_passes_through(tmp_path):
    rng = np.random.default_rng(0)
    speed = np.clip(np.cumsum(rng.normal(0, 0.5, 300)), 0, None)
    speed[:5] = 0.0
    path = tmp_path / "logger.csv"
    path.write_text("time_s,speed_mps\n" + "".join(f"{i},{float(v)!r}\n" for i, v in enumerate(speed)))
    trip = import_trip(path)
    np.testing.assert_array_equal(trip.speed_mps, speed)
    np.testing.assert_array_equal(trip.time_s, np.arange(300.0))
    assert trip.grade is None and trip.curvature_1pm is None and trip.heading_rad is None
    assert trip.report.source == "speed"
    out = tmp_path / "cycle.csv"
    write_trip_csv(trip, out)
    assert out.read_text().splitlines()[0] == "time_s,speed_mps,distance_m"

    # km/h and a given grade pass through too
    path2 = tmp_path / "logger_kmh.csv"
    rows = "".join(f"{i},{3.6 * float(v)!r},0.02\n" for i, v in enumerate(speed))
    path2.write_text("time_s,speed_kmh,grade\n" + rows)
    trip2 = import_trip(path2)
    np.testing.assert_allclose(trip2.speed_mps, speed, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(trip2.grade, 0.02)


def test_logged_speed_with_positions_and_missing_altitude(tmp_path):
    t, lat, lon = straight(60, speed_mps=10.0)
    speed_kmh = np.full(60, 36.5)  # the logger's (Doppler) speed differs a little from the positions
    rows = [f"{i:g},{a:.9f},{o:.9f},{'' if 20 <= i < 23 else f'{100 + 0.3 * i:.3f}'},{v},0.5"
            for i, a, o, v in zip(t, lat, lon, speed_kmh)]
    path = tmp_path / "logger.csv"
    path.write_text("time_s,lat,lon,alt,speed_kmh,curvature_1pm\n" + "\n".join(rows) + "\n")
    trip = import_trip(path)
    np.testing.assert_allclose(trip.speed_mps, 36.5 / 3.6, rtol=1e-12)  # speed passes through
    np.testing.assert_allclose(trip.curvature_1pm, 0.0, atol=1e-6)  # from the straight track, not 0.5
    # 0.3 m per 10 m of positions over 10.14 m per s of logged speed; the missing altitudes interpolated
    np.testing.assert_allclose(trip.grade, 0.3 / (36.5 / 3.6), rtol=1e-3)
    notes = " | ".join(trip.report.notes)
    assert "column curvature_1pm ignored" in notes and "elevation missing at 3 point(s)" in notes
    assert trip.report.source == "speed"


def test_csv_with_iso_times_aliases_and_column_map(tmp_path):
    t, lat, lon = straight(40, speed_mps=10.0)
    # local times with offsets across the start of summer time (01:00 UTC): +01:00, then +02:00
    start = datetime(2024, 3, 31, 0, 59, 40, tzinfo=UTC)
    stamps = []
    for x in t:
        utc = start + timedelta(seconds=float(x))
        offset = timezone(timedelta(hours=1 if utc.hour < 1 else 2))
        stamps.append(utc.astimezone(offset).isoformat())
    assert stamps[0].endswith("01:59:40+01:00") and stamps[-1].endswith("03:00:19+02:00")
    rows = "".join(f"{s};{a:.9f};{o:.9f};{100 + 0.5 * i:.2f}\n"
                   for i, (s, a, o) in enumerate(zip(stamps, lat, lon)))
    default = tmp_path / "phone.csv"
    default.write_text("# exported by an app\ntimestamp;Latitude;lng;ele\n" + rows)
    trip = import_trip(default)
    np.testing.assert_allclose(trip.speed_mps, 10.0, rtol=1e-5)  # 9 decimals written: 0.1 mm
    np.testing.assert_allclose(trip.grade, 0.05, atol=1e-4)
    mapped = tmp_path / "german.csv"
    mapped.write_text("Zeit;Breite;Laenge;Hoehe\n" + rows)
    columns = parse_column_map("time=Zeit,lat=Breite,lon=Laenge,alt=Hoehe")
    trip2 = import_trip(mapped, columns=columns)
    np.testing.assert_array_equal(trip2.speed_mps, trip.speed_mps)
    with pytest.raises(TripError, match="no time column"):
        import_trip(mapped)
    with pytest.raises(TripError, match="did you mean 'lat'"):
        parse_column_map("lat=Breite,latt=x")


def test_written_cycle_is_atomic_and_read_by_qsim(tmp_path):
    pieces = square_route()
    t, lat, lon, s_true = drive(pieces)
    trip = build_trip(t, lat_deg=lat, lon_deg=lon, elevation_m=np.interp(s_true, [0, 1000, 2000], [0, 20, 0]))
    out = tmp_path / "trip.csv"
    out.write_text("old")
    write_trip_csv(trip, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trip.csv"]  # no temporary file left
    header = out.read_text().splitlines()[0]
    assert header == f"time_s,speed_mps,grade,distance_m,{ELEVATION_COLUMN},heading_rad,curvature_1pm"
    from qsim.core.cycle import read_cycle_csv

    cycle = read_cycle_csv(out)
    np.testing.assert_allclose(cycle.speed_mps, trip.speed_mps, atol=1e-4)
    np.testing.assert_allclose(cycle.grade, trip.grade, atol=1e-5)
    assert cycle.distance_m == pytest.approx(trip.distance_m[-1], rel=1e-6)
    np.testing.assert_allclose(cycle.extra["curvature_1pm"], trip.curvature_1pm, atol=1e-7)
    write_trip_csv(trip, tmp_path / "new" / "trip.csv")  # a missing folder is made
    assert read_cycle_csv(tmp_path / "new" / "trip.csv").sha256 == cycle.sha256
    (tmp_path / "plain").write_text("a file, not a folder")
    with pytest.raises(QsimError, match="cannot create the output folder"):
        write_trip_csv(trip, tmp_path / "plain" / "trip.csv")


# --------------------------------------------------------------------------------------------
# Bad files and the CLI


def _bad_files(tmp: Path) -> dict[str, tuple[Path, str]]:
    t, lat, lon = straight(10)
    good = "".join(f"{i},{a},{o}\n" for i, a, o in zip(t, lat, lon))
    files = {
        "no fix": ("nofix.csv", "time_s,lat,lon\n" + "".join(f"{i},,\n" for i in range(10)), "no valid GPS fix"),
        "null island": ("zero.csv", "time_s,lat,lon\n" + "".join(f"{i},0,0\n" for i in range(10)), "no valid GPS fix"),
        "no coordinates": ("nocols.csv", "time_s,foo\n0,1\n1,2\n", "no coordinate or speed columns"),
        "no time": ("notime.csv", "lat,lon\n48,11\n", "no time column"),
        "single point": ("one.csv", "time_s,lat,lon\n" + good.splitlines()[0] + "\n", "only 1 valid point"),
        "time backwards": ("back.csv", "time_s,lat,lon\n" + "".join(
            f"{i if i != 5 else 2},{a},{o}\n" for i, a, o in zip(t, lat, lon)), "time goes backwards"),
        "impossible": ("fast.csv", "time_s,lat,lon\n" + "".join(
            f"{i},{(-1) ** i * 40},{i * 17 % 180}\n" for i in range(10)), "impossible speeds"),
        "empty": ("empty.csv", "", "empty file"),
        "header only": ("header.csv", "time_s,lat,lon\n", "no data points"),
        "not a number": ("nan.csv", "time_s,lat,lon\n0,48.1,11.5\n1,north,11.5\n", "line 3, column lat"),
        "binary csv": ("junk.csv", bytes(range(256)) * 4, "binary data"),
        "binary gpx": ("junk.gpx", bytes(range(256)) * 4, "not a valid GPX"),
        "route gpx": ("route.gpx", ('<gpx xmlns="http://www.topografix.com/GPX/1/1"><rte><rtept lat="1" lon="2"/>'
                       "</rte></gpx>"), "no track points"),
        "gpx without time": ("notime.gpx", ('<gpx><trk><trkseg><trkpt lat="48" lon="11"/><trkpt lat="48.1" '
                              'lon="11"/></trkseg></trk></gpx>'), "no <time>"),
        "other format": ("trip.kml", "x", "unknown trip format"),  # (.fit is read since issue 24)
    }
    out = {}
    for key, (name, content, message) in files.items():
        p = tmp / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
        out[key] = (p, message)
    return out


BAD = ["no fix", "null island", "no coordinates", "no time", "single point", "time backwards", "impossible",
       "empty", "header only", "not a number", "binary csv", "binary gpx", "route gpx", "gpx without time",
       "other format"]


@pytest.mark.parametrize("case", BAD)
def test_bad_trip_files_name_the_file(tmp_path, case):
    path, message = _bad_files(tmp_path)[case]
    with pytest.raises(TripError) as info:
        import_trip(path)
    assert message in info.value.message
    assert info.value.message.startswith(f"{path}: ")


@pytest.mark.parametrize("case", BAD)
def test_cli_reports_one_error_line(tmp_path, case):
    path, message = _bad_files(tmp_path)[case]
    result = CliRunner().invoke(trip_group, ["import", str(path), "-o", str(tmp_path / "out.csv")])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"Error: {path}: ") and message in lines[0]
    assert "Traceback" not in result.output
    assert not (tmp_path / "out.csv").exists()


def test_cli_imports_and_summarises(tmp_path):
    t, lat, lon = straight(100, speed_mps=10.0)
    rows = [f"{i:g},{a:.9f},{o:.9f},{200 + i * 0.2:.2f}" for i, a, o in zip(t, lat, lon)]
    rows.insert(20, rows[19])  # a duplicate timestamp
    del rows[50:60]  # fixes at t = 49…58 missing: an 11 s gap from 48 s to 59 s
    src = tmp_path / "trip.csv"
    src.write_text("time_s,lat,lon,alt\n" + "\n".join(rows) + "\n")
    out = tmp_path / "cycle.csv"
    result = CliRunner().invoke(trip_group, ["import", str(src), "-o", str(out), "--gap-s", "8"],
                                env={"COLUMNS": "200"})  # (one line per item; at 80 columns they wrap)
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert "dropped 1 duplicate timestamp(s): t = 19 s" in text
    assert "gap of 11 s from t = 48 s to 59 s (point 51, 110 m straight across): not interpolated" in text
    assert "resampled within 2 valid segment(s)" in text
    assert f"wrote {out}" in text
    header = f"time_s,speed_mps,grade,distance_m,{ELEVATION_COLUMN},heading_rad,curvature_1pm"
    assert out.read_text().splitlines()[0] == header
    # same file in and out is refused; bad options give one line
    again = CliRunner().invoke(trip_group, ["import", str(src), "-o", str(src)])
    assert again.exit_code == 1 and again.stderr.startswith("Error: ")
    bad = CliRunner().invoke(trip_group, ["import", str(src), "-o", str(out), "--gap-s", "0"])
    assert bad.exit_code == 1
    assert bad.stderr.strip() == "Error: option gap_s must be >= 1 (got 0) (give a finite gap_s >= 1)"
    help_text = CliRunner().invoke(trip_group, ["import", "--help"]).output
    assert "qsim trip import ride.gpx -o ride.csv" in help_text
