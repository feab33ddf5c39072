"""Every case of issue 20, each a test, through the installed ``qsim``: the tracebacks seen (each
now one ``Error:`` line or a finite result) and the wrong numbers that looked right (now an error,
or a number that respects the limit). :func:`fuzzing.judge` checks the form of each exit
(exit 0: finite, balanced JSON inside the SOC window; exit 1: exactly one ``Error:`` line).
"""

from __future__ import annotations

import json
import subprocess
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import fuzzing
import numpy as np
import pytest

from builders import write_cycle_csv
from qsim.io.resources import data_dir


def qsim_run(tmp_path: Path, *args: str, window=(0.0, 1.0), timeout: float = 300.0):
    case = fuzzing.Case("issue", list(args), tmp_path, soc_window=window, notes={"json": "json" in args})
    p = subprocess.run([*fuzzing.qsim_command(), *args], cwd=tmp_path, capture_output=True, text=True,
                       timeout=timeout, check=False)
    problem = fuzzing.judge(case, p.returncode, p.stdout, p.stderr)
    assert problem is None, (problem, p.stderr[-2000:])
    return p


def error_of(p) -> str:
    assert p.returncode == 1, p.stderr
    return p.stderr.strip()


def vehicle_with(tmp_path: Path, name: str, raw: dict[str, str]) -> Path:
    doc = tomllib.loads((data_dir("vehicles") / f"{name}.toml").read_text(encoding="utf-8"))
    path = tmp_path / "v.toml"
    path.write_text(fuzzing.dump_toml(doc, raw), encoding="utf-8")
    return path


def window_of(name: str) -> tuple[float, float]:
    doc = tomllib.loads((data_dir("vehicles") / f"{name}.toml").read_text(encoding="utf-8"))
    return fuzzing._soc_window(doc)


# ----------------------------------------------------------------------- --trace-miss follow


@pytest.mark.parametrize("vehicle, cycle", [("lev_trike", "udds"), ("series_hev", "us06"),
                                            ("midsize_conventional_powernet", "us06+hwfet")])
@pytest.mark.parametrize("fmt", ["table", "json"])
def test_trace_miss_follow_where_the_vehicle_misses(tmp_path, vehicle, cycle, fmt):
    p = qsim_run(tmp_path, "run", vehicle, cycle, "--trace-miss", "follow", "--format", fmt, window=window_of(vehicle))
    assert p.returncode == 0
    if fmt == "json":
        s = json.loads(p.stdout)
        assert s["trace_miss_mode"] == "follow" and s["distance_lost_m"] >= 0


@pytest.mark.parametrize("mode", ["flag", "follow"])
def test_report_of_a_vehicle_that_misses_the_trace(tmp_path, mode):
    p = qsim_run(tmp_path, "report", "lev_trike", "udds", "--trace-miss", mode, "-o", "r.html")
    assert p.returncode == 0 and (tmp_path / "r.html").stat().st_size > 1000


# ------------------------------------------------------------------ non-finite, absurd numbers


@pytest.mark.parametrize("key, value, says", [
    ("chassis.driver_mass_kg", "inf", "finite"),
    ("chassis.driver_mass_kg", "1e308", "<= 100000"),
    ("chassis.mass_kg", "150000.0", "<= 100000"),  # (a mass above 100 t)
    ("battery.temperature_c", "nan", "finite"),
    ("road_load.frontal_area_m2", '"2.22"', "must be a number"),
])
def test_absurd_vehicle_numbers_are_errors_naming_the_key(tmp_path, key, value, says):
    vehicle_with(tmp_path, "compact_bev", {key: value})
    err = error_of(qsim_run(tmp_path, "run", "v.toml", "udds", "--format", "json"))
    assert key in err and says in err


def test_a_coastdown_b_of_minus_inf(tmp_path):
    vehicle_with(tmp_path, "bolt_ev_coastdown", {"road_load.b_nspm": "-inf"})
    assert "road_load.b_nspm" in error_of(qsim_run(tmp_path, "run", "v.toml", "udds", "--format", "json"))


