"""A conventional car with a torque-converter automatic (qsim.powertrains.automatic): the audit on
every bundled cycle, lock-up bounds, ideal shifting against the shift map, the converter's load at a
stop by hand, and bad input as one ``Error:`` line.

The test car is the builders' Willans-line engine (fuel ∝ (T + T_f)·ω: every watt of converter or
pump loss costs fuel at the same rate, so the orderings below are strict) with a 6-speed box (ZF
6HP26 ratios, see docs/gearboxes.md) and the generic converter.
"""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from builders import CONV_BASE, conventional_file, merge, willans_fuel_gps, write_toml
from qsim.cli.app import cli
from qsim.core.audit import SINKS, SOURCES
from qsim.io.resources import bundled_names

IDLE, K_STALL = 80.0, 17.0  # the builders' idle speed; the generic converter's K at stall
AUTOMATIC = {
    "gearbox": {"ratios": [4.171, 2.340, 1.521, 1.143, 0.867, 0.691], "efficiency": 0.97, "shift": "shift_map",
                "pump_loss_w": 100.0, "pump_loss_w_per_radps": 0.5, "pump_loss_w_per_radps2": 0.002,
                "shift_map": {"demand_fractions": [0.0, 0.3, 1.0],
                              "upshift_engine_speeds_radps": [200.0, 300.0, 600.0],
                              "downshift_engine_speeds_radps": [150.0, 220.0, 450.0],
                              "min_time_in_gear_s": 2.0}},
    "final_drive.ratio": 3.2,
    "torque_converter": {"lockup_min_gear": 2, "lockup_min_speed_mps": 5.0},
}


def _car(tmp_path, changes=None, name="auto.toml"):
    conventional_file(tmp_path)
    return qsim.load_vehicle(write_toml(tmp_path / name, merge(merge(CONV_BASE, AUTOMATIC), changes)))


def _fuel(r) -> float:
    return float(r.summary()["fuel_g"]) if "fuel_g" in r.summary() else float(np.sum(r.flows.engine.fuel_rate_gps
                                                                                   * r.flows.intervals.dt_s))


@pytest.mark.parametrize("cyc", bundled_names("cycles"))
def test_the_audit_closes_on_every_bundled_cycle(tmp_path, cyc):
    r = qsim.simulate(_car(tmp_path), cyc)
    p = r.flows.power_w
    assert {"torque_converter", "transmission_pump"} <= set(p) <= set(SINKS) | set(SOURCES)
    per_interval = sum(p[k] for k in p if k in SOURCES) - sum(p[k] for k in p if k in SINKS)
    scale = sum(np.abs(p[k]) for k in p)
    assert np.all(np.abs(per_interval) <= 1e-9 * scale + 1e-9)
    assert np.all(np.asarray(p["torque_converter"]) >= -1e-9) and np.all(np.asarray(p["transmission_pump"]) >= 0.0)
    fuel_j = float(np.sum(r.flows.engine.fuel_power_w * r.flows.intervals.dt_s))
    assert abs(r.summary()["balance_residual_j"]) <= 1e-9 * fuel_j


def test_fuel_lies_between_the_converter_always_locked_and_never_locked(tmp_path):
    runs = {lock: qsim.simulate(_car(tmp_path, {"torque_converter.lockup": lock}, f"{lock}.toml"), "udds")
            for lock in ("always", "schedule", "never")}
    gears = {k: r.flows.gear for k, r in runs.items()}
    np.testing.assert_array_equal(gears["always"], gears["schedule"])  # the same gears: only lock-up differs
    np.testing.assert_array_equal(gears["never"], gears["schedule"])
    fuel = {k: _fuel(r) for k, r in runs.items()}
    assert fuel["always"] < fuel["schedule"] < fuel["never"], fuel
    tc = {k: r.losses()["torque_converter"] for k, r in runs.items()}
    assert tc["always"] < tc["schedule"] < tc["never"], tc
    assert all(r.summary()["trace_miss_s"] == 0 for r in runs.values())


