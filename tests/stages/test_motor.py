"""qsim.stages.motor: the map, loss-model and DC-machine models, envelopes and limits.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import qsim
from builders import bev_file, cycle
from qsim.core.maps import Curve, Map2D, efficiency_to_loss
from qsim.stages.motor import MotorParams, loss_power, motor, torque_limits

W = np.array([0.0, 1.0, 600.0, 1200.0])
T = np.array([-400.0, -1.0, 0.0, 1.0, 400.0])
ENV_W = np.array([0.0, 1200.0])


def arr(*x):
    return np.array(x, dtype=float)


def map_motor(eta_grid, scale=1.0, **kw) -> MotorParams:
    return MotorParams(model="map", max_torque=Curve(ENV_W, np.full(2, 400.0)),
                       min_torque=Curve(ENV_W, np.full(2, -400.0)),
                       loss_map=Map2D(W, T, efficiency_to_loss(W, T, eta_grid)), torque_scale=scale, **kw)


def test_flat_map_electric_power_by_hand():
    m = map_motor(np.full((4, 5), 0.9))
    f = motor(m, arr(100.0, -100.0), arr(500.0, 500.0))
    # motoring draws T·ω/η, generating returns T·ω·η
    np.testing.assert_allclose(f.elec_power_w, [100 * 500 / 0.9, -100 * 500 * 0.9], rtol=1e-12)
    np.testing.assert_allclose(f.loss_w, f.elec_power_w - f.mech_power_w, rtol=1e-12)


def test_a_machine_at_rest_without_torque_has_no_loss():
    # the map's (0, 0) point is interpolated from its neighbours; a parked car must not dissipate
    m = map_motor(np.full((4, 5), 0.7))
    assert loss_power(m, arr(0.0), arr(0.0))[0] == 0.0
    # while turning or holding torque it does
    assert np.all(loss_power(m, arr(0.0, 300.0), arr(50.0, 0.0)) > 0.0)


def test_bundled_map_motor_at_rest_has_no_loss():
    veh = qsim.load_vehicle("compact_bev")
    assert loss_power(veh.motor, arr(0.0), arr(0.0))[0] == 0.0


def test_torque_scaling_keeps_efficiency_at_corresponding_points():
    # ADVISOR/QSS scaling: P_loss,s(ω, T) = s·P_loss(ω, T/s); the efficiency at (ω, s·T) of the scaled
    # machine is the efficiency at (ω, T) of the original
    rng = np.random.default_rng(7)
    eta = rng.uniform(0.6, 0.97, (4, 5))
    s = 1.7
    base, scaled = map_motor(eta), map_motor(eta, scale=s)
    w, t = arr(300.0, 900.0), arr(150.0, -250.0)
    p0 = motor(base, t, w)
    p1 = motor(scaled, s * t, w)
    np.testing.assert_allclose(p1.elec_power_w / p1.mech_power_w, p0.elec_power_w / p0.mech_power_w, rtol=1e-12)
    np.testing.assert_allclose(torque_limits(scaled, w)[0], s * 400.0)


def test_loss_model_by_hand():
    m = MotorParams(model="loss_model", max_torque=Curve(ENV_W, np.full(2, 300.0)),
                    min_torque=Curve(ENV_W, np.full(2, -300.0)), k_copper_w_per_nm2=0.02,
                    k_iron_w_per_radps=0.5, k_windage_w_per_radps3=1e-6, constant_loss_w=40.0)
    w, t = arr(400.0, 0.0, 100.0), arr(-80.0, 0.0, 0.0)
    expected = [0.02 * 6400 + 0.5 * 400 + 1e-6 * 400**3 + 40, 0.0, 0.5 * 100 + 1e-6 * 1e6 + 40]
    # C only applies while the machine is active
    np.testing.assert_allclose(loss_power(m, w, t), expected, rtol=1e-14)


def test_power_limit_caps_the_envelope():
    m = map_motor(np.full((4, 5), 0.9), max_power_w=60e3, max_regen_power_w=30e3)
    t_max, t_min = torque_limits(m, arr(100.0, 300.0))
    np.testing.assert_allclose(t_max, [400.0, 200.0])  # min(400, 60 kW/300)
    np.testing.assert_allclose(t_min, [-300.0, -100.0])  # max(-400, -30 kW/ω)
    f = motor(m, arr(350.0, 250.0, -150.0), arr(100.0, 300.0, 300.0))
    np.testing.assert_array_equal(f.over_torque, [False, True, True])
    np.testing.assert_array_equal(f.over_power, [False, True, True])


def test_speeds_located_once_give_the_lookups_each_makes_itself():
    # the chain locates a map machine's speeds once for the loss map and both envelope curves
    # (qsim.stages.motor.locate); each lookup must give what it gives locating on its own — inside the
    # map, at its nodes and beyond its top speed (clipped), with and without power limits
    m = qsim.load_vehicle("compact_bev").motor
    assert m._shared_speed_axis
    rng = np.random.default_rng(3)
    w = np.concatenate([rng.uniform(0.0, 1.2 * m.loss_map.x[-1], 400), m.loss_map.x, [0.0]])
    t = rng.uniform(-250.0, 250.0, w.size)
    cells = qsim.stages.motor.locate(m, w)
    for p in (m, dataclasses.replace(m, max_power_w=60e3, max_regen_power_w=40e3)):
        for got, want in zip(torque_limits(p, w, cells), torque_limits(p, w)):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-10)
        np.testing.assert_array_equal(loss_power(p, w, t, cells), loss_power(p, w, t))
        a, b = motor(p, t, w, cells=cells), motor(p, t, w)
        np.testing.assert_array_equal(a.over_torque, b.over_torque)
        np.testing.assert_array_equal(a.over_power, b.over_power)
    unshared = dataclasses.replace(m, max_torque=Curve(m.max_torque.x * 1.01, m.max_torque.y))
    assert not unshared._shared_speed_axis and qsim.stages.motor.locate(unshared, w) is None


# ------------------------------------------------------------------------------------ DC machine

KE_V_PER_KRPM = 147.96  # three-wheeler hub motor, measured back-EMF constant
K = KE_V_PER_KRPM / (1000 * 2 * math.pi / 60)  # V·s/rad = N·m/A (SI: torque and EMF constants agree)
R, I0, ETA_C = 0.42, 0.6, 0.95


def dc(**kw) -> MotorParams:
    base = {"model": "dc", "k_nm_per_a": K, "resistance_ohm": R, "no_load_current_a": I0, "max_current_a": 30.0,
            "supply_voltage_v": 48.0, "controller_efficiency": ETA_C}
    base.update(kw)
    return MotorParams(**base)


def test_dc_machine_equivalent_circuit_by_hand():
    w, t = 20.0, 15.0
    i = t / K + I0  # T = K·(I - I0)
    v = K * w + R * i  # back-EMF + armature drop
    p_bus = v * i / ETA_C  # the controller takes (1/η_c - 1) of the machine's electric power
    f = motor(dc(), arr(t), arr(w))
    assert f.elec_power_w[0] == pytest.approx(p_bus, rel=1e-12)
    # generating: the machine returns (K·ω + R·I)·I < 0 and the controller keeps (1 - η_c) of it
    t = -10.0
    i = t / K + I0
    p_bus = (K * w + R * i) * i * ETA_C
    assert motor(dc(), arr(t), arr(w)).elec_power_w[0] == pytest.approx(p_bus, rel=1e-12)


def test_dc_machine_envelope_from_current_and_voltage():
    t_max, t_min = torque_limits(dc(), arr(0.0, 25.0, 33.0))
    # current-limited at low speed; voltage-limited above: I ≤ (V - K·ω)/R
    i_volt = (48.0 - K * np.array([0.0, 25.0, 33.0])) / R
    expected = K * (np.minimum(30.0, np.maximum(i_volt, 0.0)) - I0)
    np.testing.assert_allclose(t_max, expected, rtol=1e-12)
    np.testing.assert_allclose(t_min, -K * 30.0)


def test_dc_constant_is_converted_from_v_per_krpm(tmp_path):
    path = bev_file(tmp_path, {"motor": {"model": "dc", "back_emf_v_per_krpm": KE_V_PER_KRPM, "resistance_ohm": R,
                                         "no_load_current_a": I0, "max_current_a": 30.0,
                                         "controller_efficiency": ETA_C}})
    veh = qsim.load_vehicle(path)
    assert veh.motor.k_nm_per_a == pytest.approx(K, rel=1e-12)
    assert veh.motor.k_nm_per_a == pytest.approx(1.412914, rel=1e-6)  # 147.96 V / 104.7198 rad/s
    # and it runs a short cycle with a closed balance
    r = qsim.simulate(veh, cycle([0, 1, 2, 3], [0.0, 1.0, 1.5, 0.0]))
    assert abs(r.summary()["balance_residual_j"]) <= 1e-9 * r.summary()["throughput_j"]