@pytest.mark.parametrize("speed", ["1e308", "1e300", "3e8", "151"])
def test_cycle_speeds_beyond_150_mps(tmp_path, speed):
    (tmp_path / "c.csv").write_text(f"time_s,speed_mps\n0,0\n1,5\n2,{speed}\n3,0\n")
    err = error_of(qsim_run(tmp_path, "run", "compact_bev", "c.csv", "--format", "json"))
    assert "line 4, column speed_mps" in err and "150" in err


def test_wind_of_1e308(tmp_path):
    (tmp_path / "c.csv").write_text("time_s,speed_mps,wind_mps\n0,0,0\n1,5,1e308\n2,0,0\n")
    assert "wind_mps" in error_of(qsim_run(tmp_path, "run", "compact_bev", "c.csv", "--format", "json"))


def test_a_sweep_range_that_would_overflow(tmp_path):
    err = error_of(qsim_run(tmp_path, "sweep", "compact_bev", "udds", "--set", "chassis.mass_kg=-1e308:1e308:1",
                            "-o", "out"))
    assert "more than" in err and not (tmp_path / "out").exists()


def test_a_negative_seed(tmp_path):
    err = error_of(qsim_run(tmp_path, "sweep", "compact_bev", "udds", "--set", "chassis.mass_kg=uniform(1000,2000)",
                            "--sample", "2", "--seed", "-1", "-o", "out"))
    assert "seed" in err


def test_trip_import_grade_window_of_1e308(tmp_path):
    write_cycle_csv(tmp_path / "t.csv", {"time_s": np.arange(10.0), "speed_mps": np.full(10, 5.0)})
    err = error_of(qsim_run(tmp_path, "trip", "import", "t.csv", "-o", "out.csv", "--grade-window-m", "1e308"))
    assert "grade_window_m" in err


# -------------------------------------------------------------------------- malformed files


def test_toml_nested_3000_deep(tmp_path):
    (tmp_path / "v.toml").write_text("x = " + "[" * 3000 + "]" * 3000 + "\n")
    assert "nested" in error_of(qsim_run(tmp_path, "run", "v.toml", "udds"))


def test_a_csv_field_over_131072_characters(tmp_path):
    (tmp_path / "c.csv").write_text("time_s,speed_mps\n0,0\n1," + "1" * 140_000 + "\n")
    assert "more than 100000" in error_of(qsim_run(tmp_path, "run", "compact_bev", "c.csv"))


def test_an_empty_fuel_map(tmp_path):
    (tmp_path / "fuel.csv").write_bytes(b"")
    vehicle_with(tmp_path, "midsize_conventional", {"engine.fuel_map": '"fuel.csv"'})
    assert "fuel.csv" in error_of(qsim_run(tmp_path, "run", "v.toml", "udds"))


def test_a_fuel_map_whose_torques_are_all_negative(tmp_path):
    doc = tomllib.loads((data_dir("vehicles") / "midsize_conventional.toml").read_text(encoding="utf-8"))
    src = (data_dir("maps") / f"{doc['engine']['fuel_map']}.csv").read_text(encoding="utf-8").splitlines()
    head = [ln for ln in src if ln and not ln.startswith("#")]
    cols = head[0].split(",")
    j = cols.index("torque_nm")
    rows = [head[0]] + [",".join(f"-{abs(float(c))!r}" if k == j else c for k, c in enumerate(r.split(",")))
                        for r in head[1:]]
    (tmp_path / "fuel.csv").write_text("\n".join(rows) + "\n")
    vehicle_with(tmp_path, "midsize_conventional", {"engine.fuel_map": '"fuel.csv"'})
    err = error_of(qsim_run(tmp_path, "run", "v.toml", "udds", "--format", "json"))
    assert "positive torque" in err or "duplicate" in err


def test_a_gpx_point_with_a_bad_longitude(tmp_path):
    pts = "".join(f'<trkpt lat="{48 + 1e-4 * k}" lon="{"abc" if k == 3 else 11 + 1e-4 * k}">'
                  f"<time>2024-05-01T10:00:{k:02d}Z</time></trkpt>" for k in range(30))
    (tmp_path / "t.gpx").write_text(f'<gpx version="1.1"><trk><trkseg>{pts}</trkseg></trk></gpx>')
    p = qsim_run(tmp_path, "trip", "import", "t.gpx", "-o", "out.csv")
    assert p.returncode in (0, 1)


