"""qsim.core.cycle: reading, unit conversion, joining and the quasi-static discretisation.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qsim
from builders import G, bev_file, cycle, write_cycle_csv
from qsim.core.cycle import concatenate, discretise, load_cycle, read_cycle_csv
from qsim.core.errors import CycleError
from qsim.io.resources import bundled_names

KMH = 1 / 3.6  # m/s per km/h (definition)
MPH = 0.44704  # m/s per mph (international mile 1609.344 m / 3600 s)


# ------------------------------------------------------------------------------------ reading


@pytest.mark.parametrize("column, factor", [("speed_mps", 1.0), ("speed_kmh", KMH), ("speed_mph", MPH)])
def test_speed_units_are_converted_to_mps(tmp_path, column, factor):
    path = write_cycle_csv(tmp_path / "c.csv", {"time_s": [0, 1, 2], column: [0.0, 36.0, 72.0]})
    c = read_cycle_csv(path)
    np.testing.assert_allclose(c.speed_mps, np.array([0.0, 36.0, 72.0]) * factor, rtol=1e-15)
    assert c.name == "c"


@pytest.mark.parametrize("column, values, tan_theta", [
    ("grade", [0.05, 0.05, 0.05], 0.05),
    ("grade_pct", [5.0, 5.0, 5.0], 0.05),
    ("grade_rad", [math.atan(0.05)] * 3, 0.05),
])
def test_grade_columns_mean_the_same_road(tmp_path, column, values, tan_theta):
    # 5 % rise over run is the same road whichever way it is written: θ = atan(0.05)
    path = write_cycle_csv(tmp_path / "c.csv", {"time_s": [0, 1, 2], "speed_mps": [5, 5, 5], column: values})
    iv = discretise(read_cycle_csv(path))
    np.testing.assert_allclose(iv.grade_rad, math.atan(tan_theta), rtol=1e-14)


def test_optional_columns_wind_gear_and_comments(tmp_path):
    text = "# a comment line\ntime_s,speed_mps,wind_mps,gear\n0,0,2,0\n1,1,4,1\n\n2,2,6,2\n"
    (tmp_path / "c.csv").write_text(text)
    c = read_cycle_csv(tmp_path / "c.csv")
    np.testing.assert_array_equal(c.gear, [0, 1, 2])
    iv = discretise(c)
    np.testing.assert_allclose(iv.wind_mps, [3.0, 5.0])  # mean of the two samples
    np.testing.assert_array_equal(iv.gear, [1, 2])  # the gear of the interval's end sample


def test_error_lines_are_the_file_lines_comments_and_blank_lines_included(tmp_path):
    # line 1 comment, 2 header, 3 data, 4 blank, 5 comment, 6 data, 7 the bad value
    text = "# recorded 2026-01-01\ntime_s,speed_mps\n0,0\n\n# second part\n1,1\n2,-3\n"
    (tmp_path / "c.csv").write_text(text)
    with pytest.raises(CycleError, match="line 7, column speed_mps: negative speed -3"):
        read_cycle_csv(tmp_path / "c.csv")


def test_bundled_names_resolve_and_paths_are_used_as_given(tmp_path):
    udds = load_cycle("udds")
    # EPA UDDS (40 CFR 86 App. I): 1369 s, 7.45 miles = 11.99 km
    assert udds.duration_s == 1369.0
    assert udds.distance_m == pytest.approx(7.45 * 1609.344, rel=2e-3)
    path = write_cycle_csv(tmp_path / "udds.csv", {"time_s": [0, 10], "speed_mps": [0, 1]})
    assert load_cycle(str(path)).duration_s == 10.0  # an existing path wins over the bundled name


def test_unknown_cycle_name_suggests_the_closest():
    with pytest.raises(CycleError) as exc:
        load_cycle("udds2")
    assert "did you mean 'udds'?" in exc.value.message


def test_every_bundled_cycle_loads_and_is_valid():
    for name in bundled_names("cycles"):
        c = load_cycle(name)
        assert c.time_s.size >= 2 and np.all(np.diff(c.time_s) > 0) and np.all(c.speed_mps >= 0)


# ------------------------------------------------------------------------------------ joining


def test_joined_cycle_starts_one_time_step_after_the_first_ends():
    a, b = load_cycle("us06"), load_cycle("hwfet")
    j = load_cycle("us06+hwfet")
    assert j.name == "us06+hwfet"
    assert j.time_s.size == a.time_s.size + b.time_s.size
    step = a.time_s[-1] - a.time_s[-2]
    assert j.time_s[a.time_s.size] == pytest.approx(a.time_s[-1] + step)
    assert np.all(np.diff(j.time_s) > 0)
    # both parts end and start at rest, so the joining interval adds no distance
    assert j.distance_m == pytest.approx(a.distance_m + b.distance_m, rel=1e-12)
    assert j.duration_s == pytest.approx(a.duration_s + step + b.duration_s)


def test_joined_elevations_continue():
    a = cycle([0, 1, 2], [5, 5, 5], elevation_m=[100.0, 101.0, 102.0])
    b = cycle([0, 1, 2], [5, 5, 5], elevation_m=[50.0, 49.0, 48.0])
    j = concatenate([a, b])
    # the second part is shifted to start where the first ended: the road has no 54 m cliff
    # (only differences of elevation matter physically; the absolute datum is free)
    np.testing.assert_allclose(np.diff(j.elevation_m), [1, 1, 0, -1, -1])


# ------------------------------------------------------------------------------------ discretisation


def test_discretisation_by_hand():
    c = cycle([0.0, 2.0, 3.0, 7.0], [0.0, 4.0, 4.0, 0.0], grade=[0.0, 0.02, 0.04, 0.04])
    iv = discretise(c)
    assert iv.n == 3  # T samples give T-1 intervals
    np.testing.assert_allclose(iv.dt_s, [2.0, 1.0, 4.0])
    np.testing.assert_allclose(iv.time_s, [2.0, 3.0, 7.0])  # interval end
    np.testing.assert_allclose(iv.speed_mps, [2.0, 4.0, 2.0])  # (v[k] + v[k-1]) / 2
    np.testing.assert_allclose(iv.accel_mps2, [2.0, 0.0, -1.0])  # Δv / Δt
    np.testing.assert_allclose(np.tan(iv.grade_rad), [0.01, 0.03, 0.04], rtol=1e-14)  # mean rise/run


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.05, 5.0), st.floats(0.0, 40.0)), min_size=2, max_size=40))
def test_kinetic_energy_identity_for_uneven_steps(samples):
    # Σ m·a_k·v̄_k·Δt_k telescopes to ½m(v_T² - v_0²) for any time steps: the discretisation's choice
    # of mean speed and finite-difference acceleration makes the kinetic line of the audit exact
    dt, v = map(np.array, zip(*samples))
    t = np.concatenate([[0.0], np.cumsum(dt[1:])])
    iv = discretise(cycle(t, v))
    m = 1234.5
    work = np.sum(m * iv.accel_mps2 * iv.speed_mps * iv.dt_s)
    expected = 0.5 * m * (v[-1] ** 2 - v[0] ** 2)
    assert work == pytest.approx(expected, rel=1e-9, abs=1e-6 * m)  # round-off of the sum only


def test_uneven_time_steps_give_trapezoid_distance(tmp_path):
    t = [0.0, 0.5, 2.0, 2.1, 5.0]
    v = [0.0, 1.0, 3.0, 3.0, 0.0]
    path = write_cycle_csv(tmp_path / "c.csv", {"time_s": t, "speed_mps": v})
    c = read_cycle_csv(path)
    by_hand = 0.5 * 0.5 * 1.0 + 1.5 * 2.0 + 0.1 * 3.0 + 2.9 * 1.5
    assert c.distance_m == pytest.approx(by_hand, rel=1e-14)
    iv = discretise(c)
    assert np.sum(iv.speed_mps * iv.dt_s) == pytest.approx(by_hand, rel=1e-14)


def test_stats_count_stops():
    c = cycle([0, 1, 2, 3, 4, 5, 6, 7], [0, 2, 0, 0, 3, 3, 0, 1])
    s = c.stats()
    assert s["stops"] == 2  # came to rest twice after moving; the final launch is not a stop
    assert s["duration_s"] == 7.0
    assert s["max_speed_mps"] == 3.0


# ------------------------------------------------------------------------------------ grade from elevation


def test_grade_from_elevation_gives_the_potential_energy(tmp_path):
    # 12 m/s along a road rising 0.6 m per second: sin θ = 0.6 / 12 = 0.05 (the speed is along the
    # road, so the distance travelled is the hypotenuse)
    n = 31
    t = np.arange(n, dtype=float)
    h = 100.0 + 0.6 * t
    iv = discretise(cycle(t, np.full(n, 12.0), elevation_m=h))
    np.testing.assert_allclose(np.sin(iv.grade_rad), 0.05, rtol=1e-12)
    # through the chain, the grade line is the net potential energy m·g·Δh
    veh = qsim.load_vehicle(bev_file(tmp_path))
    r = qsim.simulate(veh, cycle(t, np.full(n, 12.0), elevation_m=h))
    assert r.losses()["grade"] == pytest.approx(veh.test_mass_kg * G * (h[-1] - h[0]), rel=1e-12)


def test_grade_from_elevation_keeps_the_last_grade_at_standstill():
    t = np.arange(7, dtype=float)
    v = np.array([0.0, 0.0, 4.0, 4.0, 0.0, 0.0, 4.0])
    h = np.array([0.0, 0.0, 0.2, 0.6, 0.6, 0.6, 0.0])
    theta = discretise(cycle(t, v, elevation_m=h)).grade_rad
    ds = 0.5 * (v[1:] + v[:-1])  # distance per 1 s interval
    s1, s2, s3 = 0.2 / ds[1], 0.4 / ds[2], 0.0 / ds[3]
    s5 = -0.6 / ds[5]
    # interval 0 is at rest before any motion: it takes the first moving grade; interval 4 keeps
    # the grade of interval 3
    np.testing.assert_allclose(np.sin(theta), [s1, s1, s2, s3, s3, s5], atol=1e-15)
