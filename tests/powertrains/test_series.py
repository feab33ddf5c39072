"""The series-hybrid chain (qsim.powertrains.series_hev): bus balance, audit, summary, vehicle file, CLI errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import qsim
from qsim.core.errors import OptionError, VehicleError
from qsim.io.resources import data_dir

ROOT = Path(__file__).resolve().parent.parent.parent
STRATEGIES = ("thermostat", "power_follower", "ecms")  # dp: tests/strategies/test_strategies.py
THERMO = "[control.thermostat]\nsoc_low = 0.5\nsoc_high = 0.7"


@pytest.fixture(scope="module")
def veh():
    return qsim.load_vehicle("series_hev")


def variant(tmp_path, text: str = "", **replace: tuple[str, str]) -> Path:
    """The bundled series_hev.toml with text replacements ``label=(old, new)`` and ``text`` appended."""
    src = (data_dir("vehicles") / "series_hev.toml").read_text()
    for old, new in replace.values():
        assert src.count(old) == 1, old
        src = src.replace(old, new)
    p = tmp_path / "bad.toml"
    p.write_text(src + "\n" + text)
    return p


@pytest.mark.parametrize("cycle", ["udds", "hwfet", "us06", "nycc"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_bus_balances_and_audit_closes(veh, cycle, strategy):
    r = qsim.simulate(veh, cycle, strategy=strategy)
    fl = r.flows
    gs = fl.hybrid.genset
    bat = fl.battery
    # every interval: motor electric + accessories = generator + battery terminal (+ unserved)
    lhs = fl.motor.elec_power_w + fl.accessories.bus_power_w
    rhs = gs.electric_power_w + bat.terminal_power_w + bat.unserved_w
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-6 * np.max(np.abs(lhs)))
    # genset: fuel = electric out + generator loss + engine loss, per interval
    np.testing.assert_allclose(gs.fuel_power_w, gs.electric_power_w + gs.generator_loss_w + gs.engine_loss_w,
                               rtol=1e-12, atol=1e-9)
    s = r.summary()
    assert abs(s["balance_residual_j"]) <= 1e-9 * s["throughput_j"]
    assert s["losses_j"]["generator"] > 0 and s["losses_j"]["engine"] > 0 and s["sources_j"]["fuel"] > 0
    # fuel in the summary (core) = genset fuel (incl. start penalty)
    assert s["fuel_g"] == pytest.approx(float(np.sum(gs.fuel_rate_gps * fl.intervals.dt_s)))
    assert s["strategy"] == strategy
    assert s["engine_starts"] == int(np.count_nonzero(gs.starts))


def test_wheel_side_matches_the_bev_chain(veh):
    """The series chain's wheel side is the electric chain's: same motor demand as a BEV built from
    the same file without engine and generator."""
    from qsim.core.cycle import discretise
    from qsim.io.vehicle import build_vehicle
    from qsim.powertrains.series_hev import bus_demand

    raw = {k: v for k, v in veh.raw.items() if k not in ("engine", "generator", "genset", "control")}
    raw["powertrain"] = "bev"
    bev = build_vehicle(raw, "bev")
    iv = discretise(qsim.load_cycle("udds"))
    r = qsim.simulate(bev, "udds")
    side = bus_demand(veh, iv)
    np.testing.assert_allclose(side.motor.elec_power_w, r.flows.motor.elec_power_w, rtol=1e-12)
    # the engine's inertia is not on the wheels in a series hybrid
    assert veh.derived["rotating_mass_kg"] == pytest.approx(bev.derived["rotating_mass_kg"])


def test_summary_and_timeseries_fields(veh):
    s = qsim.simulate(veh, "udds").summary()
    for k in ("strategy", "engine_starts", "fuel_cs_corrected_l_per_100km", "fuel_cs_corrected_g", "cs_factor",
              "delta_soc", "charge_sustaining", "equivalence_factor", "genset_best_efficiency"):
        assert k in s
    json.dumps(s, allow_nan=False)
    assert s["strategy"] == "ecms" and s["equivalence_factor"] > 0
    bev = qsim.simulate("compact_bev", "udds").summary()
    assert "fuel_cs_corrected_g" not in bev and "strategy" not in bev
    ts = qsim.simulate(veh, "udds", strategy="thermostat").timeseries_arrays()
    for k in ("genset_power_w", "generator_torque_nm", "engine_on", "fuel_rate_gps", "soc", "loss_generator_w"):
        assert k in ts and ts[k].shape == ts["time_s"].shape


def test_cs_correction_sign_and_factor(veh):
    """A run that ends below its start is charged for the deficit: corrected > raw fuel, by the stated
    factor times the released stored energy."""
    s = qsim.simulate(veh, "hwfet", strategy="thermostat", soc_init=0.69).summary()
    assert s["delta_soc"] < 0 and s["battery_released_j"] > 0
    assert s["fuel_cs_corrected_j"] == pytest.approx(s["fuel_j"] + s["cs_factor"] * s["battery_released_j"])
    assert s["fuel_cs_corrected_g"] > s["fuel_g"]
    assert 2.5 < s["cs_factor"] < 4.0  # 1/(η_genset,best·η_charge) ≈ 1/(0.33·0.93)


def test_strategy_option_errors(veh):
    with pytest.raises(OptionError, match="unknown strategy 'ecm'.*did you mean 'ecms'"):
        qsim.simulate(veh, "udds", strategy="ecm")
    with pytest.raises(OptionError, match="series hybrid"):
        qsim.simulate("compact_bev", "udds", strategy="ecms")
    with pytest.raises(OptionError, match="series hybrid"):
        qsim.simulate("compact_bev", "udds", vs_optimum=True)


@pytest.mark.parametrize("edit, match", [
    ({"a": (THERMO, "[control.thermostat]\nsoc_low = 0.7\nsoc_high = 0.6")},
     r"control\.thermostat: soc_low \(0\.7\) must be below soc_high \(0\.6\)"),
    ({"a": ("[control.power_follower]\nsoc_low = 0.5", "[control.power_follower]\nsoc_low = 0.75")},
     r"control\.power_follower: soc_low \(0\.75\) must be below soc_high \(0\.7\)"),
    ({"a": (THERMO, "[control.thermostat]\nsoc_low = 0.5\nsoc_high = 1.2")},
     r"control\.thermostat\.soc_high must be <= 1(\.0)? \(got 1\.2\)"),
    ({"a": ("[control.thermostat]\nsoc_low = 0.5", "[control.thermostat]\nsoc_low = -0.1")},
     r"control\.thermostat\.soc_low must be >= 0"),
    ({"a": (THERMO, "[control.thermostat]\nsoc_low = 0.5\nsoc_high = 0.9")},
     r"control\.thermostat\.soc_high \(0\.9\) lies outside the battery's SOC window"),
    ({"a": ('strategy = "ecms"', 'strategy = "fuzzy"')}, r"control\.strategy: 'fuzzy' is not one of"),
    ({"a": ("[control.dp]\nsoc_grid_points = 500", "[control.dp]\nsoc_grid_points = 5")},
     r"control\.dp\.soc_grid_points must be >= 11"),
    ({"a": ("[control.dp]\nsoc_grid_points = 500", "[control.dp]\nsoc_grid_point = 500")},
     r"unknown key control\.dp\.soc_grid_point.*did you mean 'soc_grid_points'"),
    ({"a": ("min_power_w = 0.0", "min_power_w = 9000.0\nmax_power_w = 8000.0")}, r"genset: empty genset power range"),
    ({"a": ("speed_ratio = 1.0", "speed_ratio = 20.0")}, r"genset: empty operating envelope"),
    ({"a": ('[generator]\nmodel = "map"', '[generator]\nmodel = "mapp"')}, r"generator\.model: 'mapp' is not one of"),
    ({"a": ('peak_power_w = 40000.0', 'peak_power_w = 40000.0\npeak_torque_nm = 100.0')},
     r"generator: give peak_torque_nm or peak_power_w, not both"),
])
def test_bad_hybrid_parameters(tmp_path, edit, match):
    p = variant(tmp_path, **edit)
    with pytest.raises(VehicleError, match=match) as exc:
        qsim.load_vehicle(p)
    assert str(p) in exc.value.message  # the error names the file


def test_series_sections_need_the_series_powertrain(tmp_path):
    p = variant(tmp_path, a=('powertrain = "series_hev"', 'powertrain = "bev"'))
    with pytest.raises(VehicleError, match=r"'bev' has no \[engine\]"):
        qsim.load_vehicle(p)
    p = variant(tmp_path, a=("[generator]\nmodel", "[unused]\nmodel"))
    with pytest.raises(VehicleError, match=r"unknown key unused"):
        qsim.load_vehicle(p)


def test_missing_generator(tmp_path):
    src = (data_dir("vehicles") / "series_hev.toml").read_text()
    start = src.index("[generator]")
    end = src.index("[genset]")
    p = tmp_path / "nogen.toml"
    p.write_text(src[:start] + src[end:])
    with pytest.raises(VehicleError, match=r"powertrain 'series_hev' needs a \[generator\] section"):
        qsim.load_vehicle(p)


def test_cli_error_line_and_run(tmp_path):
    p = variant(tmp_path, a=("[control.thermostat]\nsoc_low = 0.5\nsoc_high = 0.7",
                             "[control.thermostat]\nsoc_low = 0.7\nsoc_high = 0.6"))
    out = subprocess.run([sys.executable, "-m", "qsim", "run", str(p), "udds"], capture_output=True, text=True,
                         cwd=ROOT, check=False)
    assert out.returncode != 0
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: ") and "control.thermostat" in lines[0]
    assert "Traceback" not in out.stderr
    ok = subprocess.run([sys.executable, "-m", "qsim", "run", "series_hev", "udds", "--format", "json"],
                        capture_output=True, text=True, cwd=ROOT, check=False)
    assert ok.returncode == 0, ok.stderr
    s = json.loads(ok.stdout)
    assert s["powertrain"] == "series_hev" and s["fuel_cs_corrected_l_per_100km"] > 0


@pytest.mark.parametrize("edit, needle", [
    ({"a": (THERMO, "[control.thermostat]\nsoc_low = 0.6\nsoc_high = 0.6")}, "soc_low (0.6) must be below soc_high"),
    ({"a": ("speed_ratio = 1.0", "speed_ratio = 20.0")}, "genset: empty operating envelope"),
    ({"a": ("min_power_w = 0.0", "min_power_w = 9000.0\nmax_power_w = 8000.0")}, "genset: empty genset power range"),
    ({"a": (THERMO, "[control.thermostat]\nsoc_low = 0.5\nsoc_high = 1.2")}, "control.thermostat.soc_high must be <= 1"),
    ({"a": ("[control.power_follower]\nsoc_low = 0.5", "[control.power_follower]\nsoc_low = -0.2")},
     "control.power_follower.soc_low must be >= 0"),
    ({"a": ("[control.dp]\nsoc_grid_points = 500", "[control.dp]\nsoc_grid_points = 500\nsoc_max = 1.5")},
     "control.dp.soc_max must be <= 1"),
    ({"a": ("soc_max = 0.8", "soc_max = 1.2")}, "battery.soc_max must be <= 1"),
])
def test_bad_strategy_parameters_give_one_error_line(tmp_path, edit, needle):
    """§7: soc_low ≥ soc_high, an empty genset envelope, a SOC window outside [0, 1]: through the CLI
    one ``Error:`` line naming the file and the key, exit code 1, no traceback."""
    from click.testing import CliRunner

    from qsim.cli.app import cli

    p = variant(tmp_path, **edit)
    res = CliRunner().invoke(cli, ["run", str(p), "udds", "--strategy", "thermostat"])
    assert res.exit_code == 1
    assert res.exception is None or isinstance(res.exception, SystemExit)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: "), res.stderr
    assert needle in lines[0] and str(p) in lines[0] and "Traceback" not in res.output


def test_operating_line_for_plots_and_metadata(veh):
    """The genset line travels with the result (plots draw it, the Parquet metadata stores it)."""
    fl = qsim.simulate(veh, "udds").flows
    L = veh.genset.line
    np.testing.assert_array_equal(fl.hybrid.operating_line["speed_radps"], L.engine_speed_radps)
    np.testing.assert_array_equal(fl.hybrid.operating_line["torque_nm"], L.engine_torque_nm)
    assert fl.hybrid.line.best_power_w == L.best_power_w


def test_timeseries_written(tmp_path, veh):
    from qsim.io.output import read_result_parquet, write_timeseries

    r = qsim.simulate(veh, "udds", strategy="power_follower")
    path = tmp_path / "hev.parquet"
    write_timeseries(r, path)
    table, meta = read_result_parquet(path)
    assert "genset_power_w" in table.column_names and meta["units"]["genset_power_w"] == "W"
    assert meta["summary"]["strategy"] == "power_follower"
    assert "operating_line_json" in table.schema.metadata or b"operating_line_json" in table.schema.metadata
