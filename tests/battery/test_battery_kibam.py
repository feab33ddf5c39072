"""kibam (Kinetic Battery Model): rate-capacity effect, recovery effect, limits, conservation."""

from __future__ import annotations

import numpy as np
import pytest

from qsim.battery.kibam import KibamParams, kibam, kibam_current, kibam_time_to_empty
from qsim.battery.rint import CellTable, RintParams

SOC = np.linspace(0.0, 1.0, 11)
CELL = CellTable(SOC, 3.3 + 0.8 * SOC + 0.08 * np.sin(6.0 * SOC), np.full(11, 0.002), np.full(11, 0.0018),
                 30.0, 0.97, "synthetic")
RINT = RintParams(CELL, cells_series=1, cells_parallel=1)
Q = RINT.capacity_c  # 108 000 C
# Wells of the size and speed fitted to the Nissan Leaf HPPC log (see test_battery_fit.py):
P = KibamParams(RINT, c=0.4, k_per_s=0.016)


def _time_to_empty_by_simulation(p: KibamParams, current: float, dt: float) -> float:
    """Constant-current discharge with the vectorised model; crossing of y1 = 0 interpolated linearly."""
    t_guess = kibam_time_to_empty(p, current)[0]
    n = int(np.ceil(1.2 * min(t_guess, 2 * Q / current) / dt)) + 2
    f = kibam_current(p, np.full(n, current), dt, 1.0)
    y1 = f.available_charge_c
    k = int(np.argmax(y1 < 0.0))
    assert k > 0, "the available well must empty within the simulated time"
    return (k + y1[k - 1] / (y1[k - 1] - y1[k])) * dt  # sample j is at (j+1)·dt


def test_rate_capacity_effect_matches_the_closed_form():
    # Constant current from full to the available well running dry.
    # (a) The simulation (exact update, 0.5 s steps) agrees with the Lambert-W closed form: the only
    #     error is the linear interpolation of the smooth y1(t) inside one step (≈1e-8 at 10C), so 1e-6.
    # (b) Manwell & McGowan's capacity–rate relation I·t = y0·k·c·t / (1 - e^{-kt} + c(kt - 1 + e^{-kt}))
    #     holds for the closed-form times (an independent algebraic form of the same solution).
    # (c) More current delivers strictly less charge, between c·Q (infinite rate) and Q (zero rate).
    currents = np.array([3.0, 10.0, 30.0, 90.0, 300.0])  # C/10 … 10C
    t_cf, q_cf = kibam_time_to_empty(P, currents)
    for current, t in zip(currents, t_cf):
        assert _time_to_empty_by_simulation(P, current, 0.5) == pytest.approx(t, rel=1e-6)
    c, k = P.c, P.k_per_s
    e = np.exp(-k * t_cf)
    np.testing.assert_allclose(q_cf, Q * k * c * t_cf / (1 - e + c * (k * t_cf - 1 + e)), rtol=1e-12)
    assert np.all(np.diff(q_cf) < 0.0)
    assert np.all((q_cf > c * Q) & (q_cf < Q))
    # the effect is real, not round-off: 10C leaves a large share of the charge in the bound well
    assert q_cf[-1] < 0.9 * q_cf[0]


def test_fast_rate_constant_is_an_ideal_charge_bucket():
    # k → ∞: the wells equalise instantly, the imbalance (1-c)·I/(c·k) vanishes and the full capacity
    # is delivered at any rate; with k = 1000/s the shortfall is (1-c)/c·I/k ≤ 0.45 C = 4e-6·Q < 1e-5·Q.
    fast = KibamParams(RINT, c=0.4, k_per_s=1000.0)
    for current in (3.0, 30.0, 300.0):
        assert _time_to_empty_by_simulation(fast, current, 1.0) * current == pytest.approx(Q, rel=1e-5)
        assert kibam_time_to_empty(fast, current)[1] == pytest.approx(Q, rel=1e-5)
    # while the slow wells of P lose a quarter of the capacity at 10C: the limit is not trivial
    assert kibam_time_to_empty(P, 300.0)[1] < 0.8 * Q


