"""The smaller items of issue 24: what a run's table says about a speed-limited trace miss and the two
battery figures, where friction brakes are grouped, --no-breakdown with --phases, qsim check on a file
that is not text, and the progress of qsim circuit."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import cli
from qsim.core.audit import GROUPS
from qsim.reports.figures import key_figures


def test_speed_limited_miss_names_its_first_time_not_t_1():
    # the motor capped at 500 rad/s (≈ 72 km/h with this car's ratio and radius): UDDS's fast
    # stretch (~ 200–300 s) is missed by speed; no power shortfall ranks those intervals
    veh = qsim.load_vehicle("compact_bev", overrides={"motor.max_speed_radps": 500.0})
    r = qsim.simulate(veh, "udds")
    s = r.summary()
    iv, lim = r.flows.intervals, r.flows.limits
    missed_t = iv.time_s[lim.missed]
    omega = iv.speed_mps / veh.spec.wheel.radius_m * veh.spec.final_drive.ratio
    assert lim.missed.sum() > 50 and not (lim.missed & ~(omega > 500.0)).any()  # by hand: the speed limit only
    assert s["trace_miss_limit"] == "motor_speed" and s["trace_miss_worst_shortfall_w"] == 0.0
    assert s["trace_miss_worst_time_s"] == missed_t[0] and 150 < missed_t[0] < 300
    text = dict(key_figures(s))["trace miss"]
    assert text == f"{s['trace_miss_s']:.0f} s, limited by motor_speed, first at t = {missed_t[0]:.0f} s"
    assert "shortfall" not in text


def test_the_two_battery_figures_are_told_apart():
    s = qsim.simulate("compact_bev", "udds").summary()
    rows = dict(key_figures(s))
    stored, coulombic = s["sources_j"]["battery_stored"], s["losses_j"]["battery_coulombic"]
    # the stored-energy change is the electrochemical energy plus the Coulombic loss (energy balance)
    assert stored == pytest.approx(s["battery_j"] + coulombic, rel=1e-12)
    assert rows["battery stored energy"] == f"{stored / 3.6e6:.3f} kWh  (+{coulombic / 3.6e6:.3f} kWh Coulombic loss)"


def test_friction_brakes_are_not_road_load():
    assert "friction_brakes" not in GROUPS["road"] and GROUPS["brakes"] == ("friction_brakes",)
    out = CliRunner().invoke(cli, ["run", "compact_bev", "udds"], env={"COLUMNS": "120"}).stdout
    lines = out.splitlines()
    i = next(k for k, ln in enumerate(lines) if "│ brakes" in ln)
    assert "friction brakes" in lines[i + 1]


def test_no_breakdown_drops_the_per_phase_breakdown_too():
    res = CliRunner().invoke(cli, ["run", "compact_bev", "udds", "--phases", "--no-breakdown"],
                             env={"COLUMNS": "120"})
    assert res.exit_code == 0
    assert "Per phase" in res.stdout and "Where the energy goes" not in res.stdout
    res = CliRunner().invoke(cli, ["run", "compact_bev", "udds", "--phases"], env={"COLUMNS": "120"})
    assert res.stdout.count("Where the energy goes") == 2


def test_check_on_a_binary_file_says_what_it_is(tmp_path):
    path = tmp_path / "run.parquet"
    path.write_bytes(b"PAR1\xff\xfe\x00\x81 not text")
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"Error: {path}: not a qsim baseline (binary data, not JSON text) "
                                  "(give a file written by 'qsim baseline -o')")


def test_circuit_shows_progress_on_a_terminal_only():
    args = ["circuit", "lev_trike", "hilly_circuit", "-s", "speed=5", "-s", "speed=6"]
    res = CliRunner().invoke(cli, args, env={"TTY_COMPATIBLE": "1", "TTY_INTERACTIVE": "1"})
    assert res.exit_code == 0, res.output
    assert "driving speed" in res.stderr and "2/2" in res.stderr
    res = CliRunner().invoke(cli, args, env={"TTY_COMPATIBLE": "0"})
    assert res.exit_code == 0 and res.stderr == ""


def test_output_folders_are_made(tmp_path):
    out = tmp_path / "new" / "dir" / "run.parquet"
    res = CliRunner().invoke(cli, ["run", "compact_bev", "nycc", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert out.is_file()


def test_report_shows_progress_on_a_terminal_only(tmp_path):
    # (a report takes seconds: matplotlib's figures)
    args = ["report", "compact_bev", "nycc", "-o", str(tmp_path / "r.html")]
    res = CliRunner().invoke(cli, args, env={"TTY_COMPATIBLE": "1", "TTY_INTERACTIVE": "1"})
    assert res.exit_code == 0, res.output
    assert "drawing the plots" in res.stderr and "2/2" in res.stderr
    res = CliRunner().invoke(cli, args, env={"TTY_COMPATIBLE": "0"})
    assert res.exit_code == 0 and res.stderr == ""
