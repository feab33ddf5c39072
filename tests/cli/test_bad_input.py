"""Every bad-input path of issue 2 §8 through the real CLI.

Each must give exactly one line ``Error: <file>: <what is wrong> (<how to fix>)`` on stderr, nothing
on stdout, a non-zero exit code and never a traceback.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from builders import BEV_BASE, bev_file, flat_motor_map, merge, write_toml
from qsim.cli.app import cli

LINE = re.compile(r"^Error: (?P<file>[^:\n]+): (?P<what>[^\n]+) \((?P<fix>[^\n]+)\)$")

CELL_HEADER = "temperature_c,soc,ocv_v,r_discharge_ohm,r_charge_ohm,capacity_ah,coulombic_efficiency\n"


def _vehicle(folder: Path, changes=None, text=None, data=None, name="bad.toml") -> Path:
    bev_file(folder)  # a valid vehicle's data files next to it
    path = folder / name
    if data is not None:
        path.write_bytes(data)
    elif text is not None:
        path.write_text(text, encoding="utf-8")
    else:
        write_toml(path, merge(BEV_BASE, changes))
    return path


def _map(folder: Path, name: str, text: str) -> str:
    (folder / name).write_text(text, encoding="utf-8")
    return name


def _eff_map(folder: Path, name: str, bad_value: str) -> str:
    """The flat motor map with its first efficiency replaced."""
    eff, _ = flat_motor_map(folder, 0.9)
    rows = eff.read_text().splitlines()
    head, *_ = rows[1].rsplit(",", 1)
    rows[1] = f"{head},{bad_value}"
    return _map(folder, name, "\n".join(rows) + "\n")


# each case: (id, builder(folder) -> (cli args, file named in the error, fragment of <what>))
VEHICLE_CASES = {
    "malformed toml": (lambda d: _vehicle(d, text="schema_version = 1\nname = = 3\n"), None, "invalid TOML"),
    "empty toml": (lambda d: _vehicle(d, text=""), None, "empty file"),
    "comment-only toml": (lambda d: _vehicle(d, text="\n  \n# only a comment\n"), None, "missing key schema_version"),
    "binary junk": (lambda d: _vehicle(d, data=bytes(range(256)) * 4), None, "binary"),
    "not utf-8": (lambda d: _vehicle(d, data="name = 'caf\xe9'\n".encode("latin-1")), None, "UTF-8"),
    "missing key": (lambda d: _vehicle(d, {"wheel.radius_m": None}), None, "missing key wheel.radius_m"),
    "missing section": (lambda d: _vehicle(d, {"final_drive": None}), None, "final_drive"),
    "missing mass": (lambda d: _vehicle(d, {"chassis.mass_kg": None}), None, "chassis.mass_kg"),
    "missing model": (lambda d: _vehicle(d, {"motor.model": None}), None, "model"),
    "missing schema version": (lambda d: _vehicle(d, {"schema_version": None}), None, "schema_version"),
    "old schema version": (lambda d: _vehicle(d, {"schema_version": 0}), None, "older"),
    "unknown key": (lambda d: _vehicle(d, {"chassis.mass_kgg": 1.0}), None, "unknown key chassis.mass_kgg"),
    "unknown table": (lambda d: _vehicle(d, {"whel": {"radius_m": 0.3}}), None, "unknown key whel"),
    "unknown model": (lambda d: _vehicle(d, {"road_load.model": "magic"}), None, "road_load"),
    "wrong type string": (lambda d: _vehicle(d, {"chassis.mass_kg": "heavy"}), None, "chassis.mass_kg"),
    "wrong type list": (lambda d: _vehicle(d, {"final_drive.ratio": [8.0]}), None, "final_drive.ratio"),
    "wrong type table": (lambda d: _vehicle(d, {"wheel": 0.3}), None, "wheel"),
    "wrong type bool": (lambda d: _vehicle(d, {"chassis.mass_kg": True}), None, "chassis.mass_kg"),
    "fractional cell count": (lambda d: _vehicle(d, {"battery.cells_series": 2.5}), None, "battery.cells_series"),
    "zero mass": (lambda d: _vehicle(d, {"chassis.mass_kg": 0.0}), None, "chassis.mass_kg must be > 0"),
    "negative mass": (lambda d: _vehicle(d, {"chassis.mass_kg": -5.0}), None, "chassis.mass_kg must be > 0"),
    "zero area": (lambda d: _vehicle(d, {"road_load.frontal_area_m2": 0.0}), None, "frontal_area_m2 must be > 0"),
    "negative ratio": (lambda d: _vehicle(d, {"final_drive.ratio": -1.0}), None, "final_drive.ratio must be > 0"),
    "zero wheel radius": (lambda d: _vehicle(d, {"wheel.radius_m": 0.0}), None, "wheel.radius_m must be > 0"),
    "efficiency above one": (lambda d: _vehicle(d, {"final_drive.efficiency": 1.2}), None, "efficiency must be <= 1"),
    "efficiency zero": (lambda d: _vehicle(d, {"final_drive.efficiency": 0.0}), None, "efficiency must be > 0"),
    "missing map file": (lambda d: _vehicle(d, {"motor.efficiency_map": "nope.csv"}), None, "motor.efficiency_map"),
    "map with nan": (lambda d: _vehicle(d, {"motor.efficiency_map": _eff_map(d, "nan.csv", "nan")}),
                     "nan.csv", "value is nan"),
    "map efficiency above one": (lambda d: _vehicle(d, {"motor.efficiency_map": _eff_map(d, "big.csv", "1.3")}),
                                 "big.csv", "outside (0, 1]"),
    "map efficiency zero": (lambda d: _vehicle(d, {"motor.efficiency_map": _eff_map(d, "zero.csv", "0")}),
                            "zero.csv", "outside (0, 1]"),
    "map not a number": (lambda d: _vehicle(d, {"motor.efficiency_map": _eff_map(d, "abc.csv", "high")}),
                         "abc.csv", "is not a number"),
    "map incomplete grid": (lambda d: _vehicle(d, {"motor.efficiency_map": _map(
        d, "grid.csv", "speed_radps,torque_nm,efficiency\n0,0,0.9\n0,1,0.9\n1,0,0.9\n")}), "grid.csv", "incomplete grid"),
    "map non-monotonic axis": (lambda d: _vehicle(d, {"motor.envelope": _map(
        d, "env.csv", "speed_radps,max_torque_nm,min_torque_nm\n0,400,-400\n1200,400,-400\n600,400,-400\n")}),
        "env.csv", "strictly increasing"),
    "map axis with nan": (lambda d: _vehicle(d, {"motor.envelope": _map(
        d, "envnan.csv", "speed_radps,max_torque_nm,min_torque_nm\n0,400,-400\nnan,400,-400\n")}),
        "envnan.csv", "value is nan"),
    "map missing column": (lambda d: _vehicle(d, {"motor.envelope": _map(
        d, "envcol.csv", "speed_radps,max_torque_nm\n0,400\n1200,400\n")}), "envcol.csv", "missing column"),
    "map binary junk": (lambda d: _vehicle(d, {"motor.efficiency_map": _map(d, "junk.csv", "\x00\x01\x02")}),
                        "junk.csv", "binary"),
    "cell table non-monotonic soc": (lambda d: _vehicle(d, {"battery.cell": _map(
        d, "cellsoc.csv", CELL_HEADER + "25,0,3.7,0.002,0.002,50,1\n25,0.5,3.7,0.002,0.002,50,1\n"
                                        "25,0.5,3.8,0.002,0.002,50,1\n")}), "cellsoc.csv", "strictly increasing"),
    "cell table coulombic efficiency above one": (lambda d: _vehicle(d, {"battery.cell": _map(
        d, "cellce.csv", CELL_HEADER + "25,0,3.7,0.002,0.002,50,1.1\n25,1,3.7,0.002,0.002,50,1.1\n")}),
        "cellce.csv", "coulombic_efficiency"),
}

CYCLE_CASES = {
    "no speed column": ("time_s,velocity\n0,0\n1,1\n", "no speed column"),
    "two speed columns": ("time_s,speed_mps,speed_kmh\n0,0,0\n1,1,3.6\n", "two speed columns"),
    "no time column": ("t,speed_mps\n0,0\n1,1\n", "no time_s column"),
    "non-monotonic time": ("time_s,speed_mps\n0,0\n2,1\n1,2\n", "line 4, column time_s"),
    "repeated time": ("time_s,speed_mps\n0,0\n1,1\n1,2\n", "does not increase"),
    "nan speed": ("time_s,speed_mps\n0,0\n1,nan\n2,2\n", "line 3, column speed_mps: value is nan"),
    "infinite time": ("time_s,speed_mps\n0,0\ninf,1\n", "value is inf"),
    "negative speed": ("time_s,speed_mps\n0,0\n1,-1\n2,2\n", "negative speed"),
    "single row": ("time_s,speed_mps\n0,0\n", "at least two"),
    "header only": ("time_s,speed_mps\n", "at least two"),
    "empty file": ("", "empty file"),
    "binary junk": (bytes(range(256)), "binary"),
    "not a number": ("time_s,speed_mps\n0,0\n1,fast\n", "is not a number"),
    "ragged row": ("time_s,speed_mps\n0,0\n1\n", "values for 2 columns"),
    "two grade columns": ("time_s,speed_mps,grade,grade_pct\n0,0,0,0\n1,1,0,0\n", "two grade columns"),
    "fractional gear": ("time_s,speed_mps,gear\n0,0,0\n1,1,1.5\n", "not a gear number"),
}


def check_one_error_line(res, file_part: str | None, what_part: str):
    assert res.exit_code != 0
    assert res.exception is None or isinstance(res.exception, SystemExit), f"escaped: {res.exception!r}"
    assert "Traceback" not in res.stderr + res.stdout
    assert res.stdout == ""
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    m = LINE.match(lines[0])
    assert m, lines[0]
    if file_part is not None:
        assert file_part in m["file"], lines[0]
    assert what_part in lines[0]
    return m


@pytest.mark.parametrize("case", VEHICLE_CASES, ids=list(VEHICLE_CASES))
def test_bad_vehicle_input(tmp_path, case):
    build, file_part, what = VEHICLE_CASES[case]
    path = build(tmp_path)
    res = CliRunner().invoke(cli, ["run", str(path), "udds"])
    check_one_error_line(res, file_part or str(path), what)


@pytest.mark.parametrize("case", CYCLE_CASES, ids=list(CYCLE_CASES))
def test_bad_cycle_input(tmp_path, case):
    content, what = CYCLE_CASES[case]
    path = tmp_path / "trace.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    res = CliRunner().invoke(cli, ["run", "compact_bev", str(path)])
    check_one_error_line(res, str(path), what)


def test_a_gear_the_gearbox_lacks_names_the_cycle_file(tmp_path):
    # valid on its own, the gear column fails only against a vehicle: the error still names the cycle
    path = tmp_path / "gears.csv"
    path.write_text("time_s,speed_kmh,gear\n0,0,0\n1,5,1\n2,10,2\n3,15,7\n", encoding="utf-8")
    res = CliRunner().invoke(cli, ["run", "midsize_conventional", str(path)])
    m = check_one_error_line(res, str(path), "gear 7 at t = 3 s, but the gearbox has 5 gears")
    assert "0…5" in m["fix"]


@pytest.mark.parametrize("args, file_part, what", [
    (["run", "{d}/absent.toml", "udds"], "{d}/absent.toml", "no such file or bundled vehicle"),
    (["run", "compact_bev", "{d}/absent.csv"], "{d}/absent.csv", "no such file or bundled cycle"),
    (["run", "compact_bevv", "udds"], "compact_bevv", "did you mean 'compact_bev'?"),
    (["run", "compact_bev", "udds2"], "udds2", "did you mean 'udds'?"),
    (["run", "compact_bev", "us06+nope"], "nope", "no such file or bundled cycle"),
    (["run", "compact_bev", "us06+"], "us06+", "empty part"),
    (["show", "{d}/absent.toml"], "{d}/absent.toml", "no such file"),
    (["run", "compact_bev", "udds", "-o", "{d}/out.txt"], "{d}/out.txt", "unknown output format"),
    (["run", "compact_bev", "udds", "-o", "/dev/null/out.csv"], "out.csv", "cannot create the output folder"),
])
def test_missing_files_and_names(tmp_path, args, file_part, what):
    res = CliRunner().invoke(cli, [a.format(d=tmp_path) for a in args])
    check_one_error_line(res, file_part.format(d=tmp_path), what)


def test_a_real_process_prints_one_line_and_no_traceback(tmp_path):
    # the same through `python -m qsim`, so nothing depends on CliRunner's handling of exceptions
    trace = tmp_path / "trace.csv"
    trace.write_text("time_s,speed_mps\n0,0\n1,nan\n")
    root = Path(__file__).resolve().parent.parent.parent
    for args, file_part in ((["compact_bev", str(trace)], str(trace)),):
        out = subprocess.run([sys.executable, "-m", "qsim", "run", *args], cwd=root, capture_output=True,
                             text=True, timeout=60, check=False)
        assert out.returncode == 1 and out.stdout == ""
        assert "Traceback" not in out.stderr
        lines = out.stderr.splitlines()
        assert len(lines) == 1 and LINE.match(lines[0]) and file_part in lines[0], out.stderr