def test_ideal_shifting_beats_the_shift_map(tmp_path):
    mapped = qsim.simulate(_car(tmp_path), "udds")
    ideal = qsim.simulate(_car(tmp_path, {"gearbox.shift": "min_fuel"}, "ideal.toml"), "udds")
    assert mapped.summary()["trace_miss_s"] == 0 and ideal.summary()["trace_miss_s"] == 0
    assert _fuel(ideal) < _fuel(mapped)
    assert not np.array_equal(ideal.flows.gear, mapped.flows.gear)


def test_idling_in_drive_at_a_stop_by_hand(tmp_path):
    from builders import cycle

    c = cycle([0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0])
    veh = _car(tmp_path)
    r = qsim.simulate(veh, c)
    e = r.flows.engine
    # the converter at stall at idle: T_p = (ω_idle/K)²; the pump c0 + c1·ω + c2·ω²; no accessories
    t_conv = (IDLE / K_STALL) ** 2
    pump_w = 100.0 + 0.5 * IDLE + 0.002 * IDLE**2
    np.testing.assert_allclose(e.speed_radps, IDLE, rtol=1e-15)
    np.testing.assert_allclose(e.torque_nm, t_conv + pump_w / IDLE, rtol=1e-12)
    np.testing.assert_allclose(e.fuel_rate_gps, willans_fuel_gps(IDLE, t_conv + pump_w / IDLE), rtol=1e-9)
    np.testing.assert_allclose(r.flows.power_w["torque_converter"], t_conv * IDLE, rtol=1e-12)
    # neutral at stop: only the pump loads the idling engine
    n = qsim.simulate(_car(tmp_path, {"torque_converter.neutral_at_stop": True}, "n.toml"), c)
    np.testing.assert_allclose(n.flows.engine.torque_nm, pump_w / IDLE, rtol=1e-12)
    np.testing.assert_allclose(n.flows.power_w["torque_converter"], 0.0)


def test_a_launch_multiplies_torque_through_the_open_converter(tmp_path):
    from builders import cycle

    # a 2 m/s² launch: the first interval's turbine runs at ~1/3 of the engine's speed
    r = qsim.simulate(_car(tmp_path), cycle([0.0, 1.0, 2.0], [0.0, 2.0, 4.0]))
    cf = r.flows.converter
    assert not cf.locked[0] and 0.2 < cf.speed_ratio[0] < 0.5
    tr = 2.0 - cf.speed_ratio[0] / 0.87  # the generic curve below coupling (maps/TC_GENERIC.csv)
    assert cf.turbine_torque_nm[0] / cf.pump_torque_nm[0] == pytest.approx(tr, rel=1e-5)
    assert cf.turbine_torque_nm[0] == pytest.approx(r.flows.gearbox.input_torque_nm[0], rel=1e-12)
    # on UDDS: where locked, the converter passes speed and torque with no loss
    u = qsim.simulate(_car(tmp_path), "udds")
    cf = u.flows.converter
    locked = cf.locked & (u.flows.intervals.speed_mps > 0)
    assert locked.mean() > 0.5
    np.testing.assert_array_equal(cf.loss_w[locked], 0.0)
    np.testing.assert_array_equal(cf.pump_speed_radps[locked], u.flows.gearbox.input_speed_radps[locked])


def _check_error(res, what):
    assert res.exit_code != 0 and res.stdout == ""
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), res.stderr
    assert what in lines[0], lines[0]
    assert "Traceback" not in res.stderr


CURVE_HEADER = "speed_ratio,torque_ratio,k_factor_radps_per_sqrtnm\n"


