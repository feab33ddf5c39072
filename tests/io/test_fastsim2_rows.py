"""``qsim import fastsim DB.csv --row NAME``: FASTSim 2 vehicle database rows (issue 21).

The database is a copy of FASTSim 2's (``tests/data/fastsim2/``, Apache-2.0). Every car and light
truck of a conventional or battery-electric powertrain imports and runs UDDS; the others are refused
with one ``Error:`` line; FASTSim 2's mass rule is checked against FASTSim 3.1.0's own conversion of
the Fusion row (its YAML's mass)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from click.testing import CliRunner

import qsim
from cli_helpers import error_line
from qsim.cli.app import cli
from qsim.io import fastsim2

DATA = Path(__file__).resolve().parents[1] / "data"
DB = DATA / "fastsim2" / "fastsim_2_vehicle_db.csv"
ROWS = list(csv.DictReader(DB.open(encoding="utf-8")))


def _supported(row) -> bool:
    return (row["veh_pt_type"] in ("Conv", "BEV") and float(row["num_wheels"]) == 4
            and fastsim2.mass_kg(row, str(DB)) <= 4536.0)


SUPPORTED = [r["Scenario name"] for r in ROWS if _supported(r)]
REFUSED = [r["Scenario name"] for r in ROWS if not _supported(r)]


def _import(tmp_path, name):
    out = tmp_path / "v.toml"
    return CliRunner().invoke(cli, ["import", "fastsim", str(DB), "--row", name, "-o", str(out)]), out


def test_the_database_holds_what_the_issue_says():
    assert len(ROWS) == 70
    assert len(SUPPORTED) >= 50  # (53: every car and light truck that is conventional or battery-electric)


@pytest.mark.parametrize("name", SUPPORTED)
def test_every_supported_row_imports_and_runs_udds(tmp_path, name):
    r, out = _import(tmp_path, name)
    assert r.exit_code == 0, r.output
    res = qsim.simulate(out, "udds")
    s = res.summary()
    assert abs(s["balance_residual_j"]) < 1e-9 * s["throughput_j"]
    assert (s["fuel_j"] > 0.0) or (s["battery_j"] > 0.0)


@pytest.mark.parametrize("name", REFUSED)
def test_other_rows_are_refused_with_one_error_line(tmp_path, name):
    r, out = _import(tmp_path, name)
    line = error_line(r)
    assert name in line or "HEV" in line or "hybrid" in line or "fuel-cell" in line
    assert not out.exists()


def test_a_hybrid_row_names_the_powertrain_it_needs(tmp_path):
    r, _ = _import(tmp_path, "2016 FORD C-MAX HEV")
    assert "parallel hybrid" in error_line(r)


def test_a_truck_and_a_motorcycle_are_refused(tmp_path):
    assert "heavy truck" in error_line(_import(tmp_path, "Class 4 Truck (Isuzu NPR HD)")[0])
    assert "motorcycle" in error_line(_import(tmp_path, "Bajaj Boxer 150")[0])


def test_an_unknown_row_suggests_the_nearest_name(tmp_path):
    line = error_line(_import(tmp_path, "2012 Ford Fusoin")[0])
    assert "no vehicle '2012 Ford Fusoin'" in line and "did you mean '2012 Ford Fusion'?" in line


def test_a_file_that_is_not_the_database_is_one_error_line(tmp_path):
    bad = tmp_path / "db.csv"
    bad.write_text("time_s,speed_mps\n0,0\n", encoding="utf-8")
    r = CliRunner().invoke(cli, ["import", "fastsim", str(bad), "--row", "x", "-o", str(tmp_path / "v.toml")])
    assert "not a FASTSim 2 vehicle database" in error_line(r)


def test_the_mass_rule_gives_fastsim3s_fusion(tmp_path):
    """FASTSim 3.1.0 converted its Fusion from this row: mass_kilograms 1644.2724500334996."""
    row = next(r for r in ROWS if r["Scenario name"] == "2012 Ford Fusion")
    assert fastsim2.mass_kg(row, str(DB)) == pytest.approx(1644.2724500334996, rel=1e-12)


def test_the_fusion_row_runs_like_the_fastsim3_file(tmp_path):
    """The row and FASTSim 3's file of the Fusion give the same UDDS fuel (the same curve, mass, losses)."""
    r, out = _import(tmp_path, "2012 Ford Fusion")
    assert r.exit_code == 0, r.output
    r3 = CliRunner().invoke(cli, ["import", "fastsim", str(DATA / "fastsim3" / "2012_Ford_Fusion.yaml"),
                                  "-o", str(tmp_path / "f3.toml")])
    assert r3.exit_code == 0, r3.output
    a = qsim.simulate(out, "udds").summary()["fuel_j"]
    b = qsim.simulate(tmp_path / "f3.toml", "udds").summary()["fuel_j"]
    assert a == pytest.approx(b, rel=1e-12)


def test_row_comments_name_the_database_columns(tmp_path):
    _, out = _import(tmp_path, "2017 CHEVROLET Bolt")
    text = out.read_text(encoding="utf-8")
    assert "fastsim_2_vehicle_db.csv" in text and "drag_coef" in text and "mc_max_kw x 1000" in text
