"""The shift map's state machine (qsim.stages.shift_map): hysteresis, minimum time in gear, the
stop, the engine-speed form of the lines, the demand, and the compiled path making the same
decisions (qsim.kernels.shift). Every expected gear below is worked out by hand from the lines."""

from __future__ import annotations

import numpy as np
import pytest

from qsim.stages import shift_map as sm

# two gear pairs, lines flat in the demand: up 1→2 at 5 m/s, 2→3 at 10; down 2→1 below 3, 3→2 below 7
FLAT = sm.ShiftMapParams(demand=np.array([0.0, 1.0]), upshift_speeds_mps=np.array([[5.0, 5.0], [10.0, 10.0]]),
                         downshift_speeds_mps=np.array([[3.0, 3.0], [7.0, 7.0]]), min_time_in_gear_s=0.0)


def _gears(p, speed, demand=0.5, dt=1.0, n=3):
    v = np.asarray(speed, dtype=float)
    d = np.broadcast_to(np.asarray(demand, dtype=float), (n,) + v.shape)
    return sm.gears(p, v, np.full(v.shape[-1], dt), d, n).tolist()


def test_hysteresis_between_the_lines():
    # rising to 6 (above up 1→2), falling to 4 (between down 3 and up 5: stays), to 2.9 (below 3: down)
    assert _gears(FLAT, [1, 6, 4, 4, 2.9, 4, 5]) == [0, 1, 1, 1, 0, 0, 1]
    # 8 m/s after 11: 3rd gear holds (down 3→2 only below 7); 6.9 goes down
    assert _gears(FLAT, [6, 11, 8, 7, 6.9]) == [1, 2, 2, 2, 1]


def test_minimum_time_in_gear():
    p = sm.ShiftMapParams(FLAT.demand, FLAT.upshift_speeds_mps, FLAT.downshift_speeds_mps, min_time_in_gear_s=2.0)
    # at 12 m/s both upshifts are due: the first at once (a start from rest may shift), the second 2 s later
    assert _gears(p, [12, 12, 12, 12]) == [1, 1, 2, 2]
    # a drop below 7 m/s 1 s after the upshift into 3rd waits until 2 s have passed
    assert _gears(p, [12, 12, 12, 6, 6, 6]) == [1, 1, 2, 2, 1, 1]
    # with 0.5 s intervals the same 2 s are four intervals
    assert _gears(p, [12] * 6, dt=0.5) == [1, 1, 1, 1, 2, 2]
    # a kick-down (full demand in the current gear) does not wait: 3rd at 6 m/s, demand 1 in 3rd
    d = np.zeros((3, 4))
    d[2, 3] = 1.0
    assert sm.gears(p, np.array([12.0, 12.0, 12.0, 6.0]), np.ones(4), d, 3).tolist() == [1, 1, 2, 1]
    # and skips gears while the next lower one cannot deliver either (full demand in 2nd too, 2.5 m/s < 3)
    d[1, 3] = 1.0
    assert sm.gears(p, np.array([12.0, 12.0, 12.0, 2.5]), np.ones(4), d, 3).tolist() == [1, 1, 2, 0]


def test_a_stop_returns_to_first_gear_whatever_the_time_in_gear():
    p = sm.ShiftMapParams(FLAT.demand, FLAT.upshift_speeds_mps, FLAT.downshift_speeds_mps, min_time_in_gear_s=5.0)
    # the stop puts it in 1st at once; the time in 1st counts from the stop (5 s here)
    assert _gears(p, [12, 12, 0, 12, 12]) == [1, 1, 0, 0, 0]
    assert _gears(p, [12, 12, 0, 0, 0, 0, 0, 12]) == [1, 1, 0, 0, 0, 0, 0, 1]


def test_the_lines_move_with_the_demand():
    p = sm.ShiftMapParams(demand=np.array([0.0, 1.0]), upshift_speeds_mps=np.array([[4.0, 8.0]]),
                          downshift_speeds_mps=np.array([[2.0, 6.0]]), min_time_in_gear_s=0.0)
    # 5 m/s: upshift at demand 0.2 (line at 4.8), not at 0.5 (line at 6)
    assert _gears(p, [5.0], demand=0.2, n=2) == [1]
    assert _gears(p, [5.0], demand=0.5, n=2) == [0]
    # kick-down: in 2nd at 5 m/s, full demand puts the downshift line at 6 > 5
    d = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    assert sm.gears(p, np.array([9.0, 5.0, 5.0]), np.ones(3), d, 2).tolist() == [1, 1, 0]


def test_engine_speed_lines_by_hand():
    ratios = np.array([4.0, 2.0, 1.0])
    up, down = sm.lines_from_engine_speeds(np.array([200.0, 400.0]), np.array([150.0, 300.0]), ratios, 4.0, 0.3)
    # v = ω·r/(i_fd·i_g): up out of gear g at ω_up in g; down into gear g at ω_down in g
    np.testing.assert_allclose(up, [[200 * 0.3 / 16, 400 * 0.3 / 16], [200 * 0.3 / 8, 400 * 0.3 / 8]], rtol=1e-15)
    np.testing.assert_allclose(down, [[150 * 0.3 / 16, 300 * 0.3 / 16], [150 * 0.3 / 8, 300 * 0.3 / 8]], rtol=1e-15)
    assert sm.crossing(up, down) is None
    assert "crosses the upshift line" in sm.crossing(up, up)
    assert "cross at demand point" in sm.crossing(up[::-1], down[::-1] * 0.1)


def test_demand_is_the_share_of_full_load_power():
    np.testing.assert_allclose(sm.demand_fraction(np.array([-5e3, 0.0, 2e4, 9e4]), np.array([4e4, 4e4, 4e4, 6e4])),
                               [0.0, 0.0, 0.5, 1.0], rtol=1e-15)


def test_stacked_rows_are_each_their_own_run():
    v = np.array([[1.0, 6.0, 4.0, 2.9], [1.0, 11.0, 8.0, 6.9]])
    both = sm.gears(FLAT, v, np.ones(4), np.full((3, 2, 4), 0.5), 3)
    assert both.tolist() == [_gears(FLAT, v[0]), _gears(FLAT, v[1])]


def test_the_compiled_state_machine_makes_the_same_decisions():
    pytest.importorskip("numba")
    from qsim.kernels import shift

    rng = np.random.default_rng(7)
    p = sm.ShiftMapParams(demand=np.array([0.0, 0.5, 1.0]),
                          upshift_speeds_mps=np.array([[4.0, 6.0, 9.0], [8.0, 12.0, 18.0], [14.0, 20.0, 30.0]]),
                          downshift_speeds_mps=np.array([[2.0, 3.0, 6.0], [5.0, 8.0, 14.0], [10.0, 15.0, 24.0]]),
                          min_time_in_gear_s=1.5)
    t = np.arange(3000.0)
    v = np.clip(17.0 + 19.0 * np.sin(t / 40.0) + rng.normal(0, 1.0, 3000), 0.0, 35.0)
    d = rng.uniform(0, 1, (4, 3000))
    dt = rng.uniform(0.5, 1.5, 3000)
    array_path = sm.gears(p, v, dt, d, 4)
    compiled = sm.gears(p, v, dt, d, 4, compiled=shift.sequence)
    np.testing.assert_array_equal(array_path, compiled)
    assert len(np.unique(array_path)) == 4  # every gear used: the comparison covers every branch