@pytest.mark.parametrize("changes, curve, what", [
    ({"gearbox.shift_map.downshift_engine_speeds_radps": [250.0, 220.0, 450.0]}, None,
     ("gearbox.shift_map.upshift_engine_speeds_radps / downshift_engine_speeds_radps: the downshift line 2→1 "
     "crosses the upshift line 1→2")),
    ({"gearbox.shift_map.upshift_speeds_mps": [[3.0, 4.0, 8.0]] * 5,
      "gearbox.shift_map.downshift_speeds_mps": [[2.0, 3.0, 6.0]] * 5,
      "gearbox.shift_map.upshift_engine_speeds_radps": None, "gearbox.shift_map.downshift_engine_speeds_radps": None},
     None, "the upshift lines of gears 1/2 and 2/3 cross"),
    ({"torque_converter.lockup_min_gear": 7}, None, "torque_converter.lockup_min_gear = 7 names a gear the gearbox lacks"),
    ({}, CURVE_HEADER + "0,2.0,17\n0.5,1.4,0\n0.9,1,25\n", "torque_converter.curve: k_factor must be > 0"),
    ({}, CURVE_HEADER + "0,2.0,17\n0.5,0.95,17\n0.9,1,25\n", "torque_converter.curve: torque_ratio must be ≥ 1"),
    ({"gearbox.shift_map.demand_fractions": [0.0, 0.5, 0.4]}, None, "demand_fractions must increase"),
])
def test_bad_input_is_one_error_line_naming_the_key(tmp_path, changes, curve, what):
    conventional_file(tmp_path)
    if curve is not None:
        (tmp_path / "bad_tc.csv").write_text(curve, encoding="utf-8")
        changes = {**changes, "torque_converter.curve": "bad_tc.csv"}
    path = write_toml(tmp_path / "bad.toml", merge(merge(CONV_BASE, AUTOMATIC), changes))
    _check_error(CliRunner().invoke(cli, ["run", str(path), "udds"]), what)


# the 2018 Camry LE's EPA label, mpg (fueleconomy.gov; the brief of issue 22)
CAMRY_LABEL = {"city_adjusted_mpg": 29.0, "highway_adjusted_mpg": 41.0, "combined_adjusted_mpg": 34.0}


def test_the_bundled_camry_like_sedan_is_within_5_percent_of_its_label():
    from qsim.studies.label import label

    got = {f["key"]: f["value"] for f in label("camry_2018_at8")["figures"]}
    for key, value in CAMRY_LABEL.items():
        assert got[key] == pytest.approx(value, rel=0.05), (key, got[key])


def test_the_camry_engine_map_has_the_published_peak_figures():
    veh = qsim.load_vehicle("camry_2018_at8")
    e = veh.engine
    assert float(np.max(e.max_torque(e.max_torque.x))) == pytest.approx(249.0, rel=1e-12)  # A25A-FKS: 249 N·m
    assert veh.derived["engine_peak_power_w"] == pytest.approx(151e3, rel=0.05)  # 151 kW rated (157.5 here)
    m = e.fuel_map
    ww, tt = np.meshgrid(m.x, m.y, indexing="ij")
    ok = (tt > 0) & (tt <= e.max_torque(ww) * (1 + 1e-9))
    eta = np.where(ok, tt * ww / (m(ww, tt) * 1e-3 * e.lhv_jpkg), 0.0)
    assert float(eta.max()) == pytest.approx(0.40, abs=2e-3)  # Toyota: 40 % peak brake efficiency


# ------------------------------------------------------------------------------------------- CVT

CVT = {"gearbox": {"model": "cvt", "ratio_min": 0.4, "ratio_max": 2.5, "ratio_steps": 41, "efficiency": 0.9},
       "final_drive.ratio": 5.5}


def _cvt(tmp_path, changes=None, name="cvt.toml"):
    conventional_file(tmp_path)
    (tmp_path / "cvt_eff.csv").write_text("ratio,torque_nm,efficiency\n0.4,0,0.85\n0.4,200,0.93\n"
                                          "2.5,0,0.81\n2.5,200,0.89\n", encoding="utf-8")
    return qsim.load_vehicle(write_toml(tmp_path / name, merge(merge(CONV_BASE, CVT), changes)))


