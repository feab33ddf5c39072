"""qsim.stages.engine and the conventional chain: fuel map, idle, fuel cut-off, clutch slip, gear choice.

The test car has a Willans-line engine, fuel power ``P_f = (T + T_f)·ω / e`` (bilinear in speed and
torque, so the map reproduces it exactly), constant driveline efficiencies and no inertias, so every
expected number below follows from the formulas in the comments.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qsim
from builders import GASOLINE_LHV_JPKG as LHV
from builders import G, conventional_file, cycle, willans_fuel_gps
from qsim.core.maps import Curve, Map2D
from qsim.io.resources import bundled_names
from qsim.stages.engine import EngineParams, drag_torque, engine, fuel_rate

# the test car (builders.CONV_BASE)
M, CD_A, CRR, RHO, R_W = 1200.0, 0.3 * 2.0, 0.01, 1.2, 0.3
I_FD, ETA_FD, I_GB, ETA_GB = 4.0, 0.96, 3.5, 0.97
IDLE, E_W, T_F = 80.0, 0.4, 10.0


def tractive_force(v_mean, accel):
    return 0.5 * RHO * CD_A * v_mean**2 + np.where(v_mean > 0, M * G * CRR, 0.0) + M * accel


def engine_torque(force_n):
    """Engine torque for a positive wheel force (constant efficiencies, no spin loss)."""
    return force_n * R_W / (I_FD * ETA_FD * I_GB * ETA_GB)


def engine_speed(v_mean):
    return v_mean / R_W * I_FD * I_GB


def arr(*x):
    return np.array(x, dtype=float)


# ------------------------------------------------------------------------------------ the stage


def params(**kw) -> EngineParams:
    w, t = np.array([50.0, 700.0]), np.array([0.0, 200.0])
    base = {"fuel_map": Map2D(w, t, willans_fuel_gps(w[:, None], t[None, :]), policy="extrapolate"),
            "max_torque": Curve(w, np.full(2, 200.0)), "closed_throttle_torque": Curve(w, np.full(2, -20.0)),
            "idle_speed_radps": IDLE, "max_speed_radps": 700.0, "lhv_jpkg": LHV, "density_kgpl": 0.749,
            "co2_gpg": 3.17}
    base.update(kw)
    return EngineParams(**base)


def test_fuel_rate_and_loss_by_hand():
    p = params()
    w, t = arr(300.0, 450.0), arr(80.0, 150.0)
    f = engine(p, t, w, idling=np.zeros(2, bool), standstill=np.zeros(2, bool))
    np.testing.assert_allclose(f.fuel_rate_gps, (t + T_F) * w / (E_W * LHV) * 1e3, rtol=1e-12)
    np.testing.assert_allclose(f.fuel_power_w, (t + T_F) * w / E_W, rtol=1e-12)
    # the engine's loss is the fuel power not turned into shaft work
    np.testing.assert_allclose(f.loss_w, (t + T_F) * w / E_W - t * w, rtol=1e-12)


def test_willans_line_continues_below_the_map():
    # the map starts at T = 0; a smaller torque (idle with accessories, say) follows the line
    p = params()
    assert fuel_rate(p, arr(80.0), arr(-5.0))[0] == pytest.approx(float(willans_fuel_gps(80.0, -5.0)), rel=1e-12)


def test_scaled_engine():
    # ADVISOR scaling: ṁ_s(ω, T) = s·ṁ(ω, T/s)
    p = params(torque_scale=1.5)
    assert fuel_rate(p, arr(300.0), arr(120.0))[0] == pytest.approx(1.5 * float(willans_fuel_gps(300.0, 80.0)))


def test_modes_fuel_cut_idle_and_stop():
    w, t = arr(300.0, 300.0, IDLE, IDLE), arr(-20.0, 60.0, 7.5, 7.5)
    idling = np.array([False, False, True, True])
    still = np.array([False, False, True, True])
    f = engine(params(), t, w, idling, np.array([False, False, True, False]))
    assert f.fuel_rate_gps[0] == 0.0  # overrun at the closed-throttle drag, fuel cut off
    assert f.loss_w[0] == pytest.approx(20.0 * 300.0)  # it absorbs its drag work
    assert f.fuel_rate_gps[1] > 0.0
    assert f.fuel_rate_gps[2] == pytest.approx(float(willans_fuel_gps(IDLE, 7.5)), rel=1e-12)  # idle from the map
    f = engine(params(idle_fuel_rate_gps=0.25), t, w, idling, still)
    np.testing.assert_allclose(f.fuel_rate_gps[2:], 0.25)  # a given idle rate wins over the map
    f = engine(params(stop_at_standstill=True), t, w, idling, np.array([False, False, True, False]))
    assert f.fuel_rate_gps[2] == 0.0 and f.torque_nm[2] == 0.0 and not f.on[2]  # start–stop
    assert f.fuel_rate_gps[3] > 0.0


# ------------------------------------------------------------------------------------ in the chain


def test_constant_speed_fuel_by_hand(tmp_path):
    veh = qsim.load_vehicle(conventional_file(tmp_path))
    v = 10.0
    r = qsim.simulate(veh, cycle(np.arange(61.0), np.full(61, v)))
    t_e, w_e = engine_torque(tractive_force(v, 0.0)), engine_speed(v)
    assert r.summary()["fuel_j"] == pytest.approx((t_e + T_F) * w_e / E_W * 60.0, rel=1e-12)
    fuel_g = float(willans_fuel_gps(w_e, t_e)) * 60.0
    s = r.summary()
    assert s["fuel_g"] == pytest.approx(fuel_g, rel=1e-12)
    assert s["fuel_l_per_100km"] == pytest.approx(fuel_g / 749.0 / (v * 60.0 / 1e5), rel=1e-12)  # 0.749 kg/L
    assert s["co2_g_per_km"] == pytest.approx(fuel_g * 3.17 / (v * 60.0 / 1e3), rel=1e-12)


def test_clutch_slip_at_launch_by_hand(tmp_path):
    veh = qsim.load_vehicle(conventional_file(tmp_path))
    r = qsim.simulate(veh, cycle([0.0, 1.0, 2.0], [0.0, 1.0, 2.0]))
    cl = r.flows.clutch
    # interval 0: v̄ = 0.5 m/s, a = 1 m/s²; the gearbox input turns at 23.3 rad/s < idle: the clutch
    # slips, the engine turns at idle and carries the gearbox torque
    t_g = engine_torque(tractive_force(0.5, 1.0))
    w_g = engine_speed(0.5)
    assert w_g < IDLE
    assert bool(cl.slipping[0]) and bool(cl.slipping[1])
    assert r.flows.power_w["clutch_slip"][0] == pytest.approx(t_g * (IDLE - w_g), rel=1e-12)
    assert r.flows.engine.speed_radps[0] == IDLE
    assert r.flows.engine.fuel_rate_gps[0] == pytest.approx(float(willans_fuel_gps(IDLE, t_g)), rel=1e-12)
    assert r.losses()["clutch_slip"] == pytest.approx(
        t_g * (IDLE - w_g) + engine_torque(tractive_force(1.5, 1.0)) * (IDLE - engine_speed(1.5)), rel=1e-12)


def test_light_overrun_above_the_drag_torque_is_fired():
    # an unfuelled engine gives exactly its drag (-20 N·m); to give -5 N·m it must be fired: the
    # fuel follows the Willans line (T + T_f)·ω/e below the map, continuous down to where it is zero
    p = params()
    w = arr(300.0, 300.0, 300.0)
    f = engine(p, arr(-5.0, -12.0, -20.0), w, np.zeros(3, bool), np.zeros(3, bool))
    assert f.fuel_rate_gps[0] == pytest.approx(float(willans_fuel_gps(300.0, -5.0)), rel=1e-12)
    np.testing.assert_array_equal(f.fuel_rate_gps[1:], 0.0)  # below -T_f the line is floored at zero


def test_light_overrun_near_a_small_drag_shares_the_interval_between_cut_off_and_zero_torque():
    # with a drag of only -5 N·m the Willans line (zero at -T_f = -10 N·m) still burns fuel at the
    # drag torque; the fuel cut-off would then be a jump. A demand between drag and zero is met more
    # cheaply by cutting fuel for part of the interval and firing at zero torque for the rest:
    # ṁ = ṁ(ω, 0)·(T - T_drag)/(-T_drag), continuous from 0 at T_drag to the map at T = 0
    p = params(closed_throttle_torque=Curve(np.array([50.0, 700.0]), np.full(2, -5.0)))
    w = np.full(5, 300.0)
    f = engine(p, arr(-5.0, -4.0, -2.0, 0.0, 5.0), w, np.zeros(5, bool), np.zeros(5, bool))
    zero = float(willans_fuel_gps(300.0, 0.0))
    assert f.fuel_rate_gps[0] == 0.0
    np.testing.assert_allclose(f.fuel_rate_gps[1:3], zero * arr(1.0, 3.0) / 5.0, rtol=1e-12)
    assert zero * 3.0 / 5.0 < float(willans_fuel_gps(300.0, -2.0))  # the shared interval is cheaper
    np.testing.assert_allclose(f.fuel_rate_gps[3:], willans_fuel_gps(300.0, arr(0.0, 5.0)), rtol=1e-12)


@pytest.mark.parametrize("vehicle", [v for v in bundled_names("vehicles")
                                     if qsim.load_vehicle(v).powertrain == "conventional"])
@settings(max_examples=50, deadline=None)
@given(x=st.floats(0.0, 1.0))
def test_bundled_engine_fuel_is_continuous_and_rises_with_torque_from_the_cut_off(vehicle, x):
    # at a random speed between idle and the maximum, the fuel rate over a fine torque sweep from the
    # drag torque to full load starts at zero (fuel cut-off) and never falls; a step where the
    # cut-off ends is no larger than the map's own steepest slope times the sweep step
    e = qsim.load_vehicle(vehicle).engine
    w = e.idle_speed_radps + x * (e.max_speed_radps - e.idle_speed_radps)
    t_drag = float(drag_torque(e, np.array(w)))
    t_max = float(e.max_torque(np.array(w))) * e.torque_scale
    t = np.linspace(t_drag, t_max, 4001)
    f = engine(e, t, np.full(t.size, w), np.zeros(t.size, bool), np.zeros(t.size, bool)).fuel_rate_gps
    assert f[0] == 0.0
    steps = np.diff(f)
    assert np.all(steps >= -1e-12 * f.max())
    fired = t[1:] > 0.0
    assert steps[~fired].max() <= 2.0 * steps[fired].max()  # no jump where the fuel cut-off ends


def test_fuel_cut_on_overrun_gives_zero_fuel(tmp_path):
    # 10 → 6 m/s in 4 s: the wheels push the engine, which is above idle with the clutch closed
    t = np.arange(5.0)
    v = np.array([10.0, 9.0, 8.0, 7.0, 6.0])
    veh = qsim.load_vehicle(conventional_file(tmp_path))
    r = qsim.simulate(veh, cycle(t, v))
    assert np.all(tractive_force(r.flows.intervals.speed_mps, -1.0) < 0)  # really braking
    assert np.all(engine_speed(r.flows.intervals.speed_mps) > IDLE)
    np.testing.assert_array_equal(r.flows.engine.fuel_rate_gps, 0.0)
    assert r.summary()["fuel_j"] == 0.0
    # the engine absorbs its closed-throttle drag (-20 N·m); friction brakes take the rest
    np.testing.assert_allclose(r.flows.engine.torque_nm, -20.0, rtol=1e-12)
    # without fuel cut-off the same deceleration burns fuel (T_f = 30 N·m > 20 N·m of drag)
    (tmp_path / "nocut").mkdir()
    veh = qsim.load_vehicle(conventional_file(tmp_path / "nocut", {"engine.fuel_cut": False},
                                              engine={"friction_torque_nm": 30.0}))
    assert qsim.simulate(veh, cycle(t, v)).summary()["fuel_j"] > 0.0


def test_idle_fuel_at_standstill_is_the_map_at_idle_and_accessory_torque(tmp_path):
    acc = {"accessories": {"electrical_power_w": 300.0, "mechanical_power_w": 100.0, "alternator_efficiency": 0.6}}
    veh = qsim.load_vehicle(conventional_file(tmp_path, acc))
    r = qsim.simulate(veh, cycle([0.0, 10.0, 30.0], [0.0, 0.0, 0.0]))  # uneven steps at rest
    t_acc = (100.0 + 300.0 / 0.6) / IDLE  # mechanical load + electrical load through the alternator
    rate = float(willans_fuel_gps(IDLE, t_acc))
    np.testing.assert_allclose(r.flows.engine.fuel_rate_gps, rate, rtol=1e-12)
    s = r.summary()
    assert s["fuel_g"] == pytest.approx(rate * 30.0, rel=1e-12)
    assert s["losses_j"]["accessories"] == pytest.approx(400.0 * 30.0)
    assert s["losses_j"]["alternator"] == pytest.approx(300.0 * (1 / 0.6 - 1) * 30.0)
    # start–stop: the engine is off at standstill, no fuel and no accessories driven
    veh = qsim.load_vehicle(conventional_file(tmp_path, {**acc, "engine.stop_at_standstill": True}, name="ss.toml"))
    assert qsim.simulate(veh, cycle([0.0, 10.0, 30.0], [0.0, 0.0, 0.0])).summary()["fuel_j"] == 0.0


@pytest.mark.parametrize("cycle_name", ["udds", "us06", "wltc_class3b"])
def test_gear_choice_is_the_lowest_fuel_feasible_gear(cycle_name):
    # brute force: run the car once per gear (a one-speed gearbox of that ratio has the same rotating
    # mass and losses as that gear), then compare per interval
    veh = qsim.load_vehicle("midsize_conventional", overrides={"gearbox.shift": "min_fuel"})
    gb = veh.spec.gearbox
    ratios = list(gb.ratios)
    etas = gb.efficiency if isinstance(gb.efficiency, list) else [gb.efficiency] * len(ratios)
    chosen = qsim.simulate(veh, cycle_name).flows
    rates, feasible = [], []
    for k, (ratio, eta) in enumerate(zip(ratios, etas)):
        one = qsim.load_vehicle("midsize_conventional", overrides={
            "gearbox.ratios": [ratio], "gearbox.efficiency": eta, "gearbox.shift": "min_fuel"})
        f = qsim.simulate(one, cycle_name).flows
        rates.append(f.engine.fuel_rate_gps)
        stall = f.clutch.slipping if k > 0 else np.zeros_like(f.clutch.slipping)  # only 1st gear may slip
        feasible.append(~(f.engine.over_torque | f.engine.over_speed | f.wheel.over_adhesion | stall))
    rates, feasible = np.array(rates), np.array(feasible)
    any_ok = feasible.any(axis=0)
    best = np.where(any_ok, np.where(feasible, rates, np.inf).min(axis=0), rates.min(axis=0))
    got = chosen.engine.fuel_rate_gps
    # the chooser adds 1e-9 g/s per rad/s of engine speed to break ties (≤ 1e-6 g/s), nothing more
    np.testing.assert_allclose(got, best, rtol=1e-12, atol=1e-6)
    idx = chosen.gear - 1
    assert np.all(feasible[idx, np.arange(idx.size)] | ~any_ok)  # a feasible gear whenever one exists


def test_neutral_coasting_and_launch_speed_keep_the_balance(tmp_path):
    # engine braking may only be asked of a closed clutch: in neutral, or below the launch speed,
    # the friction brakes must take the braking (else energy leaves the audit)
    t = np.arange(61.0)
    v = np.concatenate([np.linspace(0, 20, 21), np.linspace(20, 5, 40)])
    gear = np.concatenate([[1] * 5, [2] * 5, [3] * 11, [0] * 40])
    for veh, cyc in [(qsim.load_vehicle("midsize_conventional"), cycle(t, v, gear=gear)),
                     (qsim.load_vehicle("midsize_conventional", overrides={"engine.launch_speed_radps": 150.0}),
                      "udds")]:
        s = qsim.simulate(veh, cyc).summary()
        assert abs(s["balance_residual_j"]) <= 1e-9 * s["throughput_j"]


@pytest.mark.parametrize("vehicle", ["midsize_conventional", "series_hev"])
def test_engine_stage_with_speeds_located_once_equals_the_separate_lookups(vehicle):
    # the bundled ADVISOR engines have their envelope on the fuel map's speed axis, so engine() locates
    # each speed once; the result must equal the map and numpy.interp evaluated separately
    p = qsim.load_vehicle(vehicle).engine
    assert p._shared_speed_axis
    rng = np.random.default_rng(3)
    w = rng.uniform(0.0, 1.2 * p.max_speed_radps, (5, 300))
    t = rng.uniform(-60.0, 200.0, w.shape)
    idling = rng.random(w.shape) < 0.1
    f = engine(p, t, w, idling, np.zeros(w.shape, dtype=bool))
    t_max = np.interp(w, p.max_torque.x, p.max_torque.y) * p.torque_scale
    np.testing.assert_allclose(f.max_torque_nm, t_max, rtol=1e-13, atol=1e-10)
    fired = (t > 0.0) & ~idling
    np.testing.assert_allclose(f.fuel_rate_gps[fired], fuel_rate(p, w, t)[fired], rtol=1e-13, atol=1e-13)
    drag = np.interp(w, p.closed_throttle_torque.x, p.closed_throttle_torque.y) * p.torque_scale
    np.testing.assert_allclose(drag_torque(p, w, p.fuel_map.locate_x(w)), drag, rtol=1e-13, atol=1e-10)
    assert np.all(f.fuel_rate_gps[(t <= drag * (1 - 1e-9)) & ~idling] == 0.0)  # fuel cut at the drag torque
    assert np.array_equal(f.over_torque, t > t_max * (1 + 1e-9))
