"""Brake blending of the conventional car (issue 21, defects 1–3 found by re-implementing qsim's
stated conventions independently).

The rule (README, "Brake blending"): a braking demand at the wheels is first met by the driveline's
own losses (final drive and gearbox efficiency and spin loss) and the engine's closed-throttle drag
less the shaft loads it drives; the friction brakes take only what remains. Engine braking is not
blended by the brake balance (``brakes.regen_share`` applies to machines that recover energy), so
the friction brakes never act while the engine fires above idle — unless the driveline's drag
alone exceeds the demand (then there is no friction braking either).
"""

from __future__ import annotations

import numpy as np
import pytest

import qsim
from builders import conventional_file, cycle
from qsim.stages import engine as engine_stage


def _idle_fuel_gps(veh, flows):
    """The fuel rate of the engine idling with the same shaft load (accessories, alternator), g/s."""
    e = veh.engine
    load_w = np.broadcast_to(flows.accessories.shaft_power_w, np.shape(flows.engine.fuel_rate_gps))
    w = np.full(np.shape(load_w), e.idle_speed_radps)
    idle = engine_stage.fuel_rate(e, w, load_w / w)
    return np.full_like(idle, e.idle_fuel_rate_gps) if e.idle_fuel_rate_gps is not None else idle


def _fired_while_braking(veh, flows) -> int:
    fric = np.asarray(flows.power_w["friction_brakes"]) > 1e-9
    above = flows.engine.fuel_rate_gps > _idle_fuel_gps(veh, flows) * (1 + 1e-9) + 1e-12
    return int(np.sum(fric & above))


@pytest.mark.parametrize("vehicle", ["midsize_conventional", "midsize_conventional_powernet"])
@pytest.mark.parametrize("spin_w", [0.0, 300.0])
@pytest.mark.parametrize("cyc", ["udds", "nedc", "us06", "wltc_class3b"])
def test_no_fuel_above_idle_while_the_friction_brakes_act(vehicle, spin_w, cyc):
    # on main: 48 intervals of midsize_conventional on UDDS without spin loss, 116 with 300 W
    veh = qsim.load_vehicle(vehicle, {"gearbox.spin_loss_w": spin_w, "final_drive.spin_loss_w": spin_w / 3})
    r = qsim.simulate(veh, cyc)
    assert np.sum(r.flows.power_w["friction_brakes"]) > 0.0  # (the cycle brakes beyond the engine's drag)
    assert _fired_while_braking(veh, r.flows) == 0


def test_engine_braking_is_not_limited_by_the_brake_balance():
    # the engine's drag brakes the driven axle whatever the balance; the friction brakes (on both
    # axles) take only what it leaves, so the balance changes no energy of a conventional car
    fuel = [qsim.simulate(qsim.load_vehicle("midsize_conventional", {"brakes.regen_share": s}), "udds").summary()["fuel_g"]
            for s in (0.3, 0.65, 1.0)]
    assert fuel[0] == pytest.approx(fuel[2], rel=1e-12)
    assert fuel[1] == pytest.approx(fuel[2], rel=1e-12)


def test_a_spin_loss_is_covered_by_braking_before_the_friction_brakes(tmp_path):
    """Hand-computed: one gear i_g = 3.5, η_g = 0.97, final drive i_fd = 4, η_fd = 0.96, spin losses
    P_g at the gearbox input and P_fd at the final-drive input, engine drag T_d = −20 N·m, no
    accessories. In a hard deceleration (engine at its drag, friction brakes on) the wheel torque the
    powertrain takes is ``T_w = ((T_d − P_g/ω_e)·i_g/η_g − P_fd/ω_fd)·i_fd/η_fd``."""
    p_g, p_fd = 300.0, 100.0
    path = conventional_file(tmp_path, {"gearbox.spin_loss_w": p_g, "final_drive.spin_loss_w": p_fd})
    veh = qsim.load_vehicle(path)
    r = qsim.simulate(veh, cycle([0.0, 1.0, 2.0], [20.0, 16.0, 12.0]))
    f = r.flows
    w_wheel = f.wheel.speed_radps
    w_fd, w_e = w_wheel * 4.0, w_wheel * 4.0 * 3.5
    expected = ((-20.0 - p_g / w_e) * 3.5 / 0.97 - p_fd / w_fd) * 4.0 / 0.96
    np.testing.assert_allclose(f.brakes.drive_torque_nm, expected, rtol=1e-12)
    assert np.all(f.brakes.friction_torque_nm < 0.0)
    np.testing.assert_allclose(f.engine.torque_nm, -20.0, rtol=1e-9)
    np.testing.assert_array_equal(f.engine.fuel_rate_gps, 0.0)  # cut off at the drag


