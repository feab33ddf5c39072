"""Conventional car's LV power net: alternator map, LV battery (Rint), set-point modes, fuel effect."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.real import powernet
from qsim.core.cycle import Cycle
from qsim.core.errors import QsimError
from qsim.powertrains import power_net as pn

NAME = "midsize_conventional_powernet"


def veh(**over):
    return qsim.load_vehicle(NAME, over)


def balance_ok(res):
    s = res.summary()
    return abs(s["balance_residual_j"]) <= 1e-9 * s["throughput_j"]


# ------------------------------------------------------------------------------------ hand cases


def test_lv_battery_one_interval_hand_computed():
    """12 V battery at SOC 0.5: V_oc = 11.8 + 0.9·0.5 = 12.25 V, R = 8 mΩ, 100 W for 10 s:
    I = (12.25 − √(12.25² − 4·0.008·100))/(2·0.008) = 8.20725 A, V_oc·I = 100.5389 W,
    I²R = 0.53887 W, SOC after = 0.5 − 8.20725·10/(70·3600) = 0.4996743."""
    b = pn.LvBatteryParams(soc_init=0.5)
    f = pn.lv_battery(b, np.array([100.0]), np.array([10.0]))
    assert f.chemical_power_w[0] == pytest.approx(100.53887226, rel=1e-9)
    assert f.internal_loss_w[0] == pytest.approx(0.53887226, rel=1e-8)
    assert f.soc[0] == pytest.approx(0.49967431528, rel=1e-10)
    assert f.chemical_power_w[0] - f.internal_loss_w[0] == pytest.approx(100.0, rel=1e-12)
    # charging: the same formula, current negative, loss still positive
    c = pn.lv_battery(b, np.array([-300.0]), np.array([10.0]))
    assert -300.0 < c.chemical_power_w[0] < 0.0 and c.internal_loss_w[0] > 0 and c.soc[0] > 0.5
    assert c.chemical_power_w[0] - c.internal_loss_w[0] == pytest.approx(-300.0, rel=1e-12)


def test_alternator_at_a_map_point_hand_computed():
    """Pulley 2.5: engine 1200 rpm → alternator 3000 rpm; at 400 W the bundled map gives
    η = 0.6139 (scripts/make_alternator_map.py), so the loss is 400·(1/0.6139 − 1) = 251.57 W.
    Zero output: zero loss; above the output limit the output is cut to the limit."""
    alt = veh().power_net.alternator
    w = np.array(1200.0 * 2 * np.pi / 60)
    p, loss = pn.alternator(alt, w, np.array(400.0))
    assert p == 400.0 and loss == pytest.approx(400.0 * (1 / 0.6139 - 1), rel=1e-6)  # (axis in the CSV to 4 decimals)
    assert pn.alternator(alt, w, np.array(0.0))[1] == 0.0
    cap = pn.max_electric_power(alt, w)
    assert 1200.0 < cap < 1400.0  # ≈ 98 A × 14 V at 3000 rpm
    assert pn.alternator(alt, w, np.array(5000.0))[0] == pytest.approx(cap)
    assert pn.max_electric_power(alt, np.array(0.0)) == 0.0  # engine off
    shaft = 400.0 + float(loss)
    assert pn.electric_for_shaft(alt, w, np.array(shaft)) == pytest.approx(400.0, rel=1e-9)


def test_single_interval_engine_carries_the_alternator():
    """One interval at constant speed on the flat: the engine torque with the power net exceeds the
    torque without electric loads by exactly (P_el + P_loss)/ω_e, and P_el is the load (regulated)."""
    cyc = Cycle(time_s=np.array([0.0, 1.0]), speed_mps=np.array([15.0, 15.0]), name="one")
    with_pn = qsim.simulate(veh(**{"power_net.mode": "regulated"}), cyc)
    v0 = veh()
    off = replace(v0, power_net=None, accessories=replace(v0.accessories, electrical_power_w=0.0))
    without = qsim.simulate(off, cyc)
    e1, e0 = with_pn.flows.engine, without.flows.engine
    assert e1.speed_radps[0] == e0.speed_radps[0]
    f = with_pn.flows.power_net
    assert f.alternator_electric_w[0] == pytest.approx(400.0)
    p, loss = pn.alternator(v0.power_net.alternator, e1.speed_radps, np.array([400.0]))
    assert (e1.torque_nm[0] - e0.torque_nm[0]) * e1.speed_radps[0] == pytest.approx(p[0] + loss[0], rel=1e-9)
    assert with_pn.losses()["alternator"] == pytest.approx(loss[0], rel=1e-12)
    assert balance_ok(with_pn)


# ------------------------------------------------------------------------------------ balance and modes


@pytest.mark.parametrize("mode", pn.MODES)
@pytest.mark.parametrize("over", [{}, {"engine.stop_at_standstill": True},
                                  {"power_net.battery.nominal_voltage_v": 42, "power_net.battery.capacity_ah": 25.0,
                                   "power_net.loads_w": 800.0},
                                  {"auxiliaries.hvac.ambient_temp_c": 32.0, "auxiliaries.lighting.headlights_on": True}])
def test_energy_balance_closes(mode, over):
    res = qsim.simulate(veh(**{"power_net.mode": mode, **over}), "udds")
    assert balance_ok(res)
    lines = res.losses()
    assert {"alternator", "lv_battery_internal", "lv_battery_charge", "lv_loads"} <= set(lines)
    f = res.flows.power_net
    b = f.battery
    dt = res.flows.intervals.dt_s
    # bus: alternator + battery terminals = loads, every interval
    np.testing.assert_allclose(f.alternator_electric_w + b.terminal_power_w, f.loads_w, atol=1e-9)
    # the engine is stopped: the alternator gives nothing
    assert np.all(f.alternator_electric_w[~res.flows.engine.on] == 0.0)
    # the alternator's mechanical load is electric + loss, and the audit's alternator line is the loss
    assert np.sum(f.alternator_shaft_w * dt) == pytest.approx(np.sum((f.alternator_electric_w + f.alternator_loss_w) * dt))


def test_regulated_alternator_follows_the_load():
    """No start-stop, SOC at its set-point: the battery is idle and the alternator gives the load."""
    res = qsim.simulate(veh(**{"power_net.mode": "regulated"}), "udds")
    f = res.flows.power_net
    np.testing.assert_allclose(f.alternator_electric_w, f.loads_w, rtol=1e-12)
    assert np.all(f.battery.chemical_power_w == 0.0)
    assert f.battery.soc[-1] == pytest.approx(0.8)


def test_regulated_with_start_stop_recharges_the_battery():
    """At standstill the battery feeds the loads; afterwards the regulator recharges it, so over
    the cycle alternator output = loads + the battery's net charge + its I²R loss."""
    res = qsim.simulate(veh(**{"power_net.mode": "regulated", "engine.stop_at_standstill": True}), "udds")
    f = res.flows.power_net
    dt = res.flows.intervals.dt_s
    e = lambda x: float(np.sum(x * dt))
    b = f.battery
    assert e(b.chemical_power_w * (b.chemical_power_w > 0)) > 0  # it did discharge at the stops
    assert e(f.alternator_electric_w) == pytest.approx(e(f.loads_w) - e(b.chemical_power_w) + e(b.internal_loss_w),
                                                       rel=1e-12)
    assert abs(b.soc[-1] - 0.8) < 0.005  # back near the set-point (UDDS ends with a stop)