def test_a_joined_cycle_name_over_255_characters(tmp_path):
    name = "+".join(["udds"] * 60)
    p = qsim_run(tmp_path, "run", "compact_bev", name, "--format", "json", window=window_of("compact_bev"))
    assert p.returncode == 0


# ------------------------------------------------------------------------------ corrupt state


def _small_sweep(tmp_path: Path) -> Path:
    p = qsim_run(tmp_path, "sweep", "lev_trike", "nycc", "--set", "chassis.mass_kg=200:300:50", "-o", "out",
                 "--workers", "1", "-q")
    assert p.returncode == 0
    return tmp_path / "out"


def test_a_manifest_with_many_variants(tmp_path):
    out = _small_sweep(tmp_path)
    m = json.loads((out / "_sweep.json").read_text())
    m["n_variants"] = "many"
    (out / "_sweep.json").write_text(json.dumps(m))
    err = error_of(qsim_run(tmp_path, "sweep", "lev_trike", "nycc", "--set", "chassis.mass_kg=200:300:50", "-o", "out",
                            "--resume", "--workers", "1"))
    assert "n_variants" in err


def test_a_truncated_part_is_run_again(tmp_path):
    out = _small_sweep(tmp_path)
    part = next(out.rglob("part-*.parquet"))
    part.write_bytes(part.read_bytes()[:100])
    assert "truncated" in error_of(qsim_run(tmp_path, "table", "out"))
    p = qsim_run(tmp_path, "sweep", "lev_trike", "nycc", "--set", "chassis.mass_kg=200:300:50", "-o", "out",
                 "--resume", "--workers", "1", "-q")
    assert p.returncode == 0
    assert qsim_run(tmp_path, "table", "out", "--format", "json").returncode == 0


def _baseline(tmp_path: Path, totals=None, **entry) -> Path:
    e = {"vehicle": "lev_trike", "cycle": "nycc", "totals": totals or {"battery_j": 1.0e5}, **entry}
    path = tmp_path / "b.json"
    path.write_text(json.dumps({"qsim_kind": "baseline", "format_version": 1, "entries": [e]}))
    return path


@pytest.mark.parametrize("text", [
    '{"qsim_kind": "baseline", "format_version": 1, "entries": [{"vehicle": "lev_trike", "cycle": "nycc", '
    '"totals": {"battery_j": ' + "9" * 400 + "}}]}",
    ('{"qsim_kind": "baseline", "format_version": 1, "entries": [{"vehicle": "lev_trike", "cycle": "nycc", '
    '"totals": {"battery_j": Infinity}}]}'),
    '{"qsim_kind": "baseline", "format_version": 1, "entries": [{"vehicle": 5, "cycle": "nycc", "totals": {}}]}',
    '{"qsim_kind": "baseline", "format_version": 1, "entries": [{"vehicle": ["a"], "cycle": "nycc", "totals": {}}]}',
    ('{"qsim_kind": "baseline", "format_version": 1, "entries": [{"vehicle": "a\\u0001b", "cycle": "nycc", '
    '"totals": {}}]}'),
])
def test_corrupt_baselines(tmp_path, text):
    (tmp_path / "b.json").write_text(text)
    error_of(qsim_run(tmp_path, "check", "b.json", "--junit", "j.xml"))


def test_junit_xml_stays_well_formed_with_control_characters(tmp_path):
    (tmp_path / "bad.csv").write_text("time_s,speed_mps\n0,0\n1,\x01\n")
    _baseline(tmp_path, vehicle="lev_trike", cycle="bad.csv")
    p = qsim_run(tmp_path, "check", "b.json", "--junit", "j.xml")
    assert p.returncode in (1, 4)
    ET.parse(tmp_path / "j.xml")


def test_check_rtol_inf_passes_an_unchanged_model(tmp_path):
    assert qsim_run(tmp_path, "baseline", "lev_trike", "--cycles", "nycc", "-o", "b.json").returncode == 0
    p = qsim_run(tmp_path, "check", "b.json", "--rtol", "inf", "--format", "json")
    assert p.returncode == 0 and json.loads(p.stdout)["passed"] is True