def test_recovery_effect_during_rest():
    # 60 A for 600 s, then rest. At rest the head difference decays as e^{-k·t} (exact), so the
    # available charge recovers by c(1-c)·δ0·(1 - e^{-k·t}) while the total stays constant, and the
    # terminal voltage (OCV at the available SOC) rises monotonically.
    dt = 1.0
    current = np.r_[np.full(600, 60.0), np.zeros(600)]
    f = kibam_current(P, current, dt, 0.9)
    c, k = P.c, P.k_per_s
    y1, y = f.available_charge_c, f.available_charge_c + f.bound_charge_c
    delta0 = (f.soc[599] - f.available_soc[599]) * Q / (1 - c)
    t = dt * np.arange(1, 601)
    np.testing.assert_allclose(y1[600:] - y1[599], c * (1 - c) * delta0 * (1 - np.exp(-k * t)), rtol=1e-9)
    np.testing.assert_allclose(y[600:], y[599], rtol=1e-13)
    assert np.all(np.diff(y1[600:]) > 0.0) and np.all(np.diff(f.end_voltage_v[600:]) > 0.0)
    assert f.end_voltage_v[-1] - f.end_voltage_v[600] > 0.01  # a visible recovery, > 10 mV


def test_rests_let_a_pulsed_discharge_deliver_more():
    # Same 120 A pulses, with and without rests: the rests let the bound charge flow over, so the
    # pulsed profile delivers more charge before the available well runs dry (recovery effect;
    # 96 % vs 90 % of Q here, so the 5 % margin is not a round-off artefact).
    on = np.full(60, 120.0)
    pulsed = np.tile(np.r_[on, np.zeros(240)], 60)
    continuous = np.full(pulsed.size, 120.0)
    delivered = []
    for profile in (continuous, pulsed):
        f = kibam_current(P, profile, 1.0, 1.0)
        k = int(np.argmax(f.available_empty))
        assert k > 0
        delivered.append(profile[:k].sum())
    assert delivered[1] > 1.05 * delivered[0]


def test_charge_conservation_and_manwell_mcgowan_step_solution():
    # Random charge/discharge current over uneven steps. (1) available + bound = initial - ∫η·I dt
    # (η_c on charge) to round-off. (2) The wells match Manwell & McGowan's closed-form step solution
    # (as written by Jongerden & Haverkort, applied interval by interval in a plain loop), 1e-9.
    rng = np.random.default_rng(7)
    current = rng.normal(5.0, 40.0, 300)
    dt = rng.uniform(0.5, 120.0, 300)
    f = kibam_current(P, current, dt, 0.6, available_soc_init=0.55)
    drawn = np.where(current < 0, CELL.coulombic_efficiency, 1.0) * current
    y = f.available_charge_c + f.bound_charge_c
    np.testing.assert_allclose(y, 0.6 * Q - np.cumsum(drawn * dt), rtol=1e-12)
    c, k = P.c, P.k_per_s
    y1, y2 = c * 0.55 * Q, 0.6 * Q - c * 0.55 * Q  # h1 = 0.55·Q; bound holds the rest
    for n in range(300):
        e, i, y0 = np.exp(-k * dt[n]), drawn[n], y1 + y2
        y1, y2 = (y1 * e + (y0 * k * c - i) * (1 - e) / k - i * c * (k * dt[n] - 1 + e) / k,
                  y2 * e + y0 * (1 - c) * (1 - e) - i * (1 - c) * (k * dt[n] - 1 + e) / k)
        assert f.available_charge_c[n] == pytest.approx(y1, rel=1e-9, abs=1e-6)
        assert f.bound_charge_c[n] == pytest.approx(y2, rel=1e-9, abs=1e-6)


def test_power_demand_and_energy_audit():
    # Power-driven: the demand is met where feasible, the audit identity holds per interval and the
    # polarisation line (power into the well imbalance) is positive while discharging from equilibrium.
    rng = np.random.default_rng(8)
    power = rng.normal(20.0, 60.0, (2, 500))  # W, one cell
    dt = rng.uniform(0.5, 10.0, 500)
    f = kibam(P, power, dt, np.array([0.5, 0.8]))
    np.testing.assert_allclose(f.terminal_power_w, power, rtol=1e-9, atol=1e-9)
    gap = f.stored_power_w - f.terminal_power_w - f.internal_loss_w - f.coulombic_loss_w - f.polarisation_power_w
    assert np.max(np.abs(gap)) < 1e-10
    g = kibam(P, np.full(100, 50.0), 1.0, 0.8)
    assert np.all(g.polarisation_power_w > 0.0)
    # the current solves P = I·(OCV(s̄_a) - R0·I) with the voltage it reports
    np.testing.assert_allclose(g.current_a * g.terminal_voltage_v, 50.0, rtol=1e-12)
