"""FASTSim's component models as ordinary qsim models (issue 21), each on a hand-computed case:
the motor's efficiency over the output-power fraction, the constant-efficiency battery, and the
vehicle's gravitational acceleration."""

from __future__ import annotations

import numpy as np
import pytest

import qsim
from builders import bev_file, cycle
from qsim.battery.constant import ConstantEfficiencyParams, constant_efficiency, pack
from qsim.core.maps import Curve
from qsim.stages import motor as motor_stage

CURVE = Curve(np.array([0.0, 0.1, 1.0]), np.array([0.8, 0.9, 0.95]), x_name="power_fraction", y_name="efficiency")


def _machine(regen_at_zero: bool) -> motor_stage.MotorParams:
    w = np.array([0.0, 1000.0])
    return motor_stage.MotorParams(model="power_fraction", max_torque=Curve(w, np.full(2, 500.0)),
                                   min_torque=Curve(w, np.full(2, -500.0)), max_power_w=100e3,
                                   max_regen_power_w=100e3, max_speed_radps=1000.0, efficiency_curve=CURVE,
                                   regen_at_zero_power=regen_at_zero)


@pytest.mark.parametrize("regen_at_zero", [False, True])
def test_power_fraction_motor_by_hand(regen_at_zero):
    # 100 N·m at 200 rad/s = 20 kW, x = 0.2: η = 0.9 + (0.2 − 0.1)/0.9·0.05 = 0.90556
    m = _machine(regen_at_zero)
    f = motor_stage.motor(m, np.array([100.0, -100.0, 0.0]), np.array([200.0, 200.0, 200.0]))
    eta = 0.9 + 0.1 / 0.9 * 0.05
    eta_g = 0.8 if regen_at_zero else eta
    np.testing.assert_allclose(f.elec_power_w, [20e3 / eta, -20e3 * eta_g, 0.0], rtol=1e-12)
    np.testing.assert_allclose(f.loss_w, [20e3 * (1 / eta - 1), 20e3 * (1 - eta_g), 0.0], rtol=1e-12, atol=1e-12)
    # the power limit: 100 kW at 250 rad/s is 400 N·m (below the 500 N·m torque limit)
    t_max, t_min = motor_stage.torque_limits(m, np.array([250.0]))
    np.testing.assert_allclose([t_max[0], t_min[0]], [400.0, -400.0])


def test_constant_efficiency_battery_by_hand():
    p = ConstantEfficiencyParams(energy_capacity_j=3.6e6, efficiency=0.9, nominal_voltage_v=400.0)
    lim = pack(p, 0.1, 0.95, 50e3, 20e3)
    b = constant_efficiency(p, lim, np.array([9000.0, -9000.0, 30e3]), np.array([10.0, 10.0, 1.0]), 0.9)
    np.testing.assert_allclose(b.chemical_power_w, [10000.0, -8100.0, 30e3 / 0.9])
    np.testing.assert_allclose(b.internal_loss_w, [1000.0, 900.0, 30e3 / 0.9 - 30e3])
    np.testing.assert_allclose(b.soc, [0.9 - 1e5 / 3.6e6, 0.9 - 1e5 / 3.6e6 + 81e3 / 3.6e6,
                                       0.9 - 1e5 / 3.6e6 + 81e3 / 3.6e6 - 30e3 / 0.9 / 3.6e6])
    np.testing.assert_allclose(b.current_a, [22.5, -22.5, 75.0])
    assert not b.over_power.any()
    assert lim.capacity_c * 400.0 == pytest.approx(3.6e6)


def test_gravity_is_a_vehicle_constant(tmp_path):
    """Rolling resistance ``c_r·m·g`` at a constant 10 m/s for 10 s: g = 9.8 (FASTSim) against 9.81 (QSS)."""
    cyc = cycle(np.arange(11.0), np.full(11, 10.0))
    energies = {}
    for g in (9.8, 9.81):
        r = qsim.simulate(qsim.load_vehicle(bev_file(tmp_path, {"chassis.gravity_mps2": g})), cyc)
        energies[g] = r.losses()["rolling"]
        assert energies[g] == pytest.approx(0.01 * 1500.0 * g * 100.0, rel=1e-12)
    # the default is standard gravity
    r = qsim.simulate(qsim.load_vehicle(bev_file(tmp_path)), cyc)
    assert r.losses()["rolling"] == pytest.approx(0.01 * 1500.0 * 9.80665 * 100.0, rel=1e-12)


def test_gravity_scales_the_adhesion_limit(tmp_path):
    veh = qsim.load_vehicle(bev_file(tmp_path, {"chassis.gravity_mps2": 9.8, "wheel.adhesion_coefficient": 0.5}))
    r = qsim.simulate(veh, cycle([0.0, 1.0], [0.0, 1.0]))
    assert r.flows.wheel.adhesion_limit_n == pytest.approx(0.5 * 1500.0 * 0.6 * 9.8, rel=1e-12)


def _power_fraction_car(tmp_path, while_braking: str) -> qsim.Vehicle:
    (tmp_path / "eng_eff.csv").write_text("power_fraction,efficiency\n0.0,0.1\n0.1,0.3\n1.0,0.35\n", encoding="utf-8")
    from builders import conventional_file
    path = conventional_file(tmp_path, {
        "engine": {"model": "power_fraction", "efficiency_curve": "eng_eff.csv", "max_power_w": 100e3,
                   "idle_speed_radps": 0.01, "max_speed_radps": 1000.0, "fuel": "custom", "lhv_jpkg": 40e6,
                   "density_kgpl": 0.75, "co2_gpg": 3.1},
        "gearbox.ratios": [1.0], "accessories.mechanical_power_w": 1000.0,
        "accessories.while_braking": while_braking})
    return qsim.load_vehicle(path)


