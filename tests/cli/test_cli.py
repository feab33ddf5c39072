"""qsim.cli.app through click's CliRunner: run (table, json, output, options), cycles, vehicles, schema,
show, exact error lines and trace-miss exit codes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

import qsim
from builders import bev_file
from qsim.cli.app import cli
from qsim.core.audit import SINKS
from qsim.io.resources import bundled_names

RUN_FIELDS = {"vehicle", "cycle", "duration_s", "distance_m", "fuel_j", "fuel_l_per_100km", "battery_j",
              "battery_terminal_j", "electric_wh_per_km", "soc_start", "soc_end", "losses_j",
              "balance_residual_j", "trace_miss_s"}


def invoke(*args):
    res = CliRunner().invoke(cli, list(args))
    # a library exception escaping the CLI would show up here instead of an exit code
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    return res


def run_json(*args) -> dict:
    res = invoke("run", *args, "--format", "json")
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


# ------------------------------------------------------------------------------------ run


def test_run_table():
    res = invoke("run", "compact_bev", "udds")
    assert res.exit_code == 0 and res.stderr == ""
    assert "compact_bev" in res.stdout and "udds" in res.stdout
    assert "Where the energy goes" in res.stdout and "aerodynamic drag" in res.stdout


def test_run_json_bev(monkeypatch):
    s = run_json("compact_bev", "udds")
    assert RUN_FIELDS <= set(s)
    udds = qsim.load_cycle("udds")
    assert (s["vehicle"], s["cycle"]) == ("compact_bev", "udds")
    assert s["duration_s"] == 1369.0 and s["distance_m"] == pytest.approx(udds.distance_m, rel=1e-12)
    assert s["fuel_j"] == 0.0 and s["fuel_l_per_100km"] == 0.0  # an electric car burns no fuel
    # the electrochemical energy ∫OCV·I includes the internal loss the terminals never see
    assert s["battery_j"] > s["battery_terminal_j"] > 0
    assert s["battery_j"] - s["battery_terminal_j"] == pytest.approx(
        s["losses_j"]["battery_internal"] + s["losses_j"].get("battery_polarisation", 0.0), rel=1e-9)
    assert s["electric_wh_per_km"] == pytest.approx(s["battery_j"] / 3600 / (s["distance_m"] / 1000), rel=1e-12)
    assert s["soc_end"] < s["soc_start"] == qsim.load_vehicle("compact_bev").spec.battery.soc_init
    assert set(s["losses_j"]) <= set(SINKS)
    assert abs(s["balance_residual_j"]) < 1e-9 * s["battery_j"]
    assert s["trace_miss_s"] == 0.0
    # the JSON is Result.summary() of the Python API — with the same battery solver: `qsim run` uses
    # the array solver, the API the compiled one when numba is installed (they agree within their
    # 1e-10 tolerance, tests/battery/test_battery_rint.py)
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    api = qsim.simulate(qsim.load_vehicle("compact_bev"), qsim.load_cycle("udds")).summary()
    assert s["battery_j"] == pytest.approx(api["battery_j"], rel=1e-12)
    assert s["losses_j"] == pytest.approx(api["losses_j"], rel=1e-12)


def test_run_json_conventional_and_options():
    s = run_json("midsize_conventional", "hwfet")
    assert s["battery_j"] == 0.0 and s["soc_start"] is None
    assert s["fuel_j"] > 0
    km = s["distance_m"] / 1000
    # litres from grams at the gasoline density 0.749 kg/L
    assert s["fuel_l_per_100km"] == pytest.approx(s["fuel_g"] / 749.0 / km * 100, rel=1e-12)
    assert s["fuel_j"] == pytest.approx(s["fuel_g"] * 42.6e3, rel=1e-12)  # LHV 42.6 MJ/kg
    s = run_json("compact_bev", "us06+hwfet", "--soc-init", "0.5")
    assert s["soc_start"] == 0.5 and s["cycle"] == "us06+hwfet"


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_run_writes_the_time_series(tmp_path, suffix):
    out = tmp_path / f"ts{suffix}"
    res = invoke("run", "compact_bev", "nycc", "-o", str(out))
    assert res.exit_code == 0 and out.is_file()
    n = qsim.load_cycle("nycc").time_s.size - 1  # one row per interval
    if suffix == ".csv":  # plain: pandas reads it without options; the provenance is in the sidecar
        import pandas as pd

        df = pd.read_csv(out)
        assert len(df) == n and df.columns[0] == "time_s" and df["time_s"].dtype.kind == "f"
        assert df["time_s"].iloc[-1] == pytest.approx(qsim.load_cycle("nycc").time_s[-1])
        side = json.loads((tmp_path / "ts.csv.json").read_text())
        assert side["qsim_version"] == qsim.__version__ and side["vehicle"] == "compact_bev"
        assert len(side["vehicle_sha256"]) == 64 and side["units"]["time_s"] == "s"
        assert side["summary"]["distance_m"] == pytest.approx(qsim.load_cycle("nycc").distance_m)
        assert "(provenance and units: ts.csv.json)" in res.stdout
    else:
        pq = pytest.importorskip("pyarrow.parquet")
        table = pq.read_table(out)
        assert table.num_rows == n
        meta = {k.decode(): v.decode() for k, v in table.schema.metadata.items()}
        assert meta["qsim_version"] == qsim.__version__ and meta["vehicle"] == "compact_bev"
        assert not list(tmp_path.glob("*.tmp*"))  # atomic: no temporary file left
    # the usual file mode (0666 less the umask), not the 0600 of the temporary file it was renamed from
    mask = os.umask(0)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask


def test_trace_miss_warns_and_strict_fails(tmp_path):
    weak = bev_file(tmp_path, {"motor": {"model": "loss_model", "k_copper_w_per_nm2": 0.01, "max_torque_nm": 150.0,
                                         "max_power_w": 25000.0, "max_speed_radps": 1200.0}})
    res = invoke("run", str(weak), "us06")
    assert res.exit_code == 0  # a trace miss is a warning
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Warning: test_bev misses the us06 trace for ")
    assert lines[0].endswith("(limited by motor_power)")
    assert invoke("run", str(weak), "us06", "--strict").exit_code == 3
    s = run_json(str(weak), "us06", "--trace-miss", "follow")
    assert s["distance_lost_m"] > 0


# ------------------------------------------------------------------------------------ listings


def test_cycles_json():
    res = invoke("cycles", "--format", "json")
    assert res.exit_code == 0
    rows = json.loads(res.stdout)
    assert [r["name"] for r in rows] == bundled_names("cycles")
    for r in rows:
        assert {"name", "duration_s", "distance_m"} <= set(r)
        c = qsim.load_cycle(r["name"])
        assert r["duration_s"] == c.duration_s and r["distance_m"] == pytest.approx(c.distance_m)
    hwfet = next(r for r in rows if r["name"] == "hwfet")
    # EPA HWFET: 765 s, 10.26 miles (16.5 km), one stop at the end
    assert hwfet["duration_s"] == 765.0
    assert hwfet["distance_m"] == pytest.approx(10.26 * 1609.344, rel=3e-3)
    assert invoke("cycles").exit_code == 0 and "wltc_class3b" in invoke("cycles").stdout


def test_vehicles_json():
    res = invoke("vehicles", "--format", "json")
    assert res.exit_code == 0
    rows = json.loads(res.stdout)
    assert [r["name"] for r in rows] == bundled_names("vehicles")
    for r in rows:
        assert {"name", "powertrain", "path"} <= set(r)
        path = Path(r["path"])
        assert path.is_file() and path.suffix == ".toml"
        assert tomllib.loads(path.read_text())["powertrain"] == r["powertrain"]


def test_schema_is_a_valid_json_schema_that_accepts_the_bundled_vehicles():
    jsonschema = pytest.importorskip("jsonschema")
    res = invoke("schema")
    assert res.exit_code == 0
    schema = json.loads(res.stdout)
    validator_cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    validator_cls.check_schema(schema)
    validator = validator_cls(schema)
    for name in bundled_names("vehicles"):
        raw = tomllib.loads((qsim.io.resources.data_dir("vehicles") / f"{name}.toml").read_text())
        errors = list(validator.iter_errors(raw))
        assert not errors, f"{name}: {errors[0].message}"
    # and it rejects what the loader rejects: an unknown key, a negative mass
    raw = tomllib.loads((qsim.io.resources.data_dir("vehicles") / "compact_bev.toml").read_text())
    raw["chassis"]["mass_kgg"] = 1.0
    assert not validator.is_valid(raw)
    raw["chassis"].pop("mass_kgg")
    raw["chassis"]["mass_kg"] = -1.0
    assert not validator.is_valid(raw)


def test_show():
    res = invoke("show", "compact_bev")
    assert res.exit_code == 0 and "test_mass_kg" in res.stdout
    doc = json.loads(invoke("show", "compact_bev", "--format", "json").stdout)
    assert doc["name"] == "compact_bev" and doc["powertrain"] == "bev"
    ch = qsim.load_vehicle("compact_bev").spec.chassis
    assert doc["derived"]["test_mass_kg"] == pytest.approx(ch.mass_kg + ch.driver_mass_kg + ch.cargo_mass_kg)
    assert doc["spec"]["motor"]["efficiency_map"] == "MC_AC75_eff"


# ------------------------------------------------------------------------------------ errors


def test_exact_error_lines(tmp_path):
    names = ", ".join(bundled_names("vehicles"))
    res = invoke("run", "compact_bevv", "udds")
    assert res.exit_code == 1 and res.stdout == ""
    assert res.stderr == (f"Error: compact_bevv: no such file or bundled vehicle 'compact_bevv' "
                          f"(did you mean 'compact_bev'? give a path to a file or one of the bundled vehicles: {names})\n")
    bad = tmp_path / "trace.csv"
    bad.write_text("time_s,velocity\n0,0\n1,1\n")
    res = invoke("run", "compact_bev", str(bad))
    assert res.stderr == f"Error: {bad}: no speed column (give exactly one of speed_mps, speed_kmh (or speed_kph), speed_mph)\n"
    res = invoke("run", "compact_bev", "udds", "--soc-init", "1.5")
    assert res.exit_code == 1
    assert res.stderr == "Error: soc_init must be in [0, 1] (got 1.5) (give SOC as a fraction)\n"


def test_python_dash_m_is_the_same_cli():
    root = Path(__file__).resolve().parent.parent.parent
    out = subprocess.run([sys.executable, "-m", "qsim", "cycles", "--format", "json"], cwd=root,
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    assert [r["name"] for r in json.loads(out.stdout)] == bundled_names("cycles")
