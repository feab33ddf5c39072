"""Auxiliary subsystems: HVAC heat balance, lighting and turn signals from curvature, EPS, chain wiring."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import qsim
from qsim.core.cycle import Cycle, discretise
from qsim.core.errors import QsimError
from qsim.io.route import Route, load_route, to_cycle
from qsim.stages import auxiliaries as aux

G_DEFAULT = 100.0 + 0.03 * aux.CP_AIR_JPKGK  # UA + ṁ·c_p of the defaults, W/K

ALL_AUX = {"auxiliaries.hvac.heating": "heat_pump", "auxiliaries.hvac.ambient_temp_c": -5.0,
           "auxiliaries.lighting.headlights_on": True, "auxiliaries.steering.wheelbase_m": 2.7,
           "auxiliaries.other.power_w": 50.0}


# ------------------------------------------------------------------------------------ HVAC


@pytest.mark.parametrize("heating", ["resistive", "heat_pump", "waste_heat", "none"])
def test_hvac_zero_at_set_point(heating):
    p = aux.HvacParams(heating=heating, set_point_c=21.0)
    f = aux.hvac(p, np.array([21.0]))
    assert f.power_w[0] == 0.0 and f.blower_w[0] == 0.0 and f.thermal_load_w[0] == 0.0


@pytest.mark.parametrize("heating", ["resistive", "heat_pump"])
def test_hvac_grows_with_temperature_difference(heating):
    p = aux.HvacParams(heating=heating, set_point_c=21.0, heat_pump_min_ambient_c=-40.0)
    d = np.linspace(0.5, 35.0, 70)
    cold = aux.hvac(p, 21.0 - d).power_w
    hot = aux.hvac(p, 21.0 + d).power_w
    # strictly increasing with |ΔT| on both sides (the heat pump's COP also falls as it gets colder)
    assert np.all(np.diff(cold) > 0) and np.all(np.diff(hot) > 0)
    assert np.all(cold > 0) and np.all(hot > 0)


def test_hvac_hand_computed():
    """Q = (UA + ṁ c_p)·ΔT; resistive P = Q/η + blower; heat pump P = Q/COP(T) + blower; A/C P = Q/COP_c."""
    res = aux.hvac(aux.HvacParams(heating="resistive"), np.array([0.0]))
    q = G_DEFAULT * 21.0
    assert res.thermal_load_w[0] == pytest.approx(q)
    assert res.power_w[0] == pytest.approx(q / 0.95 + 150.0)
    hp = aux.hvac(aux.HvacParams(heating="heat_pump"), np.array([-5.0, -15.0]))
    assert hp.heating_w[0] == pytest.approx(G_DEFAULT * 26.0 / (2.5 - 0.05 * 5.0))
    assert hp.heating_w[1] == pytest.approx(G_DEFAULT * 36.0 / 0.95)  # below −10 °C: resistive backup
    ac = aux.hvac(aux.HvacParams(solar_gain_w=400.0), np.array([35.0]))
    assert ac.cooling_w[0] == pytest.approx((G_DEFAULT * 14.0 + 400.0) / 2.5)
    wh = aux.hvac(aux.HvacParams(heating="waste_heat"), np.array([0.0]))
    assert wh.power_w[0] == pytest.approx(150.0)  # only the blower


def test_hvac_dead_band_and_gains_shift_the_balance_point():
    p = aux.HvacParams(deadband_k=1.0)
    assert aux.hvac(p, np.array([20.5, 21.9])).power_w.tolist() == [0.0, 0.0]
    assert aux.hvac(p, np.array([19.5])).power_w[0] > 0.0
    sun = aux.HvacParams(solar_gain_w=G_DEFAULT * 5.0)  # balance point 5 K below the set-point
    assert aux.hvac(sun, np.array([16.0])).power_w[0] == 0.0
    assert aux.hvac(sun, np.array([21.0])).cooling_w[0] > 0.0


# ------------------------------------------------------------------------------------ lighting: a designed route


def designed_route() -> tuple[Route, list[tuple[str, float]]]:
    """Straights joined by: a 90° left (R 20 m), a 90° right (R 15 m), a long R 500 m bend (34°: no
    turn), a 14° wiggle at R 20 m (too small a heading change: no turn), a 180° left hairpin (R 12 m)."""
    pieces = [(200, 0.0), (np.pi / 2 * 20, 1 / 20), (200, 0.0), (np.pi / 2 * 15, -1 / 15), (200, 0.0),
              (300, 1 / 500), (200, 0.0), (5, 1 / 20), (200, 0.0), (np.pi * 12, 1 / 12), (200, 0.0)]
    s, k = [0.0], [0.0]
    for length, kappa in pieces:
        n = max(int(np.ceil(length)), 2)
        s += list(s[-1] + length * np.arange(1, n + 1) / n)
        k += [kappa] * (n - 1) + [0.0]
    return Route("designed", np.array(s), np.zeros(len(s)), curvature_1pm=np.array(k)), pieces


def test_turn_count_matches_designed_route():
    route, _ = designed_route()
    cyc = to_cycle(route, 10.0)
    iv = discretise(cyc)
    on, count = aux.turn_signals(iv.extra["curvature_1pm"], iv.speed_mps, iv.dt_s, aux.LightingParams())
    assert int(count) == 3  # left 90°, right 90°, left hairpin; not the long bend, not the wiggle
    # signal time: each turn's duration plus the 3 s lead (±1 interval at the ramps)
    arcs = [np.pi / 2 * 20, np.pi / 2 * 15, np.pi * 12]
    expected = sum(a / 10.0 + 3.0 for a in arcs)
    assert float(np.sum(iv.dt_s[on])) == pytest.approx(expected, abs=3 * 0.2)


def test_turn_count_bundled_circuit():
    route = load_route("hilly_circuit", laps=2)
    iv = discretise(to_cycle(route, 7.0))
    k = iv.extra["curvature_1pm"]
    p = aux.LightingParams()
    _, n = aux.turn_signals(k, iv.speed_mps, iv.dt_s, p)
    _, n_right = aux.turn_signals(-k, iv.speed_mps, iv.dt_s, replace(p))
    assert int(n) == 12  # 6 corners a lap
    assert int(n_right) == 12
    _left_only, n_left = aux.turn_signals(np.maximum(k, 0.0), iv.speed_mps, iv.dt_s, p)
    assert int(n_left) == 10  # 5 left corners a lap, 1 right


def test_turn_signals_vectorised_over_rows():
    route, _ = designed_route()
    iv = discretise(to_cycle(route, 10.0))
    k = np.stack([iv.extra["curvature_1pm"], np.zeros_like(iv.dt_s)])
    on, count = aux.turn_signals(k, iv.speed_mps, iv.dt_s, aux.LightingParams())
    assert count.tolist() == [3, 0] and on.shape == k.shape and not on[1].any()


def test_lighting_power_and_brake_lamps_in_the_chain():
    veh = qsim.load_vehicle("compact_bev", {"auxiliaries.lighting.headlights_on": True})
    res = qsim.simulate(veh, "udds")
    fl = res.flows
    p = aux.LightingParams()
    braking = (fl.wheel.torque_nm < 0) | (fl.intervals.speed_mps <= 0)
    expected = (p.low_beam_w + p.tail_w + p.brake_w * braking) * fl.intervals.dt_s  # no curvature: no signals
    assert res.losses()["lighting"] == pytest.approx(float(np.sum(expected)))


# ------------------------------------------------------------------------------------ steering


def test_steering_standby_on_a_straight_and_more_at_low_speed():
    p = aux.SteeringParams()
    t = np.arange(20.0)
    straight = aux.steering(p, np.zeros(20), np.full(20, 10.0), t)
    assert np.all(straight == p.standby_w)
    ramp = np.linspace(0.0, 0.1, 20)  # same curvature rate at two speeds
    slow = aux.steering(p, ramp, np.full(20, 2.0), t)
    fast = aux.steering(p, ramp, np.full(20, 20.0), t)
    assert np.all(slow > fast) and np.all(fast > p.standby_w)
    # hand value: dδ/dt = i_s·L·dκ/dt; M = M_park·v_h²/(v_h² + v²)
    rate = 15.0 * 2.7 * (0.1 / 19.0)
    assert slow[5] == pytest.approx(10.0 + 50.0 * 25.0 / (25.0 + 4.0) * rate / 0.7)


# ------------------------------------------------------------------------------------ chain wiring


@pytest.mark.parametrize("name", ["compact_bev", "midsize_conventional"])
def test_chain_lines_and_balance(name):
    base = qsim.simulate(name, "udds")
    veh = qsim.load_vehicle(name, ALL_AUX)
    res = qsim.simulate(veh, "udds")
    losses = res.losses()
    for line in aux.LINES:
        assert line in losses and losses[line] > 0
        assert line not in base.losses()  # only with an [auxiliaries] section
    s = res.summary()
    assert abs(s["balance_residual_j"]) <= 1e-9 * s["throughput_j"]
    aux_j = sum(losses[k] for k in aux.LINES)
    if name == "compact_bev":
        extra = s["battery_j"] - base.summary()["battery_j"]
        assert aux_j < extra < 1.1 * aux_j  # drawn through the pack (its losses on top)
    else:
        alt = veh.accessories.alternator_efficiency
        assert losses["alternator"] - base.losses()["alternator"] == pytest.approx(aux_j * (1 / alt - 1), rel=1e-9)
        assert s["fuel_j"] > base.summary()["fuel_j"]


def test_ambient_column_per_sample():
    t = np.arange(0.0, 101.0)
    v = np.full(t.size, 10.0)
    amb = np.linspace(-10.0, 30.0, t.size)
    cyc = Cycle(name="amb", time_s=t, speed_mps=v, extra={"ambient_temp_c": amb})
    iv = discretise(cyc)
    assert np.allclose(iv.extra["ambient_temp_c"], 0.5 * (amb[1:] + amb[:-1]))
    veh = qsim.load_vehicle("compact_bev", {"auxiliaries.hvac.heating": "resistive"})
    res = qsim.simulate(veh, cyc)
    hv = res.flows.auxiliaries.hvac_w
    expected = aux.hvac(veh.auxiliaries.hvac, iv.extra["ambient_temp_c"]).power_w
    assert np.allclose(hv, expected)
    k21 = int(np.argmin(np.abs(iv.extra["ambient_temp_c"] - 21.0)))  # interval at the set-point (21 °C)
    assert hv[0] > hv[40] > hv[k21 - 2] and hv[k21] == 0.0  # heating falls towards the set-point
    assert hv[-1] > hv[k21 + 5] > 0.0  # cooling above it


def test_schema_errors_name_the_key():
    with pytest.raises(QsimError, match=r"unknown key auxiliaries\.hvac\.set_point.*did you mean 'set_point_c'"):
        qsim.load_vehicle("compact_bev", {"auxiliaries.hvac.set_point": 20.0})
    with pytest.raises(QsimError, match=r"auxiliaries\.hvac\.heating"):
        qsim.load_vehicle("compact_bev", {"auxiliaries.hvac.heating": "gas"})
    with pytest.raises(QsimError, match=r"auxiliaries\.lighting\.low_beam_w must be >= 0"):
        qsim.load_vehicle("compact_bev", {"auxiliaries.lighting.low_beam_w": -1.0})


def test_vehicle_without_auxiliaries_unchanged():
    veh = qsim.load_vehicle("compact_bev")
    assert veh.auxiliaries is None
    res = qsim.simulate(veh, "udds")
    assert res.flows.auxiliaries is None
    assert not set(aux.LINES) & set(res.losses())