def test_braking_charge_uses_less_fuel_at_no_lower_lv_soc():
    """With the rule's SOC window starting at the initial SOC, the LV battery ends the UDDS at least
    as charged as it started (as with the regulated mode), and the car burns less fuel: the charge
    comes from braking that the friction brakes would have burnt."""
    over = {"power_net.battery.soc_min": 0.8}
    reg = qsim.simulate(veh(**{"power_net.mode": "regulated", **over}), "udds")
    brk = qsim.simulate(veh(**{"power_net.mode": "braking_charge", **over}), "udds")
    soc_reg = reg.flows.power_net.battery.soc[-1]
    soc_brk = brk.flows.power_net.battery.soc[-1]
    assert soc_brk >= soc_reg - 1e-12
    assert brk.summary()["fuel_j"] < 0.995 * reg.summary()["fuel_j"]
    assert brk.losses()["friction_brakes"] < reg.losses()["friction_brakes"]


def test_braking_charge_above_the_load_costs_no_fuel():
    res = qsim.simulate(veh(**{"power_net.mode": "braking_charge"}), "udds")
    f = res.flows.power_net
    charging = f.alternator_electric_w > f.loads_w + 1e-6
    assert charging.sum() > 20
    assert np.all(res.flows.engine.fuel_rate_gps[charging] == 0.0)  # in fuel cut-off


