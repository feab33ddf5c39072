"""Hand-computed cases of the limits that moved from the chain into their stages: the regeneration
torque limit, engine braking, the clutch's closing rule and the open-clutch driveline losses. Each
is a formula the compiled passes call too, so each is also checked on scalars."""

from __future__ import annotations

import numpy as np
import pytest

import qsim
from qsim.stages import clutch as clutch_stage
from qsim.stages import engine as engine_stage
from qsim.stages.motor import regen_torque_limit


def test_regeneration_is_limited_by_the_machine_the_brakes_and_the_bus():
    # machine −200 N·m, brake setting 150 N·m, bus takes 30 kW: at 100 rad/s the bus allows −300 N·m,
    # so the brake setting binds; at 300 rad/s the bus allows −100 N·m; at a standstill nothing
    t = regen_torque_limit(np.array([-200.0, -200.0, -200.0]), np.array([100.0, 300.0, 0.0]), 150.0, 30e3)
    np.testing.assert_array_equal(t, [-150.0, -100.0, 0.0])
    assert regen_torque_limit(-80.0, 100.0, 150.0, 30e3) == -80.0  # the machine's own limit (a scalar)


def _engine():
    return qsim.load_vehicle("midsize_conventional").engine


def test_engine_braking_is_the_drag_less_the_shaft_loads_where_the_clutch_is_closed():
    e = _engine()
    w = np.array([200.0, 300.0, 300.0])
    closed = np.array([True, True, False])
    drag = engine_stage.drag_torque(e, w)
    got = engine_stage.braking_torque(e, w, closed, lambda speed: 600.0 + 0.0 * speed)  # 600 W of accessories
    np.testing.assert_allclose(got[:2], drag[:2] - 600.0 / w[:2], rtol=1e-15)
    assert got[2] == 0.0 and np.all(got[:2] < 0.0)
    assert engine_stage.engine_braking(-20.0, 600.0, 300.0, True) == pytest.approx(-22.0)  # (a scalar)


def test_the_clutch_closes_in_gear_at_or_above_idle_and_launch_speed():
    w = np.array([70.0, 80.0, 100.0, 120.0])
    neutral = np.array([False, False, False, True])
    np.testing.assert_array_equal(clutch_stage.closes(w, neutral, 80.0), [False, True, True, False])
    np.testing.assert_array_equal(clutch_stage.closes(w, neutral, 80.0, 100.0), [False, False, True, False])


def test_an_open_clutch_driveline_takes_friction_braking_first_then_is_unserved():
    # driveline demands 500 W, 2 kW and −300 W with the clutch open; the friction brakes would take
    # 1 kW, 1 kW and 0.5 kW: they cover the demand up to that, the rest is unserved
    is_open = np.array([True, True, True, False])
    t, w = np.array([5.0, 20.0, -3.0, 10.0]), np.full(4, 100.0)
    friction, unserved = clutch_stage.open_driveline(is_open, t, w, np.array([1000.0, 1000.0, 500.0, 700.0]))
    np.testing.assert_array_equal(friction, [500.0, 0.0, 500.0, 700.0])
    np.testing.assert_array_equal(unserved, [0.0, 1000.0, 0.0, 0.0])
