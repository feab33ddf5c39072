"""Hand-computed cases of the rule strategies' per-interval decisions (qsim.strategies.rule_formulas),
which the event loop calls with arrays and the compiled SOC solver with scalars."""

from __future__ import annotations

import numpy as np

from qsim.strategies import rule_formulas as rule


def test_genset_bounds_keep_the_battery_within_its_power_limits():
    # bus 10 kW, battery charge ≤ 20 kW, discharge ≤ 5 kW, genset 2–30 kW: 5 ≤ P_gen ≤ 30 (capped);
    # bus 40 kW: 35 ≤ P_gen, capped at 30 (the charge bound wins); bus −25 kW: 0 ≤ P_gen ≤ 0
    lo, hi = rule.genset_bounds_w(np.array([10e3, 40e3, -25e3]), 20e3, 5e3, 2e3, 30e3)
    np.testing.assert_array_equal(hi, [30e3, 30e3, 0.0])
    np.testing.assert_array_equal(lo, [5e3, 30e3, 0.0])


def test_thermostat_runs_at_its_set_power_while_the_flag_is_up_or_the_battery_cannot_serve():
    p, want = rule.thermostat(np.array([10e3, 60e3]), False, 25e3, np.array([5e3, 30e3]), np.array([30e3, 30e3]), 50e3)
    np.testing.assert_array_equal(p, [25e3, 30e3])
    np.testing.assert_array_equal(want, [False, True])
    assert rule.thermostat(10e3, True, 25e3, 5e3, 30e3, 50e3) == (25e3, True)  # (scalars)


def test_power_follower_adds_the_charge_power_while_the_flag_is_up():
    p, want = rule.power_follower(np.array([3e3, 12e3]), False, 8e3, 10e3, 0.0, np.array([30e3, 30e3]), 50e3)
    np.testing.assert_array_equal(p, [3e3, 12e3])
    np.testing.assert_array_equal(want, [False, True])  # below / above the 10 kW on-power
    assert rule.power_follower(3e3, True, 8e3, 10e3, 0.0, 30e3, 50e3) == (11e3, True)


def test_the_flag_flips_above_soc_high_when_up_and_below_soc_low_when_down():
    soc = np.array([0.3, 0.5, 0.75])
    np.testing.assert_array_equal(rule.flag_flips(soc, True, 0.4, 0.7), [False, False, True])
    np.testing.assert_array_equal(rule.flag_flips(soc, False, 0.4, 0.7), [True, False, False])
