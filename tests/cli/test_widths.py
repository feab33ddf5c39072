"""Every command's table output is readable at 80 and 120 columns without a terminal (CI logs, pipes).

Each command runs through click's CliRunner (no TTY; rich takes its width from ``COLUMNS``) at widths
80 and 120 and once at 400 (where nothing needs to wrap). At 80 and 120 no line may be longer than
the width, and every number printed at 400 columns must appear whole at the narrow width too: a
number broken across lines (``1.69`` / ``6``) or cut by an ellipsis would be missing from its set.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from qsim.cli.app import cli

ROOT = Path(__file__).resolve().parents[2]
NUMBER = re.compile(r"[-+]?\d+(?:[.,]\d+)*(?:e[-+]?\d+)?")


def _run(args: list[str], width: int):
    return CliRunner().invoke(cli, args, env={"COLUMNS": str(width), "TERM": "dumb"}, catch_exceptions=False)


def _check(args: list[str], ok=(0,)) -> None:
    wide = _run(args, 400)
    assert wide.exit_code in ok, wide.output
    numbers = set(NUMBER.findall(wide.stdout))
    for width in (80, 120):
        res = _run(args, width)
        assert res.exit_code in ok, res.output
        long = [ln for ln in res.stdout.splitlines() if len(ln) > width]
        assert not long, f"{args} at {width} columns:\n" + "\n".join(long)
        missing = numbers - set(NUMBER.findall(res.stdout))
        assert not missing, f"{args} at {width} columns breaks or cuts {sorted(missing)[:10]}:\n{res.stdout}"


@pytest.mark.parametrize("args", [
    ["run", "compact_bev", "udds"],
    ["run", "midsize_conventional", "wltc_class3b", "--phases"],
    ["run", "series_hev", "udds"],
    ["show", "compact_bev"],
    ["cycles"],
    ["vehicles"],
    ["compare", "compact_bev:udds", "bolt_ev_coastdown:udds", "lev_trike:udds"],
    ["label", "compact_bev"],
    ["perf", "compact_bev"],
    ["powernet", "midsize_conventional_powernet", "udds"],
    ["estimate", "compact_bev", "tsdc_trip_42648"],
    ["range", "lev_trike", "--max-laps", "3"],
    ["keys"],
    ["keys", "battery"],
    ["circuit", "lev_trike", "hilly_circuit", "-s", "speed=5", "-s", "torque=12"],
    ["coastdown", "135.715", "0.151246", "0.478778", "--mass-kg", "1757.67", "--frontal-area-m2", "2.39"],
], ids=lambda a: " ".join(a))
def test_command_output_fits(args):
    _check(args, ok=(0, 3))


def test_sweep_summary_and_table_fit(tmp_path):
    out = tmp_path / "r.parquet"
    res = CliRunner().invoke(cli, ["sweep", "compact_bev", "udds", "--set", "chassis.mass_kg=1300,1500",
                                   "--set", "motor.peak_power_w=60000,90000", "-o", str(out), "--workers", "1",
                                   "--quiet"])
    assert res.exit_code == 0, res.output
    _check(["sweep", "--summary", str(out)])
    _check(["table", str(out), "--objective", "loss_motor_j"])


def test_check_failure_table_fits(tmp_path):
    base = tmp_path / "b.json"
    res = CliRunner().invoke(cli, ["baseline", "compact_bev", "midsize_conventional", "--cycles", "udds",
                                   "-o", str(base)])
    assert res.exit_code == 0, res.output
    doc = json.loads(base.read_text())
    for e in doc["entries"]:  # as if every line had moved by 1.234 %
        e["totals"] = {k: v * 1.01234 + 1.0 for k, v in e["totals"].items()}
    base.write_text(json.dumps(doc))
    _check(["check", str(base)], ok=(4,))


def test_trip_import_summary_fits(tmp_path):
    rows = "".join(f"{t},{min(t, 60) * 0.3:.3f},1.5,x\n" for t in range(400))
    src = tmp_path / "log.csv"
    src.write_text("time_s,speed_mps,grade_pct,driver_name_of_the_test_vehicle_logged\n" + rows)
    _check(["trip", "import", str(src), "-o", str(tmp_path / "out.csv")])