def test_fuel_effect_report():
    from qsim.studies.power_net import fuel_effect

    d = fuel_effect(NAME, "udds")
    reg, brk = d["modes"]["regulated"], d["modes"]["braking_charge"]
    assert reg["fuel_difference_vs_regulated_j"] == 0.0
    assert brk["fuel_difference_vs_regulated_j"] < 0.0
    # valued at equal LV battery energy it still saves fuel
    assert brk["lv_battery_released_j"] > 0.0 and brk["corrected_difference_vs_regulated_j"] < 0.0
    # electricity from fuel: 1/(η_alt·η_engine,marginal), between 2 and 6 J per J
    assert 2.0 < d["fuel_per_alternator_j"] < 6.0
    assert d["fuel_without_loads_j"] < reg["fuel_j"]


def test_battery_and_set_points_vectorised_over_rows():
    """Leading axes (design variants) are carried through the sequential SOC loops."""
    p = veh(**{"power_net.mode": "braking_charge"}).power_net
    loads = np.array([[300.0] * 50, [600.0] * 50])
    cap = np.full((1, 50), 1500.0)
    budget = np.where(np.arange(50) % 10 == 0, 1200.0, 0.0)[None]
    sp = pn.set_points(p, loads, cap, budget, np.ones(50))
    assert sp.shape == (2, 50)
    assert np.all(sp[:, ::10] > loads[:, ::10]) and np.all(sp[:, 1:10] == 0.0)  # charge while braking, else off
    b = pn.lv_battery(p.battery, loads - np.minimum(sp, cap), np.ones(50))
    assert b.soc.shape == (2, 50) and b.soc[1, -1] < b.soc[0, -1] < p.battery.soc_init


# ------------------------------------------------------------------------------------ validation, CLI


@pytest.mark.parametrize("over, message", [
    ({"power_net.battery.soc_min": 0.95}, "soc_min (0.95) must be below soc_max"),
    ({"power_net.battery.nominal_voltage_v": 24}, "nominal_voltage_v"),
    ({"power_net.mode": "smart"}, "mode"),
    ({"power_net.alternator.efficiency_map": "ALT_nope"}, "power_net.alternator"),
])
def test_bad_power_net_sections(over, message):
    with pytest.raises(QsimError) as info:
        veh(**over)
    assert message in str(info.value)


def test_power_net_only_on_conventional(tmp_path):
    text = (qsim.io.resources.data_dir("vehicles") / "compact_bev.toml").read_text() + "\n[power_net]\n"
    p = tmp_path / "bev.toml"
    p.write_text(text)
    with pytest.raises(QsimError, match=r"has no \[power_net\]; remove it or set powertrain = 'conventional'"):
        qsim.load_vehicle(str(p))


def test_cli_powernet():
    g = QsimGroup()
    g.add_command(powernet)
    r = CliRunner().invoke(g, ["powernet", NAME, "udds", "--format", "json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert set(d["modes"]) == set(pn.MODES)
    r = CliRunner().invoke(g, ["powernet", NAME, "udds"], env={"COLUMNS": "200"})
    assert r.exit_code == 0 and "alternator mechanical load on the engine" in r.output
    r = CliRunner().invoke(g, ["powernet", "midsize_conventional", "udds"])
    assert r.exit_code == 1 and "has no [power_net] section" in r.output
