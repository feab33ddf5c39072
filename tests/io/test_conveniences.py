"""Tyre code → wheel radius, width × height → frontal area, coast-down A/B/C → Cd, Crr (hand-computed)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

import qsim
from builders import bev_file
from qsim.cli.app import cli
from qsim.io.conveniences import coastdown_to_physical, frontal_area_m2, tyre_radius_m


def test_tyre_code_by_hand():
    # 215/50R17: rim 17 in = 431.8 mm, sidewall 215 × 0.50 = 107.5 mm: free radius 323.4 mm
    assert tyre_radius_m("215/50R17", factor=1.0) == pytest.approx(0.3234, abs=1e-12)
    assert tyre_radius_m("215/50R17") == pytest.approx(0.97 * 0.3234, abs=1e-12)
    assert tyre_radius_m("P205/55 R16", factor=1.0) == pytest.approx((8 * 25.4 + 112.75) / 1000, abs=1e-12)
    for bad in ("215/50", "R17", "15/50R17", "215/50R99"):
        with pytest.raises(ValueError):
            tyre_radius_m(bad)


def test_vehicle_file_with_tire_and_size_runs_as_with_radius_and_area(tmp_path):
    base = qsim.load_vehicle(bev_file(tmp_path, {"wheel.radius_m": 0.97 * 0.3234,
                                                 "road_load.frontal_area_m2": 0.81 * 1.77 * 1.55}, name="a.toml"))
    conv = qsim.load_vehicle(bev_file(tmp_path, {"wheel.radius_m": None, "wheel.tire": "215/50R17",
                                                 "road_load.frontal_area_m2": None, "road_load.width_m": 1.77,
                                                 "road_load.height_m": 1.55}, name="b.toml"))
    assert conv.spec.wheel.radius_m == pytest.approx(base.spec.wheel.radius_m, rel=1e-15)
    assert conv.spec.road_load.frontal_area_m2 == pytest.approx(frontal_area_m2(1.77, 1.55), rel=1e-15)
    a, b = qsim.simulate(base, "udds").summary(), qsim.simulate(conv, "udds").summary()
    assert b["battery_j"] == pytest.approx(a["battery_j"], rel=1e-12)


@pytest.mark.parametrize("changes, message", [
    ({"wheel.tire": "215/50R17"}, "give radius_m or tire, not both"),
    ({"wheel.radius_m": None, "wheel.tire": "215-50-17"}, "is not a tyre code"),
    ({"road_load.width_m": 1.8, "road_load.height_m": 1.5}, "give frontal_area_m2 or width_m and height_m"),
    ({"road_load.frontal_area_m2": None, "road_load.width_m": 1.8}, "width_m and height_m must both be given"),
])
def test_bad_conveniences_are_one_error_line(tmp_path, changes, message):
    path = bev_file(tmp_path, changes)
    res = CliRunner().invoke(cli, ["run", str(path), "udds"])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"Error: {path}: ") and message in lines[0], lines


def test_coastdown_to_cd_crr_by_hand():
    fit = coastdown_to_physical(150.0, 2.0, 0.4, 1500.0, 2.2)
    assert fit.rolling_coefficient == pytest.approx(150.0 / (1500 * 9.80665), rel=1e-15)
    assert fit.rolling_coefficient_spm == pytest.approx(2.0 / (1500 * 9.80665), rel=1e-15)
    assert fit.drag_coefficient == pytest.approx(2 * 0.4 / (1.2 * 2.2), rel=1e-15)
    assert fit.warnings == ()
    # the bundled Bolt EV (EPA 2022): with a 2.39 m² frontal area, Cd ≈ 0.334 and Crr ≈ 0.0079,
    # in the range of a compact EV's published figures (Cd 0.31–0.33 quoted)
    bolt = coastdown_to_physical(135.715, 0.151246, 0.478778, 1757.67, 2.39)
    assert bolt.drag_coefficient == pytest.approx(0.3339, abs=1e-4) and bolt.warnings == ()
    assert bolt.rolling_coefficient == pytest.approx(0.00787, abs=1e-5)


def test_implausible_fits_warn():
    fit = coastdown_to_physical(20.0, -3.0, 2.0, 1500.0, 2.2)
    text = " | ".join(fit.warnings)
    assert "Cd = 1.515 lies outside" in text and "Crr = 0.0014 lies outside" in text and "B = -3 N/(m/s) < 0" in text
    res = CliRunner().invoke(cli, ["coastdown", "--mass-kg", "1500", "--frontal-area-m2", "2.2", "--format", "json",
                                   "--", "20", "-3", "2"])  # (-- before a negative B)
    assert res.exit_code == 0
    assert json.loads(res.stdout)["drag_coefficient"] == pytest.approx(2 * 2 / (1.2 * 2.2))
    assert res.stderr.count("Warning: ") == 3
    res = CliRunner().invoke(cli, ["coastdown", "150", "2", "0.4", "--mass-kg", "0", "--frontal-area-m2", "2.2"])
    assert res.exit_code == 1 and res.stderr.startswith("Error: ")


def test_readme_quotes_the_constants():
    from pathlib import Path

    from qsim.io import conveniences as c

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    assert c.FRONTAL_FILL_FACTOR == 0.81 and "frontal_fill_factor, default 0.81" in readme
    assert c.ROLLING_RADIUS_FACTOR == 0.97 and "0.97 × the unloaded radius" in readme
    assert c.CD_RANGE == (0.15, 0.8) and c.CRR_RANGE == (0.004, 0.025)
    assert "(Cd 0.15–0.8, Crr 0.004–0.025, B < 0)" in readme
