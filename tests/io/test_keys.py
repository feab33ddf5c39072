"""docs/vehicle-keys.md is generated from the schema, is current, and every key has a description."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner

from qsim.cli.app import cli
from qsim.io import keys as reference
from qsim.io.schema import VehicleSpec

ROOT = Path(__file__).resolve().parents[2]


def test_every_key_has_a_description():
    missing = [f"{k.key} {k.variant}".strip() for k in reference.all_keys() if not k.description.strip()]
    assert not missing, f"keys without a description in qsim/io/schema*.py: {missing}"


def test_doc_is_current():
    doc = (ROOT / "docs" / "vehicle-keys.md").read_text(encoding="utf-8")
    assert doc == reference.markdown() + "\n", "docs/vehicle-keys.md is stale: run python scripts/gen_vehicle_keys.py"


def test_every_schema_leaf_is_listed_with_unit_default_and_range():
    keys = {k.key: k for k in reference.all_keys()}
    # a few keys checked by hand against qsim/io/schema.py
    assert keys["chassis.mass_kg"].unit == "kg" and keys["chassis.mass_kg"].range == "> 0, ≤ 100000"  # (issue 20: at most 100 t)
    assert keys["battery.soc_init"].default == "0.9" and keys["battery.soc_init"].range == "≥ 0, ≤ 1"
    assert keys["wheel.radius_m"].default == "required"
    assert keys["road_load.c_ns2pm2"].unit == "N/(m/s)²" and keys["road_load.c_ns2pm2"].variant == 'model = "coastdown"'
    assert keys["auxiliaries.hvac.ua_w_per_k"].unit == "W/K"
    # every top-level field of the schema appears (as a key or as a section)
    for name in VehicleSpec.model_fields:
        assert any(k == name or k.startswith(name + ".") for k in keys), name


def test_keys_command_section_json_and_unknown_section():
    res = CliRunner().invoke(cli, ["keys", "battery", "--format", "json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert rows and all(r["key"].startswith("battery.") for r in rows)
    res = CliRunner().invoke(cli, ["keys", "wheel"])
    assert "wheel.radius_m" in res.stdout and "dynamic rolling radius" in res.stdout and "chassis" not in res.stdout
    res = CliRunner().invoke(cli, ["keys", "batery"])
    assert res.exit_code == 1 and res.stderr.strip().splitlines() == [
        "Error: no section or key 'batery' in the vehicle file (did you mean 'battery'?)"]
