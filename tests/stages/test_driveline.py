"""The driveline stages: wheel (qsim.stages.wheel), brakes (qsim.stages.brakes), gear stages (qsim.stages.driveline),
clutch (qsim.stages.clutch) and gear choice (qsim.stages.gearbox).

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from builders import G
from qsim.core.cycle import Intervals
from qsim.core.maps import Map2D
from qsim.stages.brakes import BrakeParams, split
from qsim.stages.clutch import clutch
from qsim.stages.driveline import GearStageParams, gear_stage, wheel_torque_limit
from qsim.stages.gearbox import choose, neutral, prescribed
from qsim.stages.wheel import WheelParams, wheel


def arr(*x):
    return np.array(x, dtype=float)


# ------------------------------------------------------------------------------------ wheel


def test_wheel_torque_speed_and_adhesion():
    p = WheelParams(radius_m=0.3, adhesion_coefficient=0.8, driven_mass_kg=900.0)
    f = arr(1000.0, 7000.0, 7100.0, -9000.0)
    v = arr(10.0, 10.0, 10.0, 10.0)
    w = wheel(p, f, v)
    np.testing.assert_allclose(w.torque_nm, f * 0.3)
    np.testing.assert_allclose(w.speed_radps, v / 0.3)
    np.testing.assert_allclose(w.power_w, f * v, rtol=1e-14)  # T·ω = F·v
    limit = 0.8 * 900.0 * G  # μ·m_driven·g = 7060.8 N
    # only traction beyond μ·m·g slips; braking is shared with the undriven axle and not a trace miss
    np.testing.assert_array_equal(w.over_adhesion, [False, False, True, False])
    assert w.adhesion_limit_n == pytest.approx(limit)


# ------------------------------------------------------------------------------------ brakes


def test_brake_split_by_hand():
    p = BrakeParams(regen_share=0.6, regen_min_speed_mps=2.0)
    t_w = arr(100.0, -1000.0, -1000.0, -1000.0)
    w_w = arr(30.0, 30.0, 30.0, 3.0)
    v = arr(9.0, 9.0, 9.0, 1.0)
    lim = arr(-800.0, -800.0, -400.0, -800.0)
    b = split(p, t_w, w_w, v, lim)
    # traction passes; braking: driven-axle share 600 N·m, capped by the powertrain limit; below
    # the minimum speed nothing is recovered
    np.testing.assert_allclose(b.drive_torque_nm, [100.0, -600.0, -400.0, 0.0])
    np.testing.assert_allclose(b.friction_torque_nm, [0.0, -400.0, -600.0, -1000.0])
    np.testing.assert_allclose(b.friction_loss_w, [0.0, 400 * 30, 600 * 30, 1000 * 3])
    np.testing.assert_allclose(b.drive_torque_nm + b.friction_torque_nm, t_w)  # torque conserved


# ------------------------------------------------------------------------------------ gear stages


def test_constant_efficiency_stage_by_hand():
    p = GearStageParams(efficiency=0.95)
    g = gear_stage(p, 8.0, arr(400.0, -400.0, 0.0), arr(50.0, 50.0, 50.0))
    np.testing.assert_allclose(g.input_speed_radps, 400.0)
    # to the wheels T_in = T_o/(i·η); back from the wheels T_in = T_o·η/i
    np.testing.assert_allclose(g.input_torque_nm, [400 / 8 / 0.95, -400 * 0.95 / 8, 0.0], rtol=1e-14)
    np.testing.assert_allclose(g.loss_w, [400 * 50 * (1 / 0.95 - 1), 400 * 50 * 0.05, 0.0], rtol=1e-12)


def test_a_direct_drive_passes_torque_and_speed_through():
    # ratio 1, efficiency 1, no spin loss (a BEV without a gearbox): nothing changes, nothing is lost,
    # for one interval array or a stack of variants
    for t_out, w_out in ((arr(250.0, -80.0, 0.0), arr(300.0, 0.0, 12.0)),
                         (np.array([[10.0, -5.0]]), np.array([[3.0, 4.0], [5.0, 6.0]]))):
        g = gear_stage(GearStageParams(), 1.0, t_out, w_out)
        np.testing.assert_array_equal(np.broadcast_to(g.input_torque_nm, g.loss_w.shape),
                                      np.broadcast_to(t_out, g.loss_w.shape))
        np.testing.assert_array_equal(g.input_speed_radps, w_out)
        assert g.loss_w.shape == np.broadcast_shapes(t_out.shape, w_out.shape) and not g.loss_w.any()


def test_spin_loss_only_while_turning():
    p = GearStageParams(efficiency=1.0, spin_loss_w=150.0)
    g = gear_stage(p, 4.0, arr(100.0, 0.0, 50.0), arr(10.0, 10.0, 0.0))
    np.testing.assert_allclose(g.loss_w, [150.0, 150.0, 0.0], rtol=1e-12)
    assert g.input_torque_nm[1] == pytest.approx(150.0 / 40.0)


def test_torque_loss_map_opposes_rotation_both_ways():
    loss_map = Map2D(arr(0.0, 1000.0), arr(-500.0, 500.0), np.full((2, 2), 2.0), z_name="loss_torque_nm")
    p = GearStageParams(loss_map=loss_map)
    g = gear_stage(p, 3.0, arr(300.0, -300.0), arr(20.0, 20.0))
    # T_in = T_o/i + T_loss: motoring needs 2 N·m more, regeneration delivers 2 N·m less
    np.testing.assert_allclose(g.input_torque_nm, [102.0, -98.0])
    np.testing.assert_allclose(g.loss_w, [2.0 * 60.0, 2.0 * 60.0], rtol=1e-12)


@settings(max_examples=100, deadline=None)
# (no subnormal torques or speeds: the relative round-off bound below underflows to 0 for them)
@given(st.floats(0.01, 1.0), st.floats(0.1, 20.0), st.floats(-5000, 5000, allow_subnormal=False),
       st.floats(0, 300, allow_subnormal=False), st.floats(0, 500))
def test_efficiency_at_most_one_means_stage_loss_never_negative(eta, ratio, t_out, w_out, spin):
    g = gear_stage(GearStageParams(efficiency=eta, spin_loss_w=spin), ratio, arr(t_out), arr(w_out))
    assert g.loss_w[0] >= -1e-9 * (abs(t_out * w_out) + spin)  # round-off of T_in·ω_in - T_o·ω_o


@pytest.mark.parametrize("eta", [0.9, np.array([0.97, 0.93])])
def test_regen_torque_limit_maps_back_through_the_stage(eta):
    # the wheel torque that makes the machine see exactly its (negative) limit
    p = GearStageParams(efficiency=eta)
    ratio = np.array([7.0, 3.0]) if np.ndim(eta) else 7.0
    t_in_lim = arr(-120.0, -120.0)
    t_out = wheel_torque_limit(p, ratio, t_in_lim)
    g = gear_stage(p, ratio, t_out, arr(30.0, 30.0))
    np.testing.assert_allclose(g.input_torque_nm, t_in_lim, rtol=1e-13)


# ------------------------------------------------------------------------------------ clutch


def test_clutch_modes_and_slip_loss_by_hand():
    idle = 80.0
    t_g = arr(50.0, 50.0, -10.0, 50.0, 50.0, 50.0)
    w_g = arr(20.0, 100.0, 20.0, 0.0, 20.0, 100.0)
    neu = np.array([False, False, False, False, True, True])
    c = clutch(t_g, w_g, neu, idle)
    # launch below idle: the engine turns at idle and carries the torque; slip loss T·Δω
    assert c.slipping.tolist() == [True, False, False, False, False, False]
    assert c.slip_loss_w[0] == pytest.approx(50.0 * (80.0 - 20.0))
    assert c.engine_speed_radps[0] == idle and c.torque_nm[0] == 50.0
    # closed above idle: engine = gearbox
    assert c.engine_speed_radps[1] == 100.0 and c.torque_nm[1] == 50.0 and c.slip_loss_w[1] == 0.0
    # open: braking below idle, at standstill, in neutral — the engine idles and carries nothing
    assert c.open.tolist() == [False, False, True, True, True, True]
    np.testing.assert_allclose(c.torque_nm[2:], 0.0)
    np.testing.assert_allclose(c.engine_speed_radps[2:], idle)
    # a positive demand an open clutch cannot carry
    np.testing.assert_allclose(c.unmet_torque_nm, [0, 0, 0, 50, 50, 50])


def test_clutch_launch_speed_above_idle():
    c = clutch(arr(40.0), arr(90.0), np.array([False]), 80.0, launch_speed_radps=120.0)
    assert bool(c.slipping[0]) and c.slip_loss_w[0] == pytest.approx(40.0 * 30.0)


# ------------------------------------------------------------------------------------ gear choice


def _veh(n_gears, shift="min_fuel", upshift=None):
    return SimpleNamespace(gear_ratios=np.arange(n_gears, 0, -1.0), shift=shift,
                           upshift_speeds_mps=None if upshift is None else np.asarray(upshift))


def _iv(speed, gear=None):
    speed = np.asarray(speed, dtype=float)
    n = speed.size
    return Intervals(time_s=np.arange(1.0, n + 1), dt_s=np.ones(n), speed_mps=speed, accel_mps2=np.zeros(n),
                     grade_rad=np.zeros(n), wind_mps=np.zeros(n),
                     gear=None if gear is None else np.asarray(gear, dtype=np.int64))


def test_schedule_picks_one_plus_the_upshifts_passed():
    veh = _veh(3, "schedule", [5.0, 12.0])
    iv = _iv([0.0, 4.9, 5.0, 11.0, 12.0, 30.0])
    idx = prescribed(veh, iv)
    np.testing.assert_array_equal(idx + 1, [1, 1, 2, 2, 3, 3])


def test_cycle_gear_column_and_neutral():
    veh = _veh(3, "cycle")
    iv = _iv([0, 3, 6, 6], gear=[0, 1, 3, 0])
    idx = prescribed(veh, iv)
    np.testing.assert_array_equal(idx + 1, [1, 1, 3, 1])  # neutral evaluates gear 1 with the clutch open
    np.testing.assert_array_equal(neutral(veh, iv), [True, False, False, True])


def test_min_cost_picks_the_cheapest_feasible_gear():
    cost = np.array([[1.0, 5.0, 2.0], [2.0, 1.0, 3.0], [0.5, 9.0, 4.0]])
    bad = np.array([[False, False, True], [False, False, True], [True, False, True]])
    assert prescribed(_veh(3), _iv([5, 5, 5])) is None  # min_fuel: chosen after the run
    idx = choose(cost, bad, (3, 3))
    # interval 0: gear 3 is cheapest but infeasible → gear 1; interval 1: gear 2; interval 2: no gear
    # is feasible → the cheapest
    np.testing.assert_array_equal(idx, [0, 1, 0])
