"""rc (Thevenin with RC branches) battery model: limiting cases, exactness, energy audit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qsim.battery.rc import RCParams, affine_scan, first_order_response, rc, rc_current
from qsim.battery.rint import CellTable, RintParams, rint

SOC = np.linspace(0.0, 1.0, 11)


def _cell(eta_c: float = 0.98, r_extra: float = 0.0) -> CellTable:
    """A synthetic Li-ion-like cell: curved OCV, SOC-dependent R that differs for charge."""
    ocv = 3.3 + 0.8 * SOC + 0.08 * np.sin(6.0 * SOC)
    return CellTable(SOC, ocv, 0.0020 + 0.0010 * (1 - SOC) + r_extra, 0.0017 + 0.0008 * (1 - SOC) + r_extra,
                     30.0, eta_c, "synthetic")


PACK = RintParams(_cell(), cells_series=96, cells_parallel=2)


def _profile(seed: int, shape=(3, 400)):
    rng = np.random.default_rng(seed)
    power = rng.normal(5e3, 25e3, shape)  # ±25 kW around a mild discharge: both signs occur
    dt = rng.uniform(0.1, 5.0, shape[-1])  # uneven steps exercise the scan path
    return power, dt


def _reference_recurrence(u, dt, tau, gain, x0):
    """The exact update written as the plain per-step loop (reference only)."""
    x = np.empty_like(u)
    prev = np.asarray(x0, dtype=float) * np.ones(u.shape[:-1])
    for k in range(u.shape[-1]):
        a = np.exp(-dt[k] / tau)
        prev = a * prev + gain * (1.0 - a) * u[..., k]
        x[..., k] = prev
    return x


def test_zero_branch_resistance_equals_rint():
    # Without branch resistance the branches carry no voltage, the effective OCV/R are rint's and
    # the fixed points coincide; both iterate to 1e-13, so currents and SOC agree to ~1e-12.
    power, dt = _profile(1)
    soc0 = np.array([0.3, 0.6, 0.9])
    ref = rint(PACK, power, dt, soc0, tol=1e-13)
    got = rc(RCParams(PACK, (0.0, 0.0), (10.0, 300.0)), power, dt, soc0, tol=1e-13)
    np.testing.assert_allclose(got.current_a, ref.current_a, rtol=1e-12, atol=1e-12 * np.abs(ref.current_a).max())
    np.testing.assert_allclose(got.soc, ref.soc, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.terminal_voltage_v, ref.terminal_voltage_v, rtol=1e-12)
    assert not np.any(got.polarisation_power_w)


def test_zero_time_constant_is_a_series_resistor():
    # τ = 0: the capacitor never charges and the branch is a resistor r in series with R0, so rc
    # must equal rint with r added to both resistance tables (1e-12: both solve the same quadratic).
    power, dt = _profile(2)
    r = 0.0007
    ref = rint(RintParams(_cell(r_extra=r), 96, 2), power, dt, 0.7, tol=1e-13)
    got = rc(RCParams(PACK, (r,), (0.0,)), power, dt, 0.7, tol=1e-13)
    np.testing.assert_allclose(got.current_a, ref.current_a, rtol=1e-12, atol=1e-12 * np.abs(ref.current_a).max())
    np.testing.assert_allclose(got.internal_loss_w, ref.internal_loss_w, rtol=1e-10, atol=1e-9)


def test_step_response_and_recovery_hand_case():
    # One branch, 1 cell, OCV flat at 3.7 V: 10 A for 60 s then rest. Hand values:
    # v(60) = R·I·(1 - e^{-60/τ}); at rest v decays as e^{-t/τ} and the terminal voltage recovers.
    cell = CellTable(SOC, np.full(11, 3.7), np.full(11, 0.002), np.full(11, 0.002), 100.0, 1.0)
    p = RCParams(RintParams(cell, 1, 1), (0.003,), (20.0,))
    current = np.r_[np.full(60, 10.0), np.zeros(60)]
    f = rc_current(p, current, 1.0, 0.5)
    v60 = 0.003 * 10.0 * (1.0 - np.exp(-3.0))
    assert f.branch_voltage_v[0][59] == pytest.approx(v60, rel=1e-12)
    assert f.end_voltage_v[59] == pytest.approx(3.7 - 0.02 - v60, rel=1e-12)
    assert f.end_voltage_v[119] == pytest.approx(3.7 - v60 * np.exp(-3.0), rel=1e-12)
    assert np.all(np.diff(f.end_voltage_v[60:]) > 0.0)  # recovery during rest


@pytest.mark.parametrize("n_branches", [1, 2])
def test_exact_update_matches_ode_integration(n_branches):
    # Piecewise-constant random current over uneven intervals; integrate dv/dt = -v/τ + I/C and the
    # dissipated energy dE/dt = v²/R interval by interval with an RK45 at rtol 1e-11. The exact
    # update and the closed-form dissipation must agree to ~1e-9 (integrator tolerance, not model).
    from scipy.integrate import solve_ivp

    rng = np.random.default_rng(3)
    n = 60
    current = rng.normal(0.0, 80.0, n)
    dt = rng.uniform(0.2, 40.0, n)
    r_cell, tau = (0.0012, 0.0025)[:n_branches], (3.0, 90.0)[:n_branches]
    p = RCParams(PACK, r_cell, tau)
    v0 = (0.4, -0.3)[:n_branches]
    f = rc_current(p, current, dt, 0.5, v_rc_init=v0)
    for i, (rb, tb) in enumerate(zip(p.branch_r_ohm, tau)):
        state = np.array([v0[i], 0.0])
        for k in range(n):
            # solve_ivp calls the right-hand side before the loop moves on; the defaults bind this k, rb, tb
            sol = solve_ivp(lambda t, y, k=k, rb=rb, tb=tb: [-y[0] / tb + current[k] * rb / tb, y[0] ** 2 / rb],
                            (0.0, dt[k]), state, rtol=1e-11, atol=1e-13)
            state = sol.y[:, -1]
            assert f.branch_voltage_v[i][k] == pytest.approx(state[0], rel=1e-8, abs=1e-10)
            assert f.branch_loss_w[i][k] * dt[k] == pytest.approx(state[1], rel=1e-7, abs=1e-9)
            state[1] = 0.0


def test_lfilter_and_scan_paths_match_the_recurrence():
    # Uniform Δt goes through scipy.signal.lfilter, uneven Δt through the associative scan; both
    # must reproduce the plain loop to round-off (1e-12 relative), with leading axes and x_init.
    rng = np.random.default_rng(4)
    u = rng.normal(size=(2, 3, 700))
    x0 = rng.normal(size=(2, 3))
    ref_uniform = _reference_recurrence(u, np.full(700, 0.5), 7.0, 2.0, x0)
    np.testing.assert_allclose(first_order_response(u, 0.5, 7.0, 2.0, x0), ref_uniform, rtol=1e-12, atol=1e-12)
    a = np.full(700, np.exp(-0.5 / 7.0))
    big_a, big_b = affine_scan(a, 2.0 * (1.0 - a) * u)  # the scan on the same uniform case
    np.testing.assert_allclose(big_b + big_a * x0[..., None], ref_uniform, rtol=1e-12, atol=1e-12)
    dt = rng.uniform(0.01, 20.0, 700)
    np.testing.assert_allclose(first_order_response(u, dt, 7.0, 2.0, x0),
                               _reference_recurrence(u, dt, 7.0, 2.0, x0), rtol=1e-12, atol=1e-12)


def test_scan_is_stable_for_intervals_far_longer_than_tau():
    # Intervals up to 1e5·τ (a parked hour with τ = 0.03 s): the decays underflow to 0, which the scan
    # must tolerate without overflow or NaN (a naive "divide by the cumulative decay" form overflows).
    rng = np.random.default_rng(5)
    dt = 10.0 ** rng.uniform(-3, 3, 500)
    dt[::50] = 3600.0
    u = rng.normal(size=500)
    got = first_order_response(u, dt, 0.03, 1.5, 2.0)
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, _reference_recurrence(u, dt, 0.03, 1.5, 2.0), rtol=1e-12, atol=1e-13)


def _capacitor_energy_j(p: RCParams, v):
    return sum(t * vi ** 2 / (2.0 * r) for r, t, vi in zip(p.branch_r_ohm, p.tau_s, v) if r > 0)


def test_energy_audit_closes_per_interval_and_over_the_cycle():
    # stored = terminal + internal + coulombic + polarisation per interval, each line from its own
    # equation (closed-form branch dissipation, capacitor energy difference): only round-off may
    # remain. Relative scale: |P|·τ/Δt·eps ≈ 3e4 W·3000·2e-16 ≈ 2e-8 W at worst; we allow 1e-7 W.
    power, dt = _profile(6)
    p = RCParams(PACK, (0.0008, 0.0015), (4.0, 250.0))
    v0 = [np.array([0.5, 0.0, -0.2]), 1.0]
    f = rc(p, power, dt, 0.6, v_rc_init=v0)
    gap = f.stored_power_w - f.terminal_power_w - f.internal_loss_w - f.coulombic_loss_w - f.polarisation_power_w
    assert np.max(np.abs(gap)) < 1e-7
    np.testing.assert_allclose(f.terminal_power_w, power, rtol=1e-9, atol=1e-6)  # demand met (feasible)
    # the polarisation line telescopes to the change of capacitor energy
    e_start = _capacitor_energy_j(p, [np.broadcast_to(v, (3,)) for v in v0])
    e_end = _capacitor_energy_j(p, [v[..., -1] for v in f.branch_voltage_v])
    np.testing.assert_allclose(np.sum(f.polarisation_power_w * dt, axis=-1), e_end - e_start, rtol=1e-9, atol=1e-6)
    # dissipation is never negative, and exceeds the ohmic part alone whenever current flows
    assert np.all(np.stack(f.branch_loss_w) >= -1e-12)
    assert np.all(f.internal_loss_w >= f.resistance_ohm * f.current_a ** 2 - 1e-9)


@settings(max_examples=40, deadline=None)
@given(r=st.floats(1e-5, 5e-3), tau=st.floats(0.01, 1e4), i_scale=st.floats(1.0, 300.0),
       seed=st.integers(0, 2**31 - 1))
def test_branch_energy_balance_property(r, tau, i_scale, seed):
    # For any branch and current: mean branch power I·v̄ equals dissipation + capacitor energy rate
    # (exact calculus identity), checked through the audit with R0 = 0 and a flat OCV.
    rng = np.random.default_rng(seed)
    cell = CellTable(SOC, np.full(11, 3.7), np.zeros(11), np.zeros(11), 50.0, 1.0)
    p = RCParams(RintParams(cell, 1, 1), (r,), (tau,))
    current = rng.normal(0.0, i_scale, 50)
    dt = rng.uniform(0.05, 100.0, 50)
    f = rc_current(p, current, dt, 0.5, v_rc_init=[rng.normal(0.0, r * i_scale)])
    gap = f.stored_power_w - f.terminal_power_w - f.internal_loss_w - f.polarisation_power_w
    # round-off scale: branch energy rates are differences of ½Cv² ~ τ/Δt times the branch power
    i_max = np.abs(current).max()
    scale = (i_max * 3.7 + r * i_max ** 2) * (1.0 + tau / dt)
    assert np.all(np.abs(gap) <= 1e-12 * scale + 1e-12)
    assert np.all(f.branch_loss_w[0] >= -1e-12 * scale)


def test_infeasible_power_is_capped_and_reported():
    # A demand beyond E_eff²/(4·R_eff) cannot be met: the current sits at the maximum-power point,
    # terminal power equals that maximum and the shortfall is reported as unserved.
    cell = CellTable(SOC, np.full(11, 4.0), np.full(11, 0.01), np.full(11, 0.01), 50.0, 1.0)
    p = RCParams(RintParams(cell, 1, 1), (0.01,), (1e-6,))  # τ ≪ Δt: DC resistance 0.02 Ω
    f = rc(p, np.array([100.0, 400.0]), 1.0, 0.9)
    p_max = 4.0 ** 2 / (4 * 0.02)  # 200 W
    assert f.terminal_power_w[0] == pytest.approx(100.0, rel=1e-9)
    assert f.over_power.tolist() == [False, True]
    assert f.terminal_power_w[1] == pytest.approx(p_max, rel=1e-6)
    assert f.unserved_w[1] == pytest.approx(400.0 - p_max, rel=1e-6)
