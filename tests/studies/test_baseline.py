"""`qsim baseline` / `qsim check`: CI regression on cycle energy totals."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from click.testing import CliRunner

from qsim.cli.app import QsimGroup
from qsim.cli.sweep import baseline as baseline_cmd
from qsim.cli.sweep import check as check_cmd
from qsim.io.resources import bundled_names
from qsim.studies import baseline as bl

BUNDLED = Path(__file__).parent.parent / "baseline" / "bundled.json"


@pytest.fixture
def cli():
    g = QsimGroup("qsim")
    g.add_command(baseline_cmd)
    g.add_command(check_cmd)
    return g


def run(cli, *args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture
def recorded(cli, tmp_path):
    out = tmp_path / "baseline.json"
    res = run(cli, "baseline", "compact_bev", "midsize_conventional", "--cycles", "udds,hwfet", "-o", out)
    assert res.exit_code == 0, res.output
    assert "recorded 4 runs" in res.stdout
    return out


def test_bundled_vehicles_match_their_baseline():
    """Guards the physics and the bundled data: every bundled vehicle's energy totals and loss lines
    on UDDS, HWFET, US06 and WLTC 3b must stay as recorded in tests/baseline/bundled.json. If a
    change is intended (a model fix, new data), regenerate it with `python scripts/regen_baseline.py`
    and commit the diff with the change that caused it. rtol 1e-6: the runs are deterministic on one
    machine (they reproduce to round-off), but reductions and the hybrid strategies' discrete choices
    (ECMS's equivalence-factor search, DP) may differ in the last bits between CPUs and numpy builds;
    any change to a model or to the data moves the totals by far more than 1e-6."""
    report = bl.check(BUNDLED, rtol=1e-6, atol=1e-3)
    problems = [bl.describe(m) for e in report.entries for m in e.moved] + [
        f"{e.vehicle} × {e.cycle}: {e.error}" for e in report.entries if e.status == "error"]
    assert report.passed, "moved since tests/baseline/bundled.json (run scripts/regen_baseline.py if " \
                          "intended):\n" + "\n".join(problems)


def test_every_bundled_vehicle_is_in_the_baseline():
    covered = {e["vehicle"] for e in bl.load(BUNDLED)["entries"]}
    missing = set(bundled_names("vehicles")) - covered
    assert not missing, f"run scripts/regen_baseline.py to add {sorted(missing)}"


def test_check_passes_on_an_unchanged_model(cli, recorded):
    res = run(cli, "check", recorded)
    assert res.exit_code == 0, res.output
    assert "4 of 4 runs within tolerance" in res.stdout
    doc = json.loads(recorded.read_text())
    assert doc["qsim_kind"] == "baseline" and doc["qsim_version"]
    e = doc["entries"][0]
    assert len(e["vehicle_sha256"]) == 64 and len(e["cycle_sha256"]) == 64
    assert {"battery_j", "losses_j.motor", "sources_j.battery_stored"} <= e["totals"].keys()


def _tamper(path: Path, line: str, factor: float, entry: int = 0) -> None:
    doc = json.loads(path.read_text())
    doc["entries"][entry]["totals"][line] *= factor
    path.write_text(json.dumps(doc))


def test_check_reports_what_moved_per_line(cli, recorded, tmp_path):
    _tamper(recorded, "losses_j.motor", 1.01)  # as if the motor loss had moved by 1 %
    res = run(cli, "check", recorded)
    assert res.exit_code == bl.EXIT_MOVED
    assert "losses_j.motor" in res.stdout and "3 of 4 runs within tolerance" in res.stdout
    assert "battery_j" not in res.stdout  # only the moved line is listed
    assert run(cli, "check", recorded, "--rtol", "0.02").exit_code == 0  # within a looser tolerance
    junit = tmp_path / "check.xml"
    res = run(cli, "check", recorded, "--format", "json", "--junit", junit)
    rep = json.loads(res.stdout)
    assert rep["passed"] is False and rep["n_moved"] == 1
    moved = next(e for e in rep["entries"] if e["status"] == "moved")["moved"]
    assert [m["line"] for m in moved] == ["losses_j.motor"]
    assert moved[0]["rel_diff"] == pytest.approx(-1 / 1.01 * 0.01, rel=1e-6)
    root = ET.parse(junit).getroot()
    assert root.tag == "testsuites" and root.get("tests") == "4" and root.get("failures") == "1"
    failures = root.findall(".//testcase/failure")
    assert len(failures) == 1 and "losses_j.motor" in failures[0].text


def test_absolute_tolerance_and_missing_lines(recorded):
    doc = json.loads(recorded.read_text())
    doc["entries"][0]["totals"]["losses_j.grade"] = 0.5  # 0 J now: moved by 0.5 J
    doc["entries"][0]["totals"]["losses_j.retired_line"] = 1.0
    recorded.write_text(json.dumps(doc))
    rep = bl.check(recorded, rtol=1e-3, atol=1e-6)
    lines = {m.line for m in rep.entries[0].moved}
    assert lines == {"losses_j.grade", "losses_j.retired_line"}
    doc["entries"][0]["totals"].pop("losses_j.retired_line")
    recorded.write_text(json.dumps(doc))
    assert bl.check(recorded, rtol=1e-3, atol=1.0).passed


@pytest.mark.parametrize("content, message", [
    ("not json at all", "not a qsim baseline (not JSON)"),
    ('{"qsim_kind": "sweep"}', "not a qsim baseline"),
    ('{"qsim_kind": "baseline", "format_version": 1, "entries": [{"vehicle": "compact_bev"}]}', "malformed"),
])
def test_a_file_that_is_not_a_baseline(cli, tmp_path, content, message):
    f = tmp_path / "b.json"
    f.write_text(content)
    junit = tmp_path / "j.xml"
    res = run(cli, "check", f, "--junit", junit)
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 1 and len(lines) == 1 and lines[0].startswith("Error: ") and message in lines[0]
    assert not junit.exists()


def test_baseline_of_an_unknown_vehicle_writes_nothing(cli, tmp_path):
    out = tmp_path / "b.json"
    res = run(cli, "baseline", "compact_bevv", "-o", out)
    assert res.exit_code == 1 and "did you mean 'compact_bev'" in res.stderr
    assert not out.exists()


def test_paths_are_stored_relative_to_the_baseline(tmp_path, cli):
    import shutil

    from qsim.io.resources import data_dir

    (tmp_path / "ci").mkdir()
    car = tmp_path / "car.toml"
    shutil.copy(data_dir("vehicles") / "compact_bev.toml", car)
    out = tmp_path / "ci" / "b.json"
    res = run(cli, "baseline", car, "--cycles", "udds", "-o", out)
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["entries"][0]["vehicle"] == "../car.toml"
    assert bl.check(out).passed
    car.write_text(car.read_text().replace("mass_kg = 1493.0", "mass_kg = 1593.0"))
    rep = bl.check(out)
    assert not rep.passed and "vehicle file changed since the baseline" in rep.entries[0].notes
