"""`qsim sweep` / `qsim table`: specs, combinations, the Parquet dataset, resume, executors, bad input."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.sweep import sweep as sweep_cmd
from qsim.cli.sweep import table as table_cmd
from qsim.sweeps.spec import SweepError, SweepSpec, distinct_values, load_sweep_file, parse_set, variant_table
from qsim.sweeps.sweep import default_part_size, run_sweep

BEV = "compact_bev"


@pytest.fixture
def cli():
    g = QsimGroup("qsim")
    g.add_command(sweep_cmd)
    g.add_command(table_cmd)
    return g


def run(cli, *args):
    res = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return res


# ----------------------------------------------------------------------------------- specs


def test_lists_ranges_and_distributions():
    assert parse_set("chassis.mass_kg=1200,1400, 1600").values == (1200, 1400, 1600)
    assert parse_set("battery.cells_parallel=1:4:1").values == (1, 2, 3, 4)  # stop included, ints stay ints
    r = parse_set("chassis.mass_kg=1200:1500:100.0")
    assert r.values == (1200.0, 1300.0, 1400.0, 1500.0) and all(isinstance(v, float) for v in r.values)
    assert parse_set("road_load.drag_coefficient=0.3:0.25:-0.025").values == pytest.approx((0.3, 0.275, 0.25))
    assert parse_set("x.y=0.1:0.35:0.1").values == pytest.approx((0.1, 0.2, 0.3))  # stop not on the grid
    assert parse_set("motor.efficiency_map=MC_AC75_eff,'MC_PM49_eff'").values == ("MC_AC75_eff", "MC_PM49_eff")
    assert parse_set("engine.fuel_cut=true,false").values == (True, False)
    n = parse_set("chassis.mass_kg=normal(1500, 50)")
    assert (n.kind, n.args) == ("normal", (1500.0, 50.0))
    assert parse_set("chassis.mass_kg=uniform(1400,1600)").args == (1400.0, 1600.0)
    assert parse_set("a.b=1,1,2").values == (1, 1, 2)  # as given (a zip pairs them so)
    assert parse_set("a.b=1,1,2").levels() == ([1, 2], [0, 0, 1])
    assert parse_set("a.b=1,1.0,true,1").levels() == ([1, 1.0, True], [0, 1, 2, 0])  # types differ
    assert distinct_values([[1, 2], [1, 2], [3]]) == ([[1, 2], [3]], [0, 0, 1])  # unhashable (TOML arrays)


def test_a_value_given_twice_is_one_grid_value_and_a_zip_pair_of_its_own():
    values, codes = variant_table(_spec("a.b=1,1,2", "c.d=10,20"))
    assert values == [[1, 2], [10, 20]] and codes.tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]
    spec = _spec("a.b=1,1,2", "c.d=10,20,20", mode="zip")
    values, codes = variant_table(spec)
    assert spec.n_variants() == 3
    assert [[values[k][c] for k, c in enumerate(row)] for row in codes] == [[1, 10], [1, 20], [2, 20]]


def test_distinct_values_looks_each_value_up_once():
    """A zip of a design table (every value its own) must not compare each value with all the
    earlier ones (quadratic: minutes for 100 000 values): values are compared only where their
    hashes meet, here never."""
    class Counted(float):
        eq = 0

        def __eq__(self, other):
            Counted.eq += 1
            return float(self) == float(other)

        __hash__ = float.__hash__

    xs = [Counted(i) for i in range(20_000)]
    out, index = distinct_values(xs + xs[:10])
    assert out == xs and index[-10:] == list(range(10))
    Counted.eq = 0
    distinct_values(xs)
    assert Counted.eq == 0


@pytest.mark.parametrize("item, message", [
    ("chassis.mass_kg=1800:1200:100", "empty range"),
    ("chassis.mass_kg=1200:1800:0", "step must be a finite non-zero"),
    ("chassis.mass_kg=1200:1800", "a range is start:stop:step"),
    ("chassis.mass_kg=1200:abc:100", "stop must be a number"),
    ("chassis.mass_kg=normal(1500,0)", "sigma > 0"),
    ("chassis.mass_kg=normal(1500,-3)", "sigma > 0"),
    ("chassis.mass_kg=uniform(1600,1400)", "a < b"),
    ("chassis.mass_kg=normal(1500)", "takes 2 parameters"),
    ("chassis.mass_kg=normal(1500,x)", "must be a number"),
    ("chassis.mass_kg=gauss(1500,10)", "unknown distribution"),
    ("chassis.mass_kg=1200,,1400", "empty item"),
    ("chassis.mass_kg", "KEY=SPEC"),
    ("chassis.mass_kg=", "empty SPEC"),
])
def test_bad_specs(item, message):
    with pytest.raises(SweepError, match=message):
        parse_set(item)


def _spec(*sets, mode="grid", samples=None, seed=0, cycles=("udds",), vehicle=BEV):
    return SweepSpec(vehicle, cycles, tuple(parse_set(s) for s in sets), mode=mode, samples=samples, seed=seed)


def test_grid_zip_and_latin_hypercube():
    values, codes = variant_table(_spec("a.b=1,2,3", "c.d=10,20"))
    assert codes.tolist() == [[0, 0], [0, 1], [1, 0], [1, 1], [2, 0], [2, 1]]  # first key slowest
    values, codes = variant_table(_spec("a.b=1,2,3", "c.d=10,20,30", mode="zip"))
    assert codes.tolist() == [[0, 0], [1, 1], [2, 2]]
    with pytest.raises(SweepError, match="same number of values"):
        _spec("a.b=1,2,3", "c.d=10,20", mode="zip")
    with pytest.raises(SweepError, match="needs --sample"):
        _spec("a.b=normal(1,0.1)")
    n = 50
    spec = _spec("a.b=uniform(0,10)", "c.d=normal(5,1)", "e.f=1,2", mode="sample", samples=n, seed=7)
    values, codes = variant_table(spec)
    u = np.asarray(values[0])[codes[:, 0]] / 10
    assert sorted(np.floor(u * n).astype(int)) == list(range(n))  # each stratum exactly once
    from scipy.special import ndtr
    p = ndtr(np.asarray(values[1])[codes[:, 1]] - 5)
    assert sorted(np.floor(p * n).astype(int)) == list(range(n))
    assert sorted(np.bincount(codes[:, 2]).tolist()) == [25, 25]  # the list, sampled evenly
    again, codes2 = variant_table(spec)
    assert again == values and (codes2 == codes).all()  # seeded
    other, _ = variant_table(_spec("a.b=uniform(0,10)", "c.d=normal(5,1)", "e.f=1,2", mode="sample",
                                   samples=n, seed=8))
    assert other[0] != values[0]


def test_sweep_file(tmp_path):
    f = tmp_path / "study.toml"
    f.write_text('vehicle = "compact_bev"\ncycles = ["udds", "hwfet"]\ncombine = "zip"\n'
                 '[set]\n"chassis.mass_kg" = "1400,1500"\nmotor.peak_power_w = [60000, 80000]\n')
    conf = load_sweep_file(f)
    assert conf["vehicle"] == BEV and conf["cycles"] == ("udds", "hwfet") and conf["mode"] == "zip"
    assert {p.key: p.values for p in conf["set"]} == {"chassis.mass_kg": (1400, 1500),
                                                       "motor.peak_power_w": (60000, 80000)}
    f.write_text('vehicle = "compact_bev"\ncycle = ["udds"]\n')
    with pytest.raises(SweepError, match="did you mean 'cycles'"):
        load_sweep_file(f)


# ----------------------------------------------------------------------------------- dataset


def _sorted(table):
    """A dataset's rows by variant and cycle (pyarrow reads the hive partition ``cycle`` as a
    dictionary column, which does not sort: its strings do)."""
    import pyarrow as pa

    i = table.schema.get_field_index("cycle")
    table = table.set_column(i, "cycle", table["cycle"].cast(pa.string()))
    return table.sort_by([("variant", "ascending"), ("cycle", "ascending")])


def test_dataset_is_one_table_for_pyarrow_pandas_and_polars(tmp_path):
    spec = _spec("chassis.mass_kg=1300:1700:100", "motor.peak_power_w=60000,90000", cycles=("udds", "hwfet"))
    out = tmp_path / "r.parquet"
    rep = run_sweep(spec, out, workers=1, part_size=4)
    assert (rep.n_variants, rep.n_run, rep.n_failed) == (10, 10, 0)
    parts = sorted(str(p.relative_to(out)) for p in out.rglob("*.parquet"))  # hive layout: a folder per cycle
    assert parts == [f"cycle={c}/part-{a:09d}-{b:09d}.parquet" for c in ("hwfet", "udds")
                     for a, b in ((0, 4), (4, 8), (8, 10))]
    manifest = json.loads((out / "_sweep.json").read_text())
    assert manifest["n_variants"] == 10 and manifest["keys"] == ["chassis.mass_kg", "motor.peak_power_w"]
    t = pq.read_table(out)
    assert t.num_rows == 20 and sorted(set(t["variant"].to_pylist())) == list(range(10))
    assert t.schema.field("chassis.mass_kg").type == "int64"
    import pandas as pd
    import polars as pl
    assert len(pd.read_parquet(out)) == 20
    assert pl.read_parquet(str(out / "*" / "*.parquet"), hive_partitioning=True).height == 20
    assert sorted(pl.scan_parquet(str(out / "**" / "*.parquet"), hive_partitioning=True).select("cycle").unique()
                  .collect()["cycle"].to_list()) == ["hwfet", "udds"]
    import duckdb
    n, ncyc = duckdb.sql(f"SELECT count(*), count(DISTINCT cycle) FROM read_parquet('{out}/*/*.parquet', "
                         "hive_partitioning = true)").fetchall()[0]
    assert (n, ncyc) == (20, 2)
    # the rows are the single-run summaries
    row = _sorted(t).to_pandas().iloc[3]  # variant 1, udds
    s = qsim.simulate(qsim.load_vehicle(BEV, {"chassis.mass_kg": 1300, "motor.peak_power_w": 90000}),
                      "udds").summary()
    assert (row["variant"], row["cycle"]) == (1, "udds")
    assert row["battery_j"] == pytest.approx(s["battery_j"], rel=1e-12)
    assert row["loss_motor_j"] == pytest.approx(s["losses_j"]["motor"], rel=1e-12)
    assert pd.isna(row["error"])


def test_resume_completes_only_the_missing_parts(tmp_path):
    spec = _spec("chassis.mass_kg=1300:1700:50", cycles=("udds",))
    out = tmp_path / "r.parquet"

    class Stop(Exception):
        pass

    calls = []

    def crash_after_two(done, total):  # an interruption after two parts
        calls.append(done)
        if len(calls) == 3:
            raise Stop

    with pytest.raises(Stop):
        run_sweep(spec, out, workers=1, part_size=2, progress=crash_after_two)
    kept = {p.name: p.stat().st_mtime_ns for p in out.glob("cycle=udds/part-*.parquet")}
    assert len(kept) == 2
    (out / "cycle=udds" / ".part-000000004-000000006.parquet.x.tmp").write_bytes(b"half a part")  # a killed write
    with pytest.raises(SweepError, match="already exists"):
        run_sweep(spec, out, workers=1)
    rep = run_sweep(spec, out, workers=1, resume=True)
    assert rep.n_run == 9 - 4
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("cycle=udds/part-*.parquet") if p.name in kept} == kept
    assert not list(out.rglob(".*.tmp"))
    t = pq.read_table(out)
    assert sorted(t["variant"].to_pylist()) == list(range(9))  # no duplicates, nothing lost
    assert run_sweep(spec, out, workers=1, resume=True).n_run == 0


def test_resume_refuses_another_sweep(tmp_path):
    out = tmp_path / "r.parquet"
    run_sweep(_spec("chassis.mass_kg=1300,1400"), out, workers=1)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in out.rglob("*"))
    with pytest.raises(SweepError, match="another sweep .*--set parameters"):
        run_sweep(_spec("chassis.mass_kg=1300,1500"), out, workers=1, resume=True)
    with pytest.raises(SweepError, match="another sweep .*cycles"):
        run_sweep(_spec("chassis.mass_kg=1300,1400", cycles=("hwfet",)), out, workers=1, resume=True)
    assert sorted((p.name, p.stat().st_mtime_ns) for p in out.rglob("*")) == before
    (tmp_path / "plain").mkdir()
    with pytest.raises(SweepError, match="not a qsim sweep dataset"):
        run_sweep(_spec("chassis.mass_kg=1300,1400"), tmp_path / "plain", workers=1, resume=True)


def test_failing_variants_record_the_error_and_the_sweep_goes_on(tmp_path):
    out = tmp_path / "r.parquet"
    rep = run_sweep(_spec("chassis.mass_kg=-5,1300,1400"), out, workers=1)
    assert rep.n_failed == 1 and rep.n_run == 3
    df = _sorted(pq.read_table(out)).to_pandas()
    assert "chassis.mass_kg must be > 0" in df["error"][0] and df["error"][1:].isna().all()
    assert np.isnan(df["battery_j"][0]) and (df["battery_j"][1:] > 0).all()


def test_zip_with_repeated_values_runs_each_pair(tmp_path):
    """A zip whose lists repeat values (rows of a design table that share a mass) runs every row
    with its own pair; the totals equal single runs of those vehicles."""
    spec = _spec("chassis.mass_kg=1300,1300,1500,1300", "motor.peak_power_w=60000,80000,80000,60000", mode="zip")
    run_sweep(spec, tmp_path / "z", workers=1)
    t = _sorted(pq.read_table(tmp_path / "z")).to_pylist()
    assert [(r["chassis.mass_kg"], r["motor.peak_power_w"]) for r in t] == [
        (1300, 60000), (1300, 80000), (1500, 80000), (1300, 60000)]
    cyc = qsim.load_cycle("udds")
    for r in t:
        v = qsim.load_vehicle(BEV, {"chassis.mass_kg": r["chassis.mass_kg"], "motor.peak_power_w": r["motor.peak_power_w"]})
        want = qsim.simulate(v, cyc).summary()
        assert r["battery_j"] == pytest.approx(want["battery_j"], rel=1e-9)
    assert t[0]["battery_j"] == t[3]["battery_j"] != t[1]["battery_j"]


def test_process_pool_equals_in_process(tmp_path):
    spec = _spec("chassis.mass_kg=1300:1700:100", "road_load.drag_coefficient=0.26,0.3", cycles=("udds", "hwfet"))
    a = run_sweep(spec, tmp_path / "a", workers=1, part_size=4)
    b = run_sweep(spec, tmp_path / "b", workers=2, part_size=4)
    assert b.executor.startswith("process pool") and a.executor == "in-process"
    ta, tb = _sorted(pq.read_table(tmp_path / "a")), _sorted(pq.read_table(tmp_path / "b"))
    assert ta.drop(["error"]).equals(tb.drop(["error"]))


def test_dask_local_cluster_equals_in_process(tmp_path):
    pytest.importorskip("distributed")
    spec = _spec("chassis.mass_kg=1300:1600:100", "motor.peak_power_w=60000,90000", cycles=("udds",))
    a = run_sweep(spec, tmp_path / "a", workers=1, part_size=3)
    d = run_sweep(spec, tmp_path / "d", scheduler="local", workers=1, part_size=3)
    assert a.executor == "in-process" and d.executor.startswith("dask LocalCluster")
    da = _sorted(pq.read_table(tmp_path / "a")).to_pandas()
    dd = _sorted(pq.read_table(tmp_path / "d")).to_pandas()
    num = [c for c in da.columns if da[c].dtype.kind in "fi"]
    np.testing.assert_allclose(dd[num].to_numpy(float), da[num].to_numpy(float), rtol=1e-12, atol=0)


# ----------------------------------------------------------------------------------- CLI


def test_cli_sweep_then_summary(cli, tmp_path):
    out = tmp_path / "r.parquet"
    res = run(cli, "sweep", BEV, "udds", "hwfet", "--set", "chassis.mass_kg=1300:1700:100",
              "--set", "motor.peak_power_w=60000,90000", "-o", out, "--workers", "1")
    assert res.exit_code == 0, res.output
    assert "wrote 20 rows (10 variants × 2 cycles, 0 failed)" in res.stderr
    res = run(cli, "sweep", "--summary", out, "--format", "json")
    a = json.loads(res.stdout)
    assert a["objective"] == "electric_wh_per_km" and a["n_done"] == 10
    best = a["best"][0]
    assert (best["chassis.mass_kg"], best["motor.peak_power_w"]) == (1300, 60000)  # lightest, smallest motor
    scores = [b["electric_wh_per_km"] for b in a["best"]]
    assert scores == sorted(scores)
    sens = {s["key"]: s for s in a["sensitivity"]}
    assert sens["chassis.mass_kg"]["spearman"] > 0.5 and sens["chassis.mass_kg"]["effect"] > 0
    assert a["sensitivity"][0]["effect"] >= a["sensitivity"][1]["effect"]
    res = run(cli, "table", out, "--objective", "loss_motor_j", "--cycle", "udds", "--top", "3")
    assert res.exit_code == 0 and "best 3 of 10 variants by loss_motor_j" in res.stdout
    res = run(cli, "table", out, "--objective", "loss_motr_j")
    assert res.exit_code == 1 and "did you mean 'loss_motor_j'" in res.stderr


def test_cli_quiet_and_sample(cli, tmp_path):
    out = tmp_path / "mc.parquet"
    res = run(cli, "sweep", BEV, "udds", "--set", "chassis.mass_kg=normal(1500,40)", "--sample", 20, "--seed", 3,
              "-o", out, "--quiet", "--workers", "1")
    assert res.exit_code == 0 and res.stderr == "" and res.stdout == ""
    assert pq.read_table(out).num_rows == 20


def _one_error_line(res):
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 1, res.output
    assert len(lines) == 1 and lines[0].startswith("Error: "), res.stderr
    return lines[0]


@pytest.mark.parametrize("args, message", [
    (["--set", "chassis.mas_kg=1300,1400"], "did you mean 'mass_kg'"),
    (["--set", "chassis.mass_kg=1300,heavy"], "chassis.mass_kg must be a"),
    (["--set", "battery.cells_parallel=1.5,2"], "integer"),
    (["--set", "chassis.mass_kg=1800:1200:100"], "empty range"),
    (["--set", "chassis.mass_kg=normal(1500,-1)", "--sample", "10"], "sigma > 0"),
    (["--set", "chassis.mass_kg=uniform(1500,1400)", "--sample", "10"], "a < b"),
    (["--set", "chassis.mass_kg=normal(1500,10)"], "needs --sample"),
    (["--set", "chassis.mass_kg=1300,1400", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "0.5"],
     "cannot reach the Dask scheduler"),
])
def test_cli_bad_input_one_error_line_and_no_output(cli, tmp_path, args, message):
    if "--scheduler" in args:
        pytest.importorskip("distributed")
    out = tmp_path / "r.parquet"
    res = run(cli, "sweep", BEV, "udds", *args, "-o", out, "--quiet")
    assert message in _one_error_line(res)
    assert not out.exists()


def test_cli_resume_of_another_sweep_leaves_it_alone(cli, tmp_path):
    out = tmp_path / "r.parquet"
    assert run(cli, "sweep", BEV, "udds", "--set", "chassis.mass_kg=1300,1400", "-o", out, "-q").exit_code == 0
    before = sorted((p.name, p.stat().st_mtime_ns) for p in out.rglob("*"))
    res = run(cli, "sweep", BEV, "udds", "--set", "chassis.mass_kg=1300,1500", "-o", out, "--resume", "-q")
    assert "another sweep" in _one_error_line(res)
    res = run(cli, "sweep", BEV, "udds", "--set", "chassis.mass_kg=1300,1400", "-o", out, "-q")
    assert "already exists" in _one_error_line(res)
    assert sorted((p.name, p.stat().st_mtime_ns) for p in out.rglob("*")) == before
    res = run(cli, "table", tmp_path)
    assert "not a qsim sweep dataset" in _one_error_line(res)


def test_cli_sweep_file_with_overrides(cli, tmp_path):
    f = tmp_path / "study.toml"
    f.write_text('vehicle = "compact_bev"\ncycles = ["udds"]\n[set]\n"chassis.mass_kg" = [1300, 1400]\n')
    out = tmp_path / "r.parquet"
    res = run(cli, "sweep", "--sweep-file", f, "--set", "motor.peak_power_w=60000,80000", "-o", out, "-q",
              "--workers", "1")
    assert res.exit_code == 0, res.output
    t = pq.read_table(out)
    assert t.num_rows == 4 and set(t.column_names) >= {"chassis.mass_kg", "motor.peak_power_w"}


def test_cli_progress_bar_and_closing_line(cli, tmp_path):
    res = run(cli, "sweep", BEV, "udds", "--set", "chassis.mass_kg=1300,1400,1500", "-o", tmp_path / "r.parquet",
              "--workers", "1")
    assert res.exit_code == 0, res.output
    assert "compact_bev × udds" in res.stderr and "3/3" in res.stderr  # the bar, left at its last state
    assert "wrote 3 rows (3 variants × 1 cycle, 0 failed)" in res.stderr and "vehicle-s/s" in res.stderr
    assert res.stdout == ""  # stdout stays clean for pipes


def test_progress_rate_is_the_average_since_the_start():
    # 300 variants of a 1369 s cycle in 2 s: 150 variants/s and 150 × 1369 = 205 350 vehicle-s/s
    from qsim.cli.sweep import rate_text

    assert rate_text(300, 2.0, 1369.0) == "150 variants/s · 205.3 k veh-s/s"
    assert rate_text(0, 2.0, 1369.0) == "" and rate_text(5, None, 1369.0) == ""  # nothing to show yet


@pytest.mark.parametrize("args, message", [
    (["--set", "motor.model=mapp"], "'mapp' is not one of"),  # a literal of the schema
    (["--set", "chassis=1,2"], "chassis must be a table"),  # a value where a table belongs
    (["--zip", "--set", "chassis.mass_kg=1300,1400", "--set", "motor.peak_power_w=6e4,7e4,8e4"],
     "same number of values"),
    (["--sample", "5", "--zip", "--set", "chassis.mass_kg=uniform(1300,1400)"], "exclude each other"),
    (["--set", "chassis.mass_kg=1300,1400", "--set", "chassis.mass_kg=1500"], None),  # the later --set wins
])
def test_cli_more_bad_input(cli, tmp_path, args, message):
    out = tmp_path / "r.parquet"
    res = run(cli, "sweep", BEV, "udds", *args, "-o", out, "--quiet", "--workers", "1")
    if message is None:
        assert res.exit_code == 0 and pq.read_table(out)["chassis.mass_kg"].to_pylist() == [1500]
        return
    assert message in _one_error_line(res)
    assert not out.exists()


def test_cli_bad_sweep_file_and_resume_of_a_plain_folder(cli, tmp_path):
    f = tmp_path / "study.toml"
    f.write_text('vehicle = "compact_bev"\ncycles = ["udds"]\n[set]\n"chassis.mass_kg" = "1300:1200:100"\n')
    res = run(cli, "sweep", "--sweep-file", f, "-o", tmp_path / "r.parquet", "-q")
    assert "study.toml" in _one_error_line(res) and "empty range" in res.stderr
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "keep.txt").write_text("mine")
    res = run(cli, "sweep", BEV, "udds", "--set", "chassis.mass_kg=1300,1400", "-o", tmp_path / "plain",
              "--resume", "-q")
    assert "not a qsim sweep dataset" in _one_error_line(res)
    assert [p.name for p in (tmp_path / "plain").iterdir()] == ["keep.txt"]


def _descendants(pid: int) -> set[int]:
    """Processes below ``pid`` (Linux /proc), e.g. the process pool's forkserver and workers."""
    parents: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in parents.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _running(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return False


@pytest.mark.parametrize("signame, workers", [("SIGINT", 1), ("SIGKILL", 1), ("SIGKILL", 2)])
def test_a_killed_sweep_process_resumes_without_duplicates_or_gaps(tmp_path, signame, workers):
    """A real `qsim sweep` process, stopped by Ctrl-C (SIGINT to its process group, as a terminal
    sends it) or `kill -9` once its first part is on disk, keeps its finished parts; --resume runs
    only the missing variants. Killed with -9, its pool workers end too (they watch the sweep's
    process) instead of finishing their block for nobody."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "r.parquet"
    n = 600  # 4 parts of 150 on one worker, 8 of 75 on two (qsim.sweeps.sweep.default_part_size), ~0.3 s each
    size = default_part_size(n, workers)
    args = [sys.executable, "-m", "qsim", "sweep", BEV, "udds", "hwfet", "--set", "chassis.mass_kg=1300:1599:1",
            "--set", "motor.peak_power_w=60000,90000", "-o", str(out), "--workers", str(workers), "-q"]
    old = signal.signal(signal.SIGINT, signal.default_int_handler)  # (caught here: at its default in the child, even
    try:                                                              # where a background job started us with it ignored)
        p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    finally:
        signal.signal(signal.SIGINT, old)
    deadline = time.monotonic() + 120
    # (a block is done when its last cycle's part is written: hwfet's, the second cycle)
    while not list(out.glob("cycle=hwfet/part-*.parquet")) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert p.poll() is None, "the sweep finished before its first part was seen"
    below = _descendants(p.pid) if sys.platform.startswith("linux") else set()
    os.killpg(p.pid, getattr(signal, signame)) if signame == "SIGINT" else p.kill()
    _, err = p.communicate(timeout=60)
    if signame == "SIGINT":
        assert p.returncode == 130
        assert err.strip().splitlines() == [
            "Error: interrupted (a sweep keeps its finished parts: complete it with --resume)"]
    else:
        assert p.returncode == -signal.SIGKILL
        deadline = time.monotonic() + 10
        while any(_running(c) for c in below) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [c for c in below if _running(c)], "orphaned worker processes"
    kept = {f.name: f.stat().st_mtime_ns for f in out.glob("cycle=hwfet/part-*.parquet")}
    assert 1 <= len(kept) < math.ceil(n / size)
    for f in out.glob("cycle=*/part-*.parquet"):  # every part left on disk is whole
        assert pq.read_table(f).num_rows == size
    res = subprocess.run(args[:-1] + ["--resume", "-q"], capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    assert {f.name: f.stat().st_mtime_ns for f in out.glob("cycle=hwfet/part-*.parquet") if f.name in kept} == kept
    assert not list(out.rglob(".*.tmp"))
    t = pq.read_table(out)
    pairs = list(zip(t["variant"].to_pylist(), t["cycle"].to_pylist()))
    assert len(pairs) == len(set(pairs)) == n * 2  # no duplicates, nothing lost
    assert t["error"].null_count == t.num_rows


# ----------------------------------------------------------------------------------- check for CI
# (the baseline's own tests are in tests/studies/test_baseline.py; these pin the exit codes and the JUnit
# report a CI system reads)


def _check_cli():
    from qsim.cli.sweep import baseline as baseline_cmd
    from qsim.cli.sweep import check as check_cmd

    g = QsimGroup("qsim")
    g.add_command(baseline_cmd)
    g.add_command(check_cmd)
    return g


def test_check_exit_codes_and_junit_for_ci(tmp_path):
    import shutil
    import xml.etree.ElementTree as ET

    from qsim.io.resources import data_dir
    from qsim.studies import baseline as bl

    g = _check_cli()
    car = tmp_path / "car.toml"
    shutil.copy(data_dir("vehicles") / "compact_bev.toml", car)
    b = tmp_path / "b.json"
    assert run(g, "baseline", car, BEV, "--cycles", "udds", "-o", b).exit_code == 0
    junit = tmp_path / "j.xml"
    res = run(g, "check", b, "--junit", junit, "--format", "json")
    assert res.exit_code == 0
    rep = json.loads(res.stdout)
    assert rep["passed"] is True and rep["n_entries"] == 2 and rep["n_moved"] == rep["n_errors"] == 0
    root = ET.parse(junit).getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("2", "0", "0")
    assert [c.get("name") for c in root.iter("testcase")] == ["udds", "udds"]
    assert not list(root.iter("failure")) and not list(root.iter("error"))
    # a vehicle that can no longer be run (its file is gone) fails the check with an <error> case
    car.unlink()
    res = run(g, "check", b, "--junit", junit)
    assert res.exit_code == bl.EXIT_MOVED and "1 of 2 runs within tolerance" in res.stdout
    root = ET.parse(junit).getroot()
    assert (root.get("failures"), root.get("errors")) == ("0", "1")
    assert "car.toml" in next(root.iter("error")).get("message")
    # bad options are errors of the check itself: exit 1, one line, the old report left alone
    before = junit.read_bytes()
    res = run(g, "check", b, "--rtol", "-1", "--junit", junit)
    assert res.exit_code == 2  # click's usage error for an out-of-range option
    res = run(g, "check", tmp_path / "missing.json", "--junit", junit)
    assert res.exit_code == 1 and res.stderr.startswith("Error: ") and len(res.stderr.strip().splitlines()) == 1
    assert junit.read_bytes() == before
