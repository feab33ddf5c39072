"""One input convention: what `trip import` accepts, `qsim run` accepts too (speed_kph, semicolons,
decimal commas), trip import keeps grade_pct, a GPS track given to `run` points at `trip import`,
bundled names match whatever the case; large CSV files (pyarrow) read as small ones do."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from qsim.cli.app import cli
from qsim.core.cycle import load_cycle, read_cycle_csv
from qsim.core.errors import CycleError
from qsim.io import csv_table
from qsim.io.trip_io import import_trip

SPEEDS_KMH = [0.0, 3.5, 12.25, 20.0, 18.5, 7.0, 0.0]


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def _reference(tmp_path):
    rows = "".join(f"{t},{v}\n" for t, v in enumerate(SPEEDS_KMH))
    return read_cycle_csv(_write(tmp_path / "ref.csv", "time_s,speed_kmh\n" + rows))


def test_speed_kph_is_speed_kmh(tmp_path):
    rows = "".join(f"{t},{v}\n" for t, v in enumerate(SPEEDS_KMH))
    cyc = read_cycle_csv(_write(tmp_path / "kph.csv", "time_s,speed_kph\n" + rows))
    np.testing.assert_array_equal(cyc.speed_mps, _reference(tmp_path).speed_mps)
    assert cyc.speed_mps[2] == pytest.approx(12.25 / 3.6, rel=1e-15)


def test_semicolons_and_decimal_commas(tmp_path):
    rows = "".join(f"{t};{str(v).replace('.', ',')}\n" for t, v in enumerate(SPEEDS_KMH))
    cyc = read_cycle_csv(_write(tmp_path / "eu.csv", "time_s;speed_kmh\n" + rows))
    np.testing.assert_array_equal(cyc.speed_mps, _reference(tmp_path).speed_mps)
    tabs = "".join(f"{t}\t{str(v).replace('.', ',')}\n" for t, v in enumerate(SPEEDS_KMH))
    cyc = read_cycle_csv(_write(tmp_path / "eu.tsv", "time_s\tspeed_kmh\n" + tabs))
    np.testing.assert_array_equal(cyc.speed_mps, _reference(tmp_path).speed_mps)
    # a comma-separated file cannot have decimal commas: a row "1,3,5" is three values
    bad = _write(tmp_path / "bad.csv", "time_s,speed_kmh\n0,0\n1,3,5\n")
    with pytest.raises(CycleError, match="line 3: 3 values for 2 columns"):
        read_cycle_csv(bad)


def test_semicolon_file_runs_from_the_cli(tmp_path):
    rows = "".join(f"{t};{str(v).replace('.', ',')}\n" for t, v in enumerate(SPEEDS_KMH))
    path = _write(tmp_path / "eu.csv", "time_s;speed_kph\n" + rows)
    res = CliRunner().invoke(cli, ["run", "compact_bev", str(path), "--format", "json"])
    assert res.exit_code == 0, res.output


def test_trip_import_keeps_grade_pct_and_names_unused_columns(tmp_path):
    rows = "".join(f"{t};{str(v).replace('.', ',')};2,5;x\n" for t, v in enumerate(SPEEDS_KMH * 3))
    trip = import_trip(_write(tmp_path / "log.csv", "time_s;speed_kph;grade_pct;driver\n" + rows))
    np.testing.assert_allclose(trip.grade, 0.025, rtol=0, atol=1e-15)
    np.testing.assert_allclose(trip.speed_mps[:7], np.array(SPEEDS_KMH) / 3.6, rtol=1e-12)
    assert any("driver" in n and "not used" in n for n in trip.report.notes), trip.report.notes


@pytest.mark.parametrize("suffix", [".gpx", ".tcx", ".GPX"])
def test_a_track_given_to_run_points_at_trip_import(tmp_path, suffix):
    path = _write(tmp_path / f"ride{suffix}", "<gpx></gpx>")
    res = CliRunner().invoke(cli, ["run", "compact_bev", str(path)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"Error: {path}: ")
    assert f"(convert it first: qsim trip import {path} -o ride.csv)" in lines[0]


def test_bundled_names_match_whatever_the_case():
    assert load_cycle("UDDS").sha256 == load_cycle("udds").sha256
    res = CliRunner().invoke(cli, ["run", "Compact_BEV", "UDDS", "--format", "json"])
    assert res.exit_code == 0, res.output


# ------------------------------------------------------------------------ large files (pyarrow)


def _big_cycle_text(n: int) -> str:
    t = np.arange(n)
    v = 10.0 + 5.0 * np.sin(t / 50.0)
    return "# a comment line\ntime_s,speed_mps,grade,phase\n" + "".join(
        f"{a},{float(b)!r},0.01,p{a // 1000}\n" for a, b in zip(t, v, strict=True))


def test_large_file_reads_the_same_as_the_per_cell_pass(tmp_path, monkeypatch):
    path = _write(tmp_path / "big.csv", _big_cycle_text(30_000))
    assert path.stat().st_size >= csv_table.FAST_BYTES
    assert csv_table.read_csv_table(path, CycleError, "").arrays is not None  # the pyarrow path
    fast = read_cycle_csv(path)
    monkeypatch.setattr(csv_table, "FAST_BYTES", 10**12)
    slow = read_cycle_csv(path)
    for name in ("time_s", "speed_mps", "grade"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
    assert fast.phase == slow.phase and fast.sha256 == slow.sha256


@pytest.mark.parametrize("damage, message", [
    (lambda ln: ln[:5] + ln[5:].replace("0.01", "abc", 1), "column grade: 'abc' is not a number"),
    (lambda ln: ln.replace("0.01", "nan", 1), "column grade: value is nan"),
    (lambda ln: ln.replace("0.01", "inf", 1), "column grade: value is inf"),
    (lambda ln: ln.replace("0.01", "", 1), "column grade: '' is not a number"),
    (lambda ln: ln.rstrip("\n") + ",9\n", "5 values for 4 columns"),
    (lambda ln: ln.replace(",0.01", "", 1), "3 values for 4 columns"),
])
def test_large_file_errors_are_the_small_file_errors(tmp_path, monkeypatch, damage, message):
    lines = _big_cycle_text(30_000).splitlines(keepends=True)
    lines[20_002] = damage(lines[20_002])  # file line 20 003
    path = _write(tmp_path / "big.csv", "".join(lines))
    with pytest.raises(CycleError) as fast:
        read_cycle_csv(path)
    monkeypatch.setattr(csv_table, "FAST_BYTES", 10**12)
    with pytest.raises(CycleError) as slow:
        read_cycle_csv(path)
    assert fast.value.message == slow.value.message
    assert "line 20003" in fast.value.message and message in fast.value.message


def test_large_file_is_ten_times_faster_and_the_readme_says_so():
    """The README's claim: 200 000 rows at least 10× faster than the per-cell pass (best of 3 against one
    per-cell read, so a busy machine slows the fast path's estimate least), from 256 kB on."""
    from benchmarks import bench_csv

    assert csv_table.FAST_BYTES == 256 * 1024
    import tempfile
    import time
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "big.csv"
        bench_csv.write_cycle(path, 200_000)
        read_cycle_csv(path)
        fast = min(_timed(path) for _ in range(3))
        saved, csv_table.FAST_BYTES = csv_table.FAST_BYTES, 1 << 62
        try:
            t0 = time.perf_counter()
            read_cycle_csv(path)
            slow = time.perf_counter() - t0
        finally:
            csv_table.FAST_BYTES = saved
    assert slow / fast >= 10, (fast, slow)
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert "256 kB or more" in readme and "200 000 rows load\nat least 10× faster" in readme


def _timed(path) -> float:
    import time

    t0 = time.perf_counter()
    read_cycle_csv(path)
    return time.perf_counter() - t0