SCHEDULE = {"gearbox.shift": "schedule", "gearbox.schedule_speeds_mps": [0.0, 10.0, 30.0],
            "gearbox.schedule_engine_speeds_radps": [120.0, 150.0, 220.0]}


def test_a_cvt_on_its_schedule_by_hand(tmp_path):
    from builders import cycle

    veh = _cvt(tmp_path, SCHEDULE)
    ratios = np.geomspace(2.5, 0.4, 41)
    np.testing.assert_allclose(veh.gear_ratios, ratios, rtol=1e-15)
    # cruising at 20 m/s: the schedule asks 185 rad/s, ratio 185·0.3/(20·5.5) = 0.5045; the grid's nearest (in log)
    r = qsim.simulate(veh, cycle([0.0, 10.0, 20.0], [20.0, 20.0, 20.0]))
    target = 185.0 * 0.3 / (20.0 * 5.5)
    k = int(np.argmin(np.abs(np.log(ratios) - np.log(target))))
    np.testing.assert_array_equal(r.flows.gear, k + 1)
    w_e = 20.0 / 0.3 * 5.5 * ratios[k]
    np.testing.assert_allclose(r.flows.engine.speed_radps, w_e, rtol=1e-12)
    # constant efficiency 0.9: the gearbox loss is the output power × (1/0.9 − 1)
    p_out = r.flows.final_drive.input_torque_nm * r.flows.final_drive.input_speed_radps
    np.testing.assert_allclose(r.flows.power_w["gearbox"], p_out * (1 / 0.9 - 1), rtol=1e-12)


def test_a_cvt_efficiency_map_by_hand(tmp_path):
    from builders import cycle

    veh = _cvt(tmp_path, {**SCHEDULE, "gearbox.efficiency_map": "cvt_eff.csv"})
    r = qsim.simulate(veh, cycle([0.0, 10.0, 20.0], [20.0, 20.0, 20.0]))
    fd = r.flows.final_drive
    ratio = veh.gear_ratios[r.flows.gear[0] - 1]
    t_in = fd.input_torque_nm[0] / ratio  # the torque the belt carries
    # bilinear over ratio × torque on the 2 × 2 map
    a, b = (ratio - 0.4) / 2.1, t_in / 200.0
    eta = (1 - a) * ((1 - b) * 0.85 + b * 0.93) + a * ((1 - b) * 0.81 + b * 0.89)
    p_out = fd.input_torque_nm[0] * fd.input_speed_radps[0]
    assert r.flows.power_w["gearbox"][0] == pytest.approx(p_out * (1 / eta - 1), rel=1e-12)


@pytest.mark.parametrize("launch", ["clutch", "converter"])
def test_a_cvt_closes_the_audit_on_every_bundled_cycle(tmp_path, launch):
    changes = {"gearbox.efficiency_map": "cvt_eff.csv"}
    if launch == "converter":
        changes["torque_converter"] = {"lockup_min_gear": 1, "lockup_min_speed_mps": 4.0}
    veh = _cvt(tmp_path, changes)
    for cyc in bundled_names("cycles"):
        r = qsim.simulate(veh, cyc)
        p = r.flows.power_w
        per_interval = sum(p[k] for k in p if k in SOURCES) - sum(p[k] for k in p if k in SINKS)
        assert np.all(np.abs(per_interval) <= 1e-9 * sum(np.abs(p[k]) for k in p) + 1e-9), cyc
        assert ("torque_converter" in p) == (launch == "converter")
        assert np.all(np.asarray(p["gearbox"]) >= -1e-9)


def test_the_cvt_on_its_optimal_line_beats_its_schedule(tmp_path):
    optimal = qsim.simulate(_cvt(tmp_path), "udds")
    scheduled = qsim.simulate(_cvt(tmp_path, SCHEDULE, "s.toml"), "udds")
    assert optimal.summary()["trace_miss_s"] == 0 and scheduled.summary()["trace_miss_s"] == 0
    assert _fuel(optimal) < _fuel(scheduled)


