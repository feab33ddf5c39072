"""Range test (qsim.studies.range_test), the MCT, and the charger (qsim.stages.charger)."""

from __future__ import annotations

import json
import math
from itertools import pairwise
from pathlib import Path

import click
import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.reg import label_command, range_command
from qsim.core.cycle import Cycle
from qsim.core.errors import OptionError, VehicleError
from qsim.io.resources import bundled_names
from qsim.stages.charger import DEFAULT_CHARGER, charger_params, recharge
from qsim.studies.range_test import CSC_SPEED_MPS, MCT_SEQUENCE, mct_cycle, run_range

DATA = Path(__file__).parent.parent / "data"
FLAT = str(DATA / "flat_bev.toml")


def cruise(speed_mps: float = 20.0, duration_s: int = 600) -> Cycle:
    """Flat, constant speed from the first sample on: every interval is the same operating point."""
    n = duration_s + 1
    return Cycle(name="cruise", time_s=np.arange(float(n)), speed_mps=np.full(n, speed_mps))


@click.group(cls=QsimGroup)
def cli():
    pass


cli.add_command(range_command)
cli.add_command(label_command)


# ------------------------------------------------------------------------------ constant consumption


def test_constant_consumption_range_is_usable_energy_over_consumption():
    veh = qsim.load_vehicle(FLAT)
    # usable energy by hand: 100 cells × 3.7 V × 50 Ah × 3600 C/Ah × (0.9 - 0.1)
    usable = 100 * 3.7 * 50 * 3600 * 0.8
    assert veh.derived["battery_usable_energy_j"] == pytest.approx(usable, rel=1e-12)
    one = qsim.simulate(veh, cruise(), soc_init=0.9).summary()
    per_m = one["battery_j"] / one["distance_m"]
    res = run_range(veh, cruise())
    s = res.summary()
    # constant OCV and one operating point: the electrochemical energy per metre is the same in
    # every interval of every lap, and the last lap is cut exactly at soc_min, so the only error
    # is floating-point round-off
    assert s["range_m"] == pytest.approx(usable / per_m, rel=1e-12)
    assert s["usable_energy_j"] == pytest.approx(usable, rel=1e-12)
    assert s["battery_j"] == pytest.approx(usable, rel=1e-12)  # no regeneration: chemical = stored
    assert s["ended_by"] == "soc_limit" and s["soc_end"] == pytest.approx(0.1, abs=1e-15)
    assert s["laps"] == pytest.approx(s["range_m"] / 12000.0, rel=1e-12)
    assert 0 < s["laps"] % 1 < 1  # the final lap is partial
    for lap in s["lap_results"]:
        assert lap["electric_wh_per_km"] == pytest.approx(per_m / 3.6, rel=1e-12)
    assert s["first_miss_lap"] is None


def test_laps_carry_soc_and_match_single_runs():
    veh = qsim.load_vehicle("compact_bev")
    res = run_range(veh, "udds")
    laps = res.laps
    assert laps[0].soc_start == veh.battery.soc_max
    for a, b in pairwise(laps):
        assert b.soc_start == a.soc_end
    for lap in laps[:3]:
        s = qsim.simulate(veh, "udds", soc_init=lap.soc_start).summary()
        assert lap.battery_j == pytest.approx(s["battery_j"], rel=1e-12)
        assert lap.soc_end == pytest.approx(s["soc_end"], abs=1e-14)
    assert res.laps[-1].soc_end == veh.battery.soc_min
    assert res.summary()["usable_energy_j"] == pytest.approx(veh.derived["battery_usable_energy_j"], rel=1e-3)


# ------------------------------------------------------------------------------ trace misses


def step_cycle() -> Cycle:
    """20 m/s for 100 s, then 20 → 30 m/s in 1 s (10 m/s²: beyond the motor's torque), then 30 m/s."""
    t = np.arange(301.0)
    v = np.where(t <= 100, 20.0, 30.0)
    return Cycle(name="step", time_s=t, speed_mps=v)


def test_stop_on_first_trace_miss():
    res = run_range(FLAT, step_cycle(), stop_on_miss=True).summary()
    assert res["ended_by"] == "trace_miss"
    assert res["first_miss_lap"] == 1 and res["first_miss_time_s"] == 100.0
    assert res["first_miss_limit"] in ("motor_torque", "motor_power")  # 473 kW, 710 N·m asked of 80 kW, 250 N·m
    assert res["range_m"] == pytest.approx(20.0 * 100.0, rel=1e-12)  # driven up to the miss
    assert res["trace_miss_s"] == 0.0
    # without the option the same miss is reported and the test runs on to the SOC limit
    full = run_range(FLAT, step_cycle()).summary()
    assert full["ended_by"] == "soc_limit" and full["first_miss_lap"] == 1
    assert full["trace_miss_s"] == full["laps_completed"] + 1  # the 1 s step misses on every lap
    assert full["range_m"] > 10 * res["range_m"]


