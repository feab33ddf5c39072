"""Per-phase results (qsim.studies.phases): phases of the bundled cycles, and phase sums = cycle totals."""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.reg import phase_report, print_phase_report
from qsim.core.cycle import Cycle
from qsim.core.errors import CycleError
from qsim.io.resources import bundled_names
from qsim.studies.phases import ADDITIVE_KEYS, bundled_phase_tables, interval_phases, phase_summaries, sample_phases

DATA = Path(__file__).parent.parent / "data"
VEHICLES = bundled_names("vehicles")
PHASED_CYCLES = ["wltc_class3b", "wltc_class1", "ftp75", "udds", "nedc", "us06+hwfet", "udds+hwfet"]


def _close(total: float, ref: float, scale: float) -> bool:
    # The phase sums and the cycle's total add the same per-interval terms P·Δt in a different
    # order (pairwise summation over the masked array vs over the whole array): they agree to a few
    # ulps of the magnitudes involved, far below 1e-12 of the run's energy throughput.
    return abs(total - ref) <= 1e-12 * (abs(ref) + scale)


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("cycle", PHASED_CYCLES)
def test_phase_sums_equal_cycle_totals(vehicle, cycle):
    r = qsim.simulate(vehicle, cycle)
    s = r.summary()
    rows = phase_summaries(r)
    scale = s["throughput_j"] + s["distance_m"] + s["duration_s"]
    for key in ADDITIVE_KEYS:
        assert _close(sum(p[key] for p in rows), s[key], scale), key
    for group in ("losses_j", "loss_groups_j", "sources_j"):
        assert set(rows[0][group]) == set(s[group])
        for line, ref in s[group].items():
            assert _close(sum(p[group][line] for p in rows), ref, scale), (group, line)
    # each interval balances on its own, so every phase's balance closes to round-off too
    for p in rows:
        assert abs(p["balance_residual_j"]) <= 1e-9 * scale
    if s["soc_start"] is not None:
        assert _close(sum(p["soc_change"] for p in rows), s["soc_end"] - s["soc_start"], 1.0)


def test_wltc_class3b_phases_match_gtr15():
    """UN GTR 15 class 3b: Low 589 s / 3095 m, Medium 433 s / 4756 m, High 455 s / 7162 m, Extra High
    323 s / 8254 m (distances rounded to the metre in the GTR; the file's trapezoid distances agree
    within that rounding)."""
    r = qsim.simulate("compact_bev", "wltc_class3b")
    rows = {p["phase"]: p for p in phase_summaries(r)}
    assert list(rows) == ["low", "medium", "high", "extra_high"]
    for name, dur, dist in (("low", 589, 3095), ("medium", 433, 4756), ("high", 455, 7162),
                            ("extra_high", 323, 8254)):
        assert rows[name]["duration_s"] == dur
        assert rows[name]["distance_m"] == pytest.approx(dist, abs=0.5)


def test_ftp75_bags_and_end_sample_rule():
    c = qsim.load_cycle("ftp75")
    lab = interval_phases(c)
    assert lab.size == c.time_s.size - 1
    # interval k ends at sample k+1: the interval ending at 505 s is bag 1, the next one bag 2
    t_end = c.time_s[1:]
    assert lab[t_end == 505.0][0] == "bag_1" and lab[t_end == 506.0][0] == "bag_2"
    assert lab[t_end == 1369.0][0] == "bag_2" and lab[t_end == 1370.0][0] == "bag_3"
    assert [int(np.count_nonzero(lab == b)) for b in ("bag_1", "bag_2", "bag_3")] == [505, 864, 505]


@pytest.mark.parametrize("name", sorted(bundled_phase_tables()))
def test_phase_table_fits_bundled_cycle_and_boundaries_are_at_rest(name):
    table = bundled_phase_tables()[name]
    c = qsim.load_cycle(name)
    assert table.fits(c.time_s)
    for end in table.end_s:
        k = np.flatnonzero(c.time_s == end)
        assert k.size == 1 and c.speed_mps[k[0]] == 0.0, f"{name}: boundary {end} s is not a standstill sample"
    assert table.source