@pytest.mark.parametrize("changes, what", [
    ({"gearbox.ratio_min": 2.5, "gearbox.ratio_max": 0.4}, "gearbox.ratio_min (2.5) must be below gearbox.ratio_max (0.4)"),
    ({"gearbox.ratio_min": 1.0, "gearbox.ratio_max": 1.0}, "gearbox.ratio_min (1) must be below gearbox.ratio_max (1)"),
    ({"gearbox.ratios": [3.0, 1.0]}, "not gearbox.ratios"),
])
def test_bad_cvt_input_is_one_error_line(tmp_path, changes, what):
    conventional_file(tmp_path)
    path = write_toml(tmp_path / "bad.toml", merge(merge(CONV_BASE, CVT), changes))
    _check_error(CliRunner().invoke(cli, ["run", str(path), "udds"]), what)


def test_perf_shows_the_converter_multiplying_torque_at_launch(tmp_path):
    from qsim.studies.performance import envelope, launch

    veh = _car(tmp_path)
    # the builders' engine: 200 N·m flat, no accessories; the generic converter at stall: T_p = ω_p²/K²
    got = launch(veh)
    assert got["launch_engine_torque_nm"] == pytest.approx(200.0, rel=1e-9)
    assert got["stall_speed_radps"] == pytest.approx(K_STALL * np.sqrt(200.0), rel=1e-9)  # 240 rad/s
    assert got["launch_torque_multiplication"] == pytest.approx(2.0, rel=1e-12)
    # the tractive force from rest in first gear: 400 N·m through 1st (4.171, η 0.97) and the final drive
    env = envelope(veh, np.array([0.0]))
    assert env.gear[0] == 1
    assert env.force_n[0] == pytest.approx(400.0 * 4.171 * 0.97 * 3.2 * 0.96 / 0.3, rel=1e-9)
    # the same car with a clutch (no converter) launches with the engine's 200 N·m only
    manual = conventional_file(tmp_path, merge(AUTOMATIC, {"torque_converter": None, "gearbox.pump_loss_w": None,
                                                           "gearbox.pump_loss_w_per_radps": None,
                                                           "gearbox.pump_loss_w_per_radps2": None}), name="m.toml")
    assert envelope(qsim.load_vehicle(manual), np.array([0.0])).force_n[0] == pytest.approx(env.force_n[0] / 2,
                                                                                            rel=1e-9)
    res = CliRunner().invoke(cli, ["perf", "camry_2018_at8", "--format", "json"])
    assert res.exit_code == 0 and '"launch_torque_multiplication": 2.0' in res.stdout


def test_the_plots_and_the_report_show_the_shift_map_and_the_lock_up(tmp_path):
    pytest.importorskip("matplotlib")
    from qsim.reports import plots
    from qsim.reports.html import write_report
    from qsim.studies.compare import as_result_data

    r = qsim.simulate("camry_2018_at8", "udds")
    ts = r.timeseries_arrays()
    cf = r.flows.converter
    np.testing.assert_array_equal(ts["converter_locked"], cf.locked)
    assert 0.0 <= ts["shift_demand"].min() and ts["shift_demand"].max() <= 1.0
    data = as_result_data(r)
    assert {"engine_map", "shift_map"} <= set(plots.available_kinds(data))
    fig = plots.figure(r, "shift_map")
    ax = fig.axes[0]
    # 7 gear pairs × (up, down) lines, and the points: filled (locked) and hollow (open) per gear
    assert len([ln for ln in ax.get_lines() if len(ln.get_xdata()) == 4]) == 14
    n_points = sum(len(c.get_offsets()) for c in ax.collections)
    assert n_points == int(np.sum(ts["speed_mps"] > 0))
    eng = plots.figure(r, "engine_map").axes[0]
    assert any("converter open" in t.get_text() for t in eng.get_legend().get_texts())
    page = (tmp_path / "r.html")
    write_report(r, page)
    html = page.read_text(encoding="utf-8")
    assert "Shift map: upshift (solid) and downshift (dashed)" in html and "converter" in html