def test_no_numpy_warning_before_the_error_line(tmp_path):
    (tmp_path / "c.csv").write_text("time_s,speed_mps\n0,0\n1e-300,5\n2e-300,0\n")
    p = subprocess.run([*fuzzing.qsim_command(), "run", "compact_bev", "c.csv"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120, check=False)
    assert "RuntimeWarning" not in p.stderr
    assert fuzzing.judge(fuzzing.Case("x", [], tmp_path, notes={"json": False}), p.returncode, p.stdout,
                         p.stderr) is None


# -------------------------------------------------------------- wrong numbers that looked right


def test_lev_trike_on_us06_stops_at_its_soc_window(tmp_path):
    lo, hi = window_of("lev_trike")
    p = qsim_run(tmp_path, "run", "lev_trike", "us06", "--format", "json", window=(lo, hi))
    s = json.loads(p.stdout)
    assert s["soc_end"] == pytest.approx(lo, abs=1e-9)
    assert s["sources_j"]["unserved"] > 0 and s["trace_miss_s"] > 0


def test_a_24_hour_cycle_on_compact_bev_never_draws_more_than_the_pack_holds(tmp_path):
    t = np.arange(0.0, 86_400.0 + 1, 10.0)
    write_cycle_csv(tmp_path / "day.csv", {"time_s": t, "speed_mps": np.full(t.size, 25.0)})
    lo, hi = window_of("compact_bev")
    s = json.loads(qsim_run(tmp_path, "run", "compact_bev", "day.csv", "--format", "json", window=(lo, hi)).stdout)
    assert s["soc_end"] == pytest.approx(lo, abs=1e-9)
    show = json.loads(qsim_run(tmp_path, "show", "compact_bev", "--format", "json").stdout)
    # the pack released what its window holds (soc_init = soc_max here: the usable energy, ∫OCV dQ
    # from soc_max to soc_min), not the 390 MJ from an 86 MJ pack the unlimited run drew. 1e-6: the
    # usable energy is a 201-point trapezoid of the OCV table, the run's a sum over ~8 600 intervals
    assert s["soc_start"] == pytest.approx(hi)
    assert s["sources_j"]["battery_stored"] == pytest.approx(show["derived"]["battery_usable_energy_j"], rel=1e-6)
    assert s["sources_j"]["unserved"] > 0


def test_a_long_descent_never_charges_above_soc_max(tmp_path):
    t = np.arange(0.0, 3601.0, 1.0)
    write_cycle_csv(tmp_path / "down.csv", {"time_s": t, "speed_mps": np.full(t.size, 20.0),
                                            "grade": np.full(t.size, -0.1)})
    lo, hi = window_of("compact_bev")
    s = json.loads(qsim_run(tmp_path, "run", "compact_bev", "down.csv", "--format", "json", "--soc-init", str(hi - 0.05),
                            window=(lo, hi)).stdout)
    assert s["soc_end"] <= hi + 1e-12 and s["soc_end"] == pytest.approx(hi, abs=1e-9)


def test_a_gear_of_1e20(tmp_path):
    (tmp_path / "c.csv").write_text("time_s,speed_mps,gear\n0,0,1\n1,5,1e20\n2,0,1\n")
    assert "gear" in error_of(qsim_run(tmp_path, "run", "midsize_conventional", "c.csv"))


def test_a_gear_column_on_a_single_ratio_car(tmp_path):
    (tmp_path / "c.csv").write_text("time_s,speed_mps,gear\n0,0,1\n1,5,3\n2,0,1\n")
    assert "single ratio" in error_of(qsim_run(tmp_path, "run", "compact_bev", "c.csv"))


def test_soc_init_outside_the_window(tmp_path):
    assert "window" in error_of(qsim_run(tmp_path, "run", "compact_bev", "udds", "--soc-init", "0.99"))


def test_a_motor_envelope_without_driving_torque(tmp_path):
    """Found by the fuzz test (map family, seed 114446): max_torque_nm 0 at every speed made the map's
    scaling to peak_power_w divide by 0 and the run exit 0 with NaN totals."""
    (tmp_path / "env.csv").write_text("speed_radps,max_torque_nm,min_torque_nm\n0,0,-200\n500,0,-200\n1000,0,-100\n")
    vehicle_with(tmp_path, "compact_bev", {"motor.envelope": '"env.csv"'})
    assert "no driving torque" in error_of(qsim_run(tmp_path, "run", "v.toml", "udds", "--format", "json"))