def test_a_light_deceleration_is_met_by_the_driveline_alone(tmp_path):
    """A demand the driveline's drag exceeds: no friction braking; the engine covers the rest."""
    # 10 m/s, −0.5 m/s²: the wheels give ~2.9 kW back, the gearbox's spin loss takes 4 kW
    path = conventional_file(tmp_path, {"gearbox.spin_loss_w": 4000.0, "chassis.mass_kg": 800.0})
    r = qsim.simulate(qsim.load_vehicle(path), cycle([0.0, 1.0, 2.0], [10.0, 9.5, 9.0]))
    f = r.flows
    assert np.all(f.wheel.torque_nm < 0.0)
    np.testing.assert_array_equal(f.brakes.friction_torque_nm, 0.0)
    assert np.all(f.engine.fuel_rate_gps > 0.0)


# ---------------------------------------------------------------------------- defect 2: overrun

def test_a_zero_closed_throttle_curve_cuts_the_fuel_off_at_zero_torque(tmp_path):
    """An engine map without motoring data (drag 0): round-off torques (±2e-16) at the cut-off are
    overrun, so no fuel — not the map's zero-load fuel (+1.8 % on a small car before the fix)."""
    conventional_file(tmp_path, engine={"drag_torque_nm": 0.0})
    e = qsim.load_vehicle(tmp_path / "test_conventional.toml").engine
    w = np.array([100.0, 200.0, 300.0])
    t = np.array([2e-16, 1e-14, -2e-16])
    f = engine_stage.engine(e, t, w, np.zeros(3, dtype=bool), np.zeros(3, dtype=bool))
    np.testing.assert_array_equal(f.fuel_rate_gps, 0.0)
    # a real load (a millionth of the peak torque) is fuelled
    f = engine_stage.engine(e, np.full(3, 2e-4), w, np.zeros(3, dtype=bool), np.zeros(3, dtype=bool))
    assert np.all(f.fuel_rate_gps > 0.0)


def test_a_zero_drag_engine_brakes_nothing_and_burns_nothing_while_braking(tmp_path):
    path = conventional_file(tmp_path, engine={"drag_torque_nm": 0.0})
    veh = qsim.load_vehicle(path)
    r = qsim.simulate(veh, cycle([0.0, 1.0, 2.0, 3.0], [20.0, 17.0, 14.0, 11.0]))
    np.testing.assert_array_equal(r.flows.engine.fuel_rate_gps, 0.0)


# ---------------------------------------------------------------------------- defect 3: rotating mass

def test_rotating_mass_kg_keeps_the_machines_inertia_through_the_gears(tmp_path):
    """``chassis.rotating_mass_kg`` is the wheels' and driveline's equivalent mass; the engine's
    inertia J_e still counts as ``J_e·(i_g·i_fd/r)²`` per gear (hand-computed)."""
    path = conventional_file(tmp_path, {"chassis.rotating_mass_kg": 40.0, "engine.inertia_kgm2": 0.15,
                                        "gearbox.ratios": [3.5, 2.0, 1.0]})
    veh = qsim.load_vehicle(path)
    expected = 40.0 + 0.15 * (np.array([3.5, 2.0, 1.0]) * 4.0 / 0.3) ** 2
    np.testing.assert_allclose(veh.road.rotating_mass_kg, expected, rtol=1e-12)
    assert veh.road.fixed_rotating_mass_kg == 40.0


def test_rotating_mass_kg_with_driveline_inertias_is_refused(tmp_path):
    from qsim.core.errors import QsimError
    path = conventional_file(tmp_path, {"chassis.rotating_mass_kg": 40.0, "wheel.inertia_kgm2": 2.0})
    with pytest.raises(QsimError, match="rotating_mass_kg"):
        qsim.load_vehicle(path)