def test_power_fraction_engine_by_hand(tmp_path):
    """20 kW at any speed, x = 0.2: η = 0.3 + 0.1/0.9·0.05; fuel ``P/η/LHV``; idling with the 1 kW
    accessories, x = 0.01: η = 0.1 + 0.1·0.2 = 0.12."""
    from qsim.stages import engine as engine_stage
    e = _power_fraction_car(tmp_path, "from_braking").engine
    for w in (100.0, 400.0):
        rate = engine_stage.fuel_rate(e, np.array([w]), np.array([20e3 / w]))
        assert rate[0] == pytest.approx(20e3 / (0.3 + 0.1 / 0.9 * 0.05) / 40e6 * 1e3, rel=1e-12)
    f = engine_stage.engine(e, np.array([1000.0 / 0.01, -5.0]), np.array([0.01, 300.0]),
                            np.array([True, False]), np.array([True, False]))
    assert f.fuel_rate_gps[0] == pytest.approx(1000.0 / 0.12 / 40e6 * 1e3, rel=1e-12)
    assert f.fuel_rate_gps[1] == 0.0  # no fuel for a negative power


@pytest.mark.parametrize("while_braking", ["from_braking", "from_fuel"])
def test_accessories_while_braking(tmp_path, while_braking):
    """A hard stop from 20 m/s: qsim's default drives the 1 kW accessories from the braking (no fuel);
    FASTSim's convention fires the engine for them: 1 kW at x = 0.01, η = 0.12, for each second."""
    veh = _power_fraction_car(tmp_path, while_braking)
    r = qsim.simulate(veh, cycle([0.0, 1.0, 2.0, 3.0], [20.0, 15.0, 10.0, 5.0]))
    assert np.all(r.flows.brakes.friction_torque_nm < 0.0)
    expected = 0.0 if while_braking == "from_braking" else 1000.0 / 0.12 / 40e6 * 1e3
    np.testing.assert_allclose(r.flows.engine.fuel_rate_gps, expected, rtol=1e-9)


# ---------------------------------------------------------------- the QSS Toolbox's engine conventions

def _willans(tmp_path, engine: dict | None = None, changes: dict | None = None) -> qsim.Vehicle:
    from builders import conventional_file
    return qsim.load_vehicle(conventional_file(tmp_path, {**{f"engine.{k}": v for k, v in (engine or {}).items()},
                                                          **(changes or {})}))


def _run(veh, t, w, idling=False, standstill=False):
    from qsim.stages import engine as engine_stage
    n = np.size(t)
    return engine_stage.engine(veh.engine, np.asarray(t, dtype=float), np.asarray(w, dtype=float),
                               np.full(n, idling), np.full(n, standstill)).fuel_rate_gps


def test_qss_fuel_cut_below_a_torque_threshold(tmp_path):
    """Willans engine ṁ = (T + 10)·ω/(0.4·LHV): cut below 5 N·m, fuelled at 7 N·m; idling keeps its fuel."""
    from builders import willans_fuel_gps
    veh = _willans(tmp_path, {"fuel_cut_torque_nm": 5.0})
    np.testing.assert_allclose(_run(veh, [3.0, 7.0, -10.0], [200.0] * 3), [0.0, willans_fuel_gps(200.0, 7.0), 0.0],
                               rtol=1e-12)
    assert _run(veh, [3.0], [80.0], idling=True)[0] == pytest.approx(willans_fuel_gps(80.0, 3.0), rel=1e-12)
    # qsim's default cuts only at the drag torque: 3 N·m is fired
    assert _run(_willans(tmp_path), [3.0], [200.0])[0] == pytest.approx(willans_fuel_gps(200.0, 3.0), rel=1e-12)


def test_qss_idle_fuel_given_as_a_power(tmp_path):
    from builders import GASOLINE_LHV_JPKG
    veh = _willans(tmp_path, {"idle_fuel_power_w": 2000.0})
    assert veh.engine.idle_fuel_rate_gps == pytest.approx(2000.0 / GASOLINE_LHV_JPKG * 1e3, rel=1e-12)
    assert _run(veh, [1.0], [80.0], idling=True)[0] == pytest.approx(2000.0 / GASOLINE_LHV_JPKG * 1e3, rel=1e-12)


def test_qss_accessories_as_a_fuel_power(tmp_path):
    """500 W of fuel power on top of the map while the engine runs; none with the engine stopped."""
    from builders import GASOLINE_LHV_JPKG, willans_fuel_gps
    veh = _willans(tmp_path, {"accessory_fuel_power_w": 500.0, "stop_at_standstill": True})
    extra = 500.0 / GASOLINE_LHV_JPKG * 1e3
    assert _run(veh, [50.0], [200.0])[0] == pytest.approx(willans_fuel_gps(200.0, 50.0) + extra, rel=1e-12)
    assert _run(veh, [0.0], [0.0], idling=True, standstill=True)[0] == 0.0
    # the energy audit closes: the extra fuel is on the engine's loss line
    r = qsim.simulate(veh, cycle([0.0, 1.0, 2.0, 3.0], [0.0, 5.0, 10.0, 10.0]))
    s = r.summary()
    assert abs(s["balance_residual_j"]) < 1e-9 * s["throughput_j"]
