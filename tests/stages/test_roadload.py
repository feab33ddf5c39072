"""qsim.stages.roadload: aerodynamic, rolling, grade and inertia forces; coast-down coefficients.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import qsim
from builders import BEV_BASE, G, bev_file, merge, write_toml
from qsim.stages.roadload import RoadLoadParams, road_load

RHO, CD, AREA, CRR, MASS = 1.2, 0.3, 2.0, 0.01, 1500.0


def physical(**kw) -> RoadLoadParams:
    base = {"model": "physical", "mass_kg": MASS, "drag_coefficient": CD, "frontal_area_m2": AREA,
            "air_density_kgpm3": RHO, "rolling_coefficient": CRR}
    base.update(kw)
    return RoadLoadParams(**base)


def arr(*x):
    return np.array(x, dtype=float)


def test_flat_constant_speed_by_hand():
    v = arr(0.0, 10.0, 20.0, 30.0)
    rl = road_load(physical(), v, np.zeros(4), np.zeros(4), np.zeros(4))
    aero = 0.5 * RHO * CD * AREA * v**2
    rolling = np.where(v > 0, MASS * G * CRR, 0.0)  # zero at standstill: a parked car does no work
    np.testing.assert_allclose(rl.aero_force_n, aero, rtol=1e-14)
    np.testing.assert_allclose(rl.rolling_force_n, rolling, rtol=1e-14)
    np.testing.assert_allclose(rl.total_force_n, aero + rolling, rtol=1e-14)
    np.testing.assert_allclose(rl.aero_power_w, aero * v, rtol=1e-14)
    np.testing.assert_allclose(rl.rolling_power_w, rolling * v, rtol=1e-14)
    assert rl.total_force_n[2] == pytest.approx(144.0 + 147.09975, rel=1e-12)  # ½·1.2·0.3·2·20² + 1500·g·0.01


def test_wind_adds_to_the_air_speed_with_its_sign():
    v = arr(10.0, 10.0, 10.0)
    wind = arr(5.0, -5.0, -15.0)  # head wind positive; a tail wind faster than the car pushes it
    rl = road_load(physical(), v, np.zeros(3), np.zeros(3), wind)
    k = 0.5 * RHO * CD * AREA
    np.testing.assert_allclose(rl.aero_force_n, [k * 225.0, k * 25.0, -k * 25.0], rtol=1e-14)


def test_grade_inertia_and_speed_dependent_rolling():
    theta = math.atan(0.08)
    v, a = arr(15.0), arr(1.2)
    p = physical(rotating_mass_kg=40.0, rolling_coefficient_spm=2e-4)
    rl = road_load(p, v, a, arr(theta), arr(0.0))
    # rolling acts on the normal load m·g·cos θ; grade on the down-slope weight m·g·sin θ
    assert rl.rolling_force_n[0] == pytest.approx(MASS * G * math.cos(theta) * (CRR + 2e-4 * 15.0), rel=1e-14)
    assert rl.grade_force_n[0] == pytest.approx(MASS * G * math.sin(theta), rel=1e-14)
    # rotating parts are accelerated too (equivalent mass), but do not climb
    assert rl.inertia_force_n[0] == pytest.approx((MASS + 40.0) * 1.2, rel=1e-14)
    assert rl.grade_power_w[0] == pytest.approx(MASS * G * math.sin(theta) * 15.0, rel=1e-14)


def test_coastdown_curve_by_hand():
    a_n, b, c = 135.7, 0.15, 0.48
    p = RoadLoadParams(model="coastdown", mass_kg=1757.0, coastdown_a_n=a_n, coastdown_b_nspm=b,
                       coastdown_c_ns2pm2=c)
    v = arr(0.0, 5.0, 25.0)
    rl = road_load(p, v, np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(rl.total_force_n, [0.0, a_n + b * 5 + c * 25, a_n + b * 25 + c * 625], rtol=1e-14)
    # C·v² is reported as aerodynamic drag, A + B·v as rolling (it holds the driveline drag too)
    np.testing.assert_allclose(rl.aero_force_n, c * v**2, rtol=1e-14)


def test_abc_equals_cd_crr_at_every_operating_point():
    rng = np.random.default_rng(3)
    v, a = rng.uniform(0, 40, 200), rng.uniform(-3, 3, 200)
    theta, wind = rng.uniform(-0.1, 0.1, 200), rng.uniform(-5, 5, 200)
    crr1 = 3e-4
    phys = physical(rolling_coefficient_spm=crr1)
    abc = RoadLoadParams(model="coastdown", mass_kg=MASS, coastdown_a_n=MASS * G * CRR,
                         coastdown_b_nspm=MASS * G * crr1, coastdown_c_ns2pm2=0.5 * RHO * CD * AREA)
    r1 = road_load(phys, v, a, theta, wind)
    r2 = road_load(abc, v, a, theta, wind)
    np.testing.assert_allclose(r2.total_force_n, r1.total_force_n, rtol=1e-12, atol=1e-9)


def test_abc_vehicle_uses_the_same_wheel_energy_as_the_physical_one(tmp_path):
    # A = m·g·Crr, B = 0, C = ½ρ·Cd·A describe the same road load as Cd, A, Crr: over a flat cycle
    # the wheels need exactly the same energy (inertias are the same in both files)
    phys_path = bev_file(tmp_path, {"wheel.inertia_kgm2": 2.0})
    m = BEV_BASE["chassis"]["mass_kg"]
    abc = merge(BEV_BASE, {"wheel.inertia_kgm2": 2.0, "road_load": {
        "model": "coastdown", "a_n": m * G * CRR, "b_nspm": 0.0, "c_ns2pm2": 0.5 * RHO * CD * AREA}})
    abc_path = write_toml(tmp_path / "abc.toml", abc)
    r1 = qsim.simulate(qsim.load_vehicle(phys_path), "udds")
    r2 = qsim.simulate(qsim.load_vehicle(abc_path), "udds")
    e1 = np.sum(r1.flows.wheel.power_w * r1.flows.intervals.dt_s)
    e2 = np.sum(r2.flows.wheel.power_w * r2.flows.intervals.dt_s)
    assert e2 == pytest.approx(e1, rel=1e-12)
    assert r2.summary()["battery_j"] == pytest.approx(r1.summary()["battery_j"], rel=1e-10)


def test_coastdown_test_mass_is_used_without_a_chassis_mass(tmp_path):
    abc = merge(BEV_BASE, {"chassis": {}, "road_load": {
        "model": "coastdown", "a_n": 100.0, "b_nspm": 0.0, "c_ns2pm2": 0.4, "test_mass_kg": 1757.67}})
    bev_file(tmp_path)
    veh = qsim.load_vehicle(write_toml(tmp_path / "abc.toml", abc))
    assert veh.test_mass_kg == 1757.67
