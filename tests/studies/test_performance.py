"""Performance figures against closed forms, design variants and the bundled vehicles.

A machine with a flat torque envelope and no losses on a 1000 kg vehicle without rotating inertia
gives a constant traction force ``F = 3000 N``. With resistance ``F_r + c·v²`` (``c = ½ρC_dA``)
``m·dv/dt = F' − c·v²`` (``F' = F − F_r``) has the closed forms

    t(v) = m/√(F'c) · artanh(v·√(c/F')),   v(x) = √(F'/c·(1 − exp(−2cx/m))),   v_top = √(F'/c),

and without resistance ``t = m·v/F``, ``x = m·v²/(2F)``. The integration (trapezoid in speed,
Δv = 0.01 m/s) is second order; the tolerances below are a few times its error.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.optimize import brentq

from qsim.cli.app import QsimGroup
from qsim.cli.real import perf
from qsim.io.vehicle import build_vehicle, load_vehicle
from qsim.stages.roadload import GRAVITY_MPS2
from qsim.studies.performance import KMH, MPH, QUARTER_MILE_M, envelope, performance


def const_force_vehicle(cd: float = 1e-9, crr: float = 0.0, adhesion=None, area: float = 1.0):
    raw = {"schema_version": 1, "name": "const_force", "powertrain": "bev",
           "chassis": {"mass_kg": 1000.0, "driven_axle_mass_share": 0.5},
           "road_load": {"model": "physical", "drag_coefficient": cd, "frontal_area_m2": area,
                         "rolling_coefficient": crr},
           "wheel": {"radius_m": 0.3, **({"adhesion_coefficient": adhesion} if adhesion else {})},
           "final_drive": {"ratio": 1.0},
           "motor": {"model": "loss_model", "k_copper_w_per_nm2": 0.0, "max_torque_nm": 900.0,
                     "max_power_w": 1e9, "max_speed_radps": 400.0},
           "battery": {"cell": "nissan_leaf_2013_cell", "cells_series": 96, "cells_parallel": 2}}
    return build_vehicle(raw, "const_force.toml")


def test_constant_force_no_resistance_closed_form():
    p = performance(const_force_vehicle())
    m, f = 1000.0, 3000.0
    assert p.t_0_100_kmh_s[0] == pytest.approx(m * 100 * KMH / f, abs=1e-6)
    assert p.t_0_60_mph_s[0] == pytest.approx(m * 60 * MPH / f, abs=1e-6)
    assert p.quarter_mile_s[0] == pytest.approx(np.sqrt(2 * QUARTER_MILE_M * m / f), abs=1e-4)
    assert p.quarter_mile_speed_mps[0] == pytest.approx(np.sqrt(2 * QUARTER_MILE_M * f / m), rel=1e-6)


def test_constant_force_with_aero_and_rolling_closed_form():
    cd, crr, area, rho = 0.3, 0.01, 2.0, 1.2
    p = performance(const_force_vehicle(cd=cd, crr=crr, area=area))
    m = 1000.0
    c = 0.5 * rho * cd * area
    fp = 3000.0 - m * GRAVITY_MPS2 * crr
    t = lambda v: m / np.sqrt(fp * c) * np.arctanh(v * np.sqrt(c / fp))
    assert p.t_0_100_kmh_s[0] == pytest.approx(t(100 * KMH), abs=2e-5)
    assert p.top_speed_mps[0] == pytest.approx(np.sqrt(fp / c), rel=1e-6)
    vq = np.sqrt(fp / c * (1 - np.exp(-2 * c * QUARTER_MILE_M / m)))
    assert p.quarter_mile_speed_mps[0] == pytest.approx(vq, rel=1e-5)
    assert p.quarter_mile_s[0] == pytest.approx(t(vq), abs=1e-4)
    # gradeability: 3000 N = c·v² + m·g·(sin θ + c_r·cos θ) at 30 km/h
    v = 30 * KMH
    theta = brentq(lambda th: c * v * v + m * GRAVITY_MPS2 * (np.sin(th) + crr * np.cos(th)) - 3000.0, 0, 1)
    assert p.max_grade[0] == pytest.approx(np.tan(theta), rel=1e-9)
    # top speed on a 6 % grade: F' − m g sin θ = c v²  (rolling on cos θ)
    th = np.arctan(0.06)
    v_g = np.sqrt((3000.0 - m * GRAVITY_MPS2 * (np.sin(th) + crr * np.cos(th))) / c)
    assert p.speed_on_grade_mps[0] == pytest.approx(v_g, rel=1e-6)


def test_adhesion_limits_the_force():
    p = performance(const_force_vehicle(adhesion=0.2))  # μ·m_driven·g = 0.2·500·g = 981 N < 3000 N
    assert p.t_0_100_kmh_s[0] == pytest.approx(1000.0 * 100 * KMH / (0.2 * 500 * GRAVITY_MPS2), rel=1e-6)


def test_design_variants_vectorised():
    veh = const_force_vehicle()
    masses = np.array([[800.0], [1000.0], [1500.0]])
    variants = replace(veh, road=replace(veh.road, mass_kg=masses))
    p = performance(variants)
    assert p.t_0_100_kmh_s.shape == (3,)
    assert np.allclose(p.t_0_100_kmh_s, masses[:, 0] * 100 * KMH / 3000.0, atol=1e-6)
    single = performance(veh)
    assert p.t_0_100_kmh_s[1] == pytest.approx(single.t_0_100_kmh_s[0], rel=1e-12)


def test_best_gear_envelope_dominates_every_gear():
    veh = load_vehicle("midsize_conventional")
    v = np.linspace(1.0, 50.0, 50)
    best = envelope(veh, v)
    for g in range(veh.gear_ratios.size):
        one = replace(veh, gear_ratios=veh.gear_ratios[g:g + 1],
                      road=replace(veh.road, rotating_mass_kg=veh.road.rotating_mass_kg[g:g + 1]),
                      gearbox=replace(veh.gearbox, efficiency=np.ravel(veh.gearbox.efficiency)[g:g + 1]))
        alone = envelope(one, v).accel_mps2
        if g > 0:  # alone, gear g would launch on the clutch: compare above the peak-torque engine speed
            e = veh.engine
            w = np.linspace(e.idle_speed_radps, e.max_speed_radps, 400)
            w_peak = w[np.argmax(e.max_torque(w))]
            alone = np.where(v / veh.wheel.radius_m * veh.final_drive_ratio * veh.gear_ratios[g] >= w_peak,
                             alone, -np.inf)
        assert np.all(best.accel_mps2 >= alone - 1e-12)
    assert set(np.unique(best.gear)) == {1, 2, 3, 4}  # the overdrive 5th never accelerates best


@pytest.mark.parametrize("name,t100_range,top_range_kmh", [
    ("compact_bev", (8.0, 14.0), (130.0, 170.0)),  # 2013 Leaf: ≈ 10 s 0–60 mph, 150 km/h limited
    ("bolt_ev_coastdown", (6.0, 12.0), (140.0, 200.0)),
    ("midsize_conventional", (8.0, 14.0), (170.0, 230.0)),
    # series hybrid: traction by its 60 kW motor, fed by the battery (40 kW) + genset; the motor's
    # maximum speed through the 6.0 final drive caps the top speed (≈ 150 km/h)
    ("series_hev", (8.0, 16.0), (130.0, 170.0)),
])
def test_bundled_vehicles_plausible(name, t100_range, top_range_kmh):
    s = performance(name).summary()
    assert t100_range[0] < s["t_0_100_kmh_s"] < t100_range[1]
    assert top_range_kmh[0] < 3.6 * s["top_speed_mps"] < top_range_kmh[1]
    assert s["t_0_60_mph_s"] < s["t_0_100_kmh_s"] < s["quarter_mile_s"]


def test_trike_never_reaches_100():
    s = performance("lev_trike").summary()
    assert s["t_0_100_kmh_s"] is None and s["t_0_60_mph_s"] is None
    # top speed: the DC machine's back-EMF reaches the supply (≈ no-load speed) less the road load
    veh = load_vehicle("lev_trike")
    v_noload = veh.motor.supply_voltage_v / veh.motor.k_nm_per_a * veh.wheel.radius_m
    assert 0.85 * v_noload < s["top_speed_mps"] < v_noload
    assert s["quarter_mile_s"] > QUARTER_MILE_M / s["top_speed_mps"]


def test_more_mass_is_slower():
    veh = load_vehicle("compact_bev")
    heavy = replace(veh, road=replace(veh.road, mass_kg=veh.road.mass_kg + 300.0))
    assert performance(heavy).t_0_100_kmh_s[0] > performance(veh).t_0_100_kmh_s[0]


def test_cli_perf():
    g = QsimGroup()
    g.add_command(perf)
    r = CliRunner().invoke(g, ["perf", "compact_bev", "--format", "json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.output)
    assert {"t_0_100_kmh_s", "t_0_60_mph_s", "quarter_mile_s", "top_speed_mps", "max_grade",
            "speed_on_grade_mps"} <= set(s)
    r = CliRunner().invoke(g, ["perf", "lev_trike"])
    assert r.exit_code == 0 and "not reached" in r.output
    r = CliRunner().invoke(g, ["perf", "compact_bev", "--grade", "2"])
    assert r.exit_code == 1 and r.output.startswith("Error: --grade must be")