def test_miss_that_appears_as_the_battery_empties():
    """A sloped OCV (3.0 → 4.0 V over SOC 0 → 1) raises the current as the pack empties; a current
    limit 8 % above the full-pack current is first exceeded some laps into the test."""
    veh0 = qsim.load_vehicle(FLAT, overrides={"battery.cell": "sloped_cell.csv"})
    i_full = qsim.simulate(veh0, cruise(), soc_init=0.9).flows.battery.current_a[0]
    veh = qsim.load_vehicle(FLAT, overrides={"battery.cell": "sloped_cell.csv",
                                             "battery.max_current_a": float(1.08 * i_full)})
    full = run_range(veh, cruise()).summary()
    assert full["first_miss_lap"] > 1 and full["first_miss_limit"] == "battery_current"
    assert full["ended_by"] == "soc_limit"
    stop = run_range(veh, cruise(), stop_on_miss=True).summary()
    assert stop["ended_by"] == "trace_miss" and stop["end_lap"] == full["first_miss_lap"]
    lap_m = 12000.0
    assert stop["range_m"] == pytest.approx((stop["end_lap"] - 1) * lap_m + 20.0 * stop["first_miss_time_s"],
                                            rel=1e-12)
    assert stop["soc_end"] > veh.battery.soc_min


def test_us06_hwfet_compact_bev_first_miss():
    s = run_range("compact_bev", "us06+hwfet", stop_on_miss=True).summary()
    r = qsim.simulate("compact_bev", "us06+hwfet", soc_init=0.95)
    missed = np.asarray(r.flows.limits.missed)
    k = int(np.flatnonzero(missed)[0])
    iv = r.flows.intervals
    assert s["range_m"] == pytest.approx(float(np.sum(iv.speed_mps[:k] * iv.dt_s[:k])), rel=1e-12)
    assert s["first_miss_lap"] == 1


# ------------------------------------------------------------------------------ MCT


def test_mct_segments():
    c = mct_cycle()
    phases = np.asarray(c.phase[1:])
    names = list(dict.fromkeys(c.phase))
    assert names == [n for n in dict.fromkeys(MCT_SEQUENCE)]
    udds, hwfet = qsim.load_cycle("udds"), qsim.load_cycle("hwfet")
    for seg, ref in (("udds1", udds), ("udds4", udds), ("hwfet2", hwfet)):
        assert np.count_nonzero(phases == seg) == ref.time_s.size - 1
        np.testing.assert_array_equal(c.speed_mps[1:][phases == seg], ref.speed_mps[1:])
    assert np.count_nonzero(phases == "key_on_pause") == 2 * 15
    csc = c.speed_mps[1:][phases == "csc_m"]
    assert np.count_nonzero(csc == CSC_SPEED_MPS) == 1800 + 1  # the hold, plus the ramp's last sample
    assert CSC_SPEED_MPS == pytest.approx(65 * 0.44704)
    assert c.duration_s == 4 * 1369 + 2 * 765 + 2 * 15 + 2 * (2 * 29 + 1800)
    assert c.distance_m == pytest.approx(4 * udds.distance_m + 2 * hwfet.distance_m
                                         + 2 * CSC_SPEED_MPS * (1800 + 29), rel=1e-12)


def test_mct_range_reports_segments():
    s = run_range("bolt_ev_coastdown", "mct").summary()
    seg = {p["phase"]: p for p in s["phases"]}
    assert set(seg) == set(MCT_SEQUENCE)
    assert sum(p["distance_m"] for p in s["phases"]) == pytest.approx(s["range_m"], rel=1e-12)
    assert s["ended_by"] == "soc_limit"


# ------------------------------------------------------------------------------ charger