def test_repeated_phase_is_summed_over_its_occurrences():
    rows = phase_summaries(qsim.simulate("midsize_conventional", "wltc_class1"))
    low = next(p for p in rows if p["phase"] == "low")
    assert low["occurrences"] == 2 and low["duration_s"] == 589 + 589
    assert [p["phase"] for p in rows] == ["low", "medium"]


def test_joined_cycles_keep_their_parts():
    rows = phase_summaries(qsim.simulate("compact_bev", "us06+hwfet"))
    assert [p["phase"] for p in rows] == ["us06", "hwfet"]
    # the joining step (1 s, at rest) belongs to the second part
    assert [p["duration_s"] for p in rows] == [600.0, 766.0]
    assert sample_phases(qsim.load_cycle("udds+hwfet"))[-1] == "hwfet"
    assert set(sample_phases(qsim.load_cycle("udds+hwfet"))) == {"udds/bag_1", "udds/bag_2", "hwfet"}


def test_phase_column_of_a_csv_is_used(tmp_path):
    p = tmp_path / "two_phase.csv"
    rows = ["time_s,speed_mps,phase"] + [f"{t},{min(t, 10)},{'a' if t <= 5 else 'b'}" for t in range(21)]
    p.write_text("\n".join(rows) + "\n")
    c = qsim.load_cycle(str(p))
    lab = interval_phases(c)
    assert list(lab[:5]) == ["a"] * 5 and list(lab[5:]) == ["b"] * 15
    r = qsim.simulate(str(DATA / "flat_bev.toml"), c)
    ph = phase_summaries(r)
    assert [x["phase"] for x in ph] == ["a", "b"]
    # a: 0→5 m/s in 5 s = 12.5 m; b: 5→10 m/s in 5 s (37.5 m) then 10 s at 10 m/s (100 m)
    assert ph[0]["distance_m"] == pytest.approx(12.5) and ph[1]["distance_m"] == pytest.approx(137.5)


def test_cycle_without_phases_raises():
    with pytest.raises(CycleError, match="has no phases"):
        sample_phases(qsim.load_cycle("hwfet"))
    with pytest.raises(CycleError, match="has no phases"):
        sample_phases(Cycle(name="udds", time_s=np.arange(5.0), speed_mps=np.zeros(5)))  # not the bundled udds


# ------------------------------------------------------------------------------ CLI (run --phases)


@click.group(cls=QsimGroup)
def _cli():
    pass


@_cli.command("run")
@click.argument("vehicle")
@click.argument("cycle")
@click.option("--phases", is_flag=True)
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table")
def _run(vehicle, cycle, phases, fmt):
    """The wiring proposed for ``qsim run --phases`` (see qsim.cli.reg)."""
    result = qsim.simulate(vehicle, cycle)
    s = result.summary()
    report = phase_report(result) if phases else None
    if fmt == "json":
        click.echo(json.dumps({**s, "phases": report} if phases else s, default=float))
    else:
        print_phase_report(report)


def test_cli_phases_json():
    res = CliRunner().invoke(_cli, ["run", "midsize_conventional", "ftp75", "--phases", "--format", "json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert [p["phase"] for p in doc["phases"]] == ["bag_1", "bag_2", "bag_3"]
    assert sum(p["fuel_g"] for p in doc["phases"]) == pytest.approx(doc["fuel_g"], rel=1e-12)


def test_cli_phases_table():
    res = CliRunner().invoke(_cli, ["run", "compact_bev", "wltc_class3b", "--phases"])
    assert res.exit_code == 0, res.output
    assert "extra_high" in res.stdout and "motor + inverter" in res.stdout


def test_cli_cycle_without_phases_is_one_error_line():
    res = CliRunner().invoke(_cli, ["run", "compact_bev", "hwfet", "--phases"])
    assert res.exit_code == 1
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: cycle 'hwfet' has no phases")
