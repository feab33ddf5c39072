"""The torque converter stage (qsim.stages.converter): hand-computed points of the generic
characteristic (maps/TC_GENERIC.csv), the locked converter, the idle (creep) branch, and invariants.

The generic curves are, by their derivation (the file's header): TR(ν) = 2 − ν/0.87 below the
coupling point 0.87 and 1 above; K = 17 rad/s/√(N·m) up to ν = 0.6. Points chosen on the tabulated
nodes or in the linear stretches are exact on the fine table up to its interpolation of the
inverse ``q⁻¹``: tolerances ``rel=1e-5`` are that table's resolution (2001 points; the speed ratio
from q⁻¹ moves by less than 1e-6 there), ``1e-12`` is round-off.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qsim.io import map_files
from qsim.io.resources import locate
from qsim.stages import converter as tc

K_S, TR_S, NU_C, IDLE = 17.0, 2.0, 0.87, 80.0


@pytest.fixture(scope="module")
def curves():
    return map_files.converter_curves(*locate("TC_GENERIC", "maps"))


def _run(c, t_t, w_t, locked=False, decoupled=False, slip=0.0):
    t = np.atleast_1d(np.asarray(t_t, dtype=float))
    w = np.atleast_1d(np.asarray(w_t, dtype=float))
    shape = np.broadcast_shapes(t.shape, w.shape)
    return tc.converter(c, np.broadcast_to(t, shape), np.broadcast_to(w, shape), IDLE,
                        np.full(shape, locked), np.full(shape, decoupled), slip)


def test_the_generic_characteristic_is_what_its_derivation_says(curves):
    assert curves.stall_torque_ratio == 2.0
    assert curves.stall_k_factor == pytest.approx(K_S, rel=1e-12)
    i = np.searchsorted(curves.nu, 0.5)
    assert curves.torque_ratio[i] == pytest.approx(TR_S - (TR_S - 1) * curves.nu[i] / NU_C, rel=1e-12)


def test_at_stall_the_converter_multiplies_torque_by_its_stall_ratio(curves):
    # turbine held (vehicle at rest, brake released into a launch): ω_t = 0, T_t = 200 N·m
    f = _run(curves, 200.0, 0.0)
    t_p = 200.0 / TR_S  # 100 N·m from the engine
    w_p = K_S * np.sqrt(t_p)  # 170 rad/s: the stall speed at this torque
    assert f.speed_ratio[0] == 0.0 and f.torque_ratio[0] == TR_S
    assert f.pump_torque_nm[0] == pytest.approx(t_p, rel=1e-12)
    assert f.pump_speed_radps[0] == pytest.approx(w_p, rel=1e-12)
    assert f.turbine_torque_nm[0] / f.pump_torque_nm[0] == pytest.approx(TR_S, rel=1e-12)
    # loss = input power − output power = T_p·ω_p − T_t·0
    assert f.loss_w[0] == pytest.approx(t_p * w_p, rel=1e-12)
    assert f.creep_brake_w[0] == 0.0


def test_an_open_converter_in_the_flat_capacity_range_by_hand(curves):
    # pick ν = 0.4, T_t = 150: T_p = T_t/TR(0.4), ω_p = K√T_p, ω_t = ν·ω_p; solve back from (T_t, ω_t)
    nu = 0.4
    tr = TR_S - (TR_S - 1) * nu / NU_C
    t_p = 150.0 / tr
    w_p = K_S * np.sqrt(t_p)
    f = _run(curves, 150.0, nu * w_p)
    assert f.speed_ratio[0] == pytest.approx(nu, rel=1e-5)
    assert f.pump_speed_radps[0] == pytest.approx(w_p, rel=1e-5)
    assert f.pump_torque_nm[0] == pytest.approx(t_p, rel=1e-5)
    assert f.loss_w[0] == pytest.approx(t_p * w_p - 150.0 * nu * w_p, rel=1e-5)
    # the balance of the stage itself is exact: loss = pump power − turbine power
    assert f.loss_w[0] == pytest.approx(f.pump_torque_nm[0] * f.pump_speed_radps[0]
                                        - f.turbine_torque_nm[0] * nu * w_p, rel=1e-12)


def test_a_locked_converter_transmits_without_loss(curves):
    f = _run(curves, [150.0, -30.0], [200.0, 300.0], locked=True)
    np.testing.assert_array_equal(f.pump_torque_nm, [150.0, -30.0])
    np.testing.assert_array_equal(f.pump_speed_radps, [200.0, 300.0])
    np.testing.assert_array_equal(f.loss_w, [0.0, 0.0])
    # with a controlled slip: the loss is T·slip
    g = _run(curves, 150.0, 200.0, locked=True, slip=5.0)
    assert g.pump_speed_radps[0] == 205.0 and g.loss_w[0] == pytest.approx(150.0 * 5.0, rel=1e-12)


def test_idling_in_drive_at_a_stop_loads_the_engine_with_the_stall_capacity(curves):
    f = _run(curves, 0.0, 0.0)
    assert f.pump_speed_radps[0] == IDLE
    assert f.pump_torque_nm[0] == pytest.approx((IDLE / K_S) ** 2, rel=1e-12)  # 22.1 N·m
    assert f.turbine_torque_nm[0] == pytest.approx(TR_S * (IDLE / K_S) ** 2, rel=1e-12)  # held by the brakes
    assert f.creep_brake_w[0] == 0.0  # at rest the brakes do no work
    n = _run(curves, 0.0, 0.0, decoupled=True)  # neutral at stop
    assert n.pump_torque_nm[0] == 0.0 and n.loss_w[0] == 0.0


def test_creep_while_rolling_goes_to_the_brakes_and_overrun_transmits_nothing(curves):
    f = _run(curves, [0.0, 0.0], [40.0, 1.2 * IDLE])
    nu = 40.0 / IDLE
    tr = TR_S - (TR_S - 1) * nu / NU_C
    t_p = (IDLE / K_S) ** 2
    assert f.pump_torque_nm[0] == pytest.approx(t_p, rel=1e-12)
    assert f.creep_brake_w[0] == pytest.approx(tr * t_p * 40.0, rel=1e-12)
    assert f.pump_torque_nm[1] == 0.0 and f.loss_w[1] == 0.0  # ν > 1: no engine braking when open


def test_the_idle_branch_joins_the_driven_one_continuously(curves):
    w_t = 40.0
    nu = w_t / IDLE  # 0.5: in the flat-capacity range
    t_at_idle = (TR_S - (TR_S - 1) * nu / NU_C) * (IDLE / K_S) ** 2  # the demand that puts ω_p at idle
    f = _run(curves, [t_at_idle * (1 - 1e-9), t_at_idle * (1 + 1e-9)], w_t)
    np.testing.assert_allclose(f.pump_speed_radps, IDLE, rtol=1e-5)
    np.testing.assert_allclose(f.pump_torque_nm, f.pump_torque_nm[0], rtol=1e-5)


@settings(max_examples=200, deadline=None)
@given(st.floats(-100.0, 500.0), st.floats(0.0, 700.0), st.booleans(), st.floats(0.5, 2.0))
def test_loss_is_never_negative_and_the_balance_closes(t_t, w_t, locked, k_scale):
    c = map_files.converter_curves(*locate("TC_GENERIC", "maps"))
    f = tc.converter(c, np.array([t_t]), np.array([w_t]), IDLE, np.array([locked]), np.array([False]), 0.0, k_scale)
    assert f.loss_w[0] >= -1e-9 * (1.0 + abs(t_t) * w_t)
    out = f.turbine_torque_nm[0] * w_t
    assert f.pump_torque_nm[0] * f.pump_speed_radps[0] == pytest.approx(out + f.loss_w[0], rel=1e-12, abs=1e-9)
    assert f.pump_speed_radps[0] >= (w_t if locked else IDLE) - 1e-9


@pytest.mark.parametrize("nu, tr, k, what", [
    ([0.0, 0.5, 0.9], [2.0, 1.5, 1.0], [17.0, 0.0, 20.0], "k_factor must be > 0"),
    ([0.0, 0.5, 0.9], [2.0, 0.9, 1.0], [17.0, 17.0, 20.0], "torque_ratio must be ≥ 1"),
    ([0.0, 0.5, 0.9], [2.0, 2.2, 1.0], [17.0, 17.0, 20.0], "exceeds 1"),
    ([0.1, 0.5, 0.9], [2.0, 1.5, 1.0], [17.0, 17.0, 20.0], "start at 0"),
    ([0.0, 0.1, 0.2], [2.0, 1.9, 1.8], [17.0, 17.0, 1.0], "no unique engine speed"),
])
def test_bad_curves_are_refused(nu, tr, k, what):
    with pytest.raises(tc.CurveError, match=what):
        tc.curves(nu, tr, k)