def test_recharge_of_a_flat_battery_by_hand():
    """Constant OCV E and resistance R, constant DC power P into the terminals:
    P = E·|I| + R·I²  →  |I| = (√(E² + 4RP) − E) / (2R); the charge Q·ΔSOC goes in at η_c·|I|."""
    veh = qsim.load_vehicle(FLAT)
    e, r_pack, q, eta_c, p = 370.0, 100 * 0.002, 50 * 3600.0, 0.98, 7000.0
    rc = recharge(veh.battery, DEFAULT_CHARGER, 0.1, 0.9)
    i = (math.sqrt(e * e + 4 * r_pack * p) - e) / (2 * r_pack)
    t = q * 0.8 / (eta_c * i)
    assert rc.duration_s == pytest.approx(t, rel=1e-9)
    assert rc.dc_energy_j == pytest.approx(p * t, rel=1e-9)
    assert rc.stored_energy_j == pytest.approx(e * q * 0.8, rel=1e-9)
    assert rc.internal_loss_j == pytest.approx(i * i * r_pack * t, rel=1e-9)
    assert rc.dc_energy_j == pytest.approx(rc.stored_energy_j + rc.internal_loss_j + rc.coulombic_loss_j, rel=1e-12)
    assert rc.ac_energy_j == pytest.approx(rc.dc_energy_j / 0.90, rel=1e-15)
    assert recharge(veh.battery, DEFAULT_CHARGER, 0.5, 0.5).ac_energy_j == 0.0


def test_charger_table_from_vehicle_file():
    over = {"charger.model": "table", "charger.dc_power_w": [1000.0, 5000.0, 11000.0],
            "charger.efficiency": [0.80, 0.90, 0.94], "charger.charge_power_w": 8000.0}
    veh = qsim.load_vehicle(FLAT, overrides=over)
    ch = charger_params(veh)
    assert ch.efficiency_at(8000.0) == pytest.approx(0.92)  # halfway between 5 and 11 kW
    rc = recharge(veh.battery, ch, 0.5, 0.6)
    assert rc.efficiency == pytest.approx(0.92) and rc.dc_power_w == 8000.0
    s = run_range(veh, cruise()).summary()
    assert s["wall_energy_j"] == pytest.approx(s["recharge"]["dc_energy_j"] / 0.92, rel=1e-12)
    assert s["wall_wh_per_km"] == pytest.approx(s["wall_energy_j"] / 3.6 / s["range_m"], rel=1e-12)
    assert charger_params(veh, efficiency=0.5).efficiency_at(1.0) == 0.5


@pytest.mark.parametrize("over, msg", [
    ({"charger.efficiency": 1.2}, "charger.efficiency"),
    ({"charger.model": "table", "charger.efficiency": 0.9}, "model = 'table' needs"),
    ({"charger.efficiency": 0.9, "charger.dc_power_w": [1.0, 2.0]}, "model = 'constant'"),
    ({"charger.efficiency": 0.9, "charger.power_w": 3.0}, "unknown key charger.power_w"),
])
def test_bad_charger_sections(over, msg):
    with pytest.raises(VehicleError, match=msg):
        qsim.load_vehicle(FLAT, overrides=over)


# ------------------------------------------------------------------------------ errors and CLI


def test_vehicle_without_battery():
    with pytest.raises(VehicleError, match="has no battery"):
        run_range("midsize_conventional")


def test_hybrid_is_not_range_tested():
    if "series_hev" not in bundled_names("vehicles"):
        pytest.skip("no bundled hybrid")
    with pytest.raises(VehicleError, match="covers battery-electric vehicles"):
        run_range("series_hev")


def test_vehicle_that_does_not_deplete():
    c = Cycle(name="rest", time_s=np.arange(11.0), speed_mps=np.zeros(11))
    veh = qsim.load_vehicle(FLAT, overrides={"accessories.electrical_power_w": 0.0})
    with pytest.raises(OptionError, match="does not deplete"):
        run_range(veh, c)


def _one_error_line(res) -> str:
    assert res.exit_code == 1, res.output
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), res.stderr
    return lines[0]


@pytest.mark.parametrize("args, needle", [
    (["range", "midsize_conventional"], "has no battery"),
    (["range", "no_such_car"], "no such file or bundled vehicle"),
    (["range", "compact_bev", "--cycle", "no_such_cycle"], "no such file or bundled cycle"),
    (["range", "compact_bev", "--charger-efficiency", "1.5"], "charger efficiency must be in (0, 1]"),
    (["range", "compact_bev", "--max-laps", "2"], "max_laps = 2"),
])
def test_cli_bad_inputs(args, needle):
    assert needle in _one_error_line(CliRunner().invoke(cli, args))


def test_cli_range_json_and_table():
    res = CliRunner().invoke(cli, ["range", FLAT, "--cycle", "hwfet", "--format", "json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["ended_by"] == "soc_limit" and doc["range_km"] > 0
    assert doc["lap_results"][0]["lap"] == 1 and doc["recharge"]["ac_energy_j"] > doc["recharge"]["dc_energy_j"]
    res = CliRunner().invoke(cli, ["range", "compact_bev", "--cycle", "us06+hwfet", "--stop-on-miss"],
                             terminal_width=160)
    assert res.exit_code == 0, res.output
    assert "first trace miss" in res.stdout and "motor_torque" in res.stdout and "[charger]" in res.stdout
