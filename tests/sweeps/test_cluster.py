"""Sweeps on a real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes on
localhost (not a LocalCluster), the workers writing their own parts to a ``file://`` URL and to an
S3 API served on 127.0.0.1 (moto in server mode) through fsspec; one worker killed mid-sweep; and
``--resume`` from a listing of the output location.

Every check that a sweep "completed" is that each (variant, cycle) row is there exactly once and
that its numbers are those of the in-process executor (or of single runs).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.sweep import sweep as sweep_cmd
from qsim.sweeps.dataset import read_results
from qsim.sweeps.spec import SweepSpec, parse_set
from qsim.sweeps.sweep import run_sweep

distributed = pytest.importorskip("distributed")

BEV = "compact_bev"


@pytest.fixture
def cli():
    g = QsimGroup("qsim")
    g.add_command(sweep_cmd)
    return g


def run(cli, *args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_cli() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "dask"]


def _spawn(args: list[str], log: Path) -> subprocess.Popen:
    fh = open(log, "wb")  # noqa: SIM115 (closed when the process is reaped, in the fixture)
    env = dict(os.environ, PYTHONWARNINGS="ignore", DASK_DISTRIBUTED__WORKER__DAEMON="False")
    return subprocess.Popen(args, stdout=fh, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)


class Cluster:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        port = _free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        self.scheduler = _spawn([*_dask_cli(), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                 "--no-dashboard"], tmp / "scheduler.log")
        # --no-nanny: a worker is one process, so killing it kills the worker (a nanny would restart it)
        self.workers = [_spawn([*_dask_cli(), "worker", self.address, "--nthreads", "1", "--no-nanny",
                                "--no-dashboard", "--name", f"w{i}", "--local-directory", str(tmp / f"w{i}")],
                               tmp / f"worker{i}.log") for i in range(2)]
        self.wait_for(2)

    def wait_for(self, n: int, timeout_s: float = 60.0) -> None:
        from distributed import Client

        t0 = time.monotonic()
        while True:
            try:
                with Client(self.address, timeout="5s") as c:
                    c.wait_for_workers(n, timeout=max(1.0, timeout_s - (time.monotonic() - t0)))
                return
            except (OSError, TimeoutError):
                if time.monotonic() - t0 > timeout_s:
                    logs = "\n".join(p.name + ":\n" + p.read_text(errors="replace")[-2000:]
                                     for p in sorted(self.tmp.glob("*.log")))
                    raise RuntimeError(f"the dask cluster did not start:\n{logs}") from None
                time.sleep(0.5)

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            _stop(p)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("dask"))
    yield c
    c.close()


def _spec(*sets: str, cycles=("udds",), **kw) -> SweepSpec:
    return SweepSpec(vehicle=BEV, cycles=cycles, params=tuple(parse_set(s) for s in sets), **kw)


def _rows(table) -> list[tuple[int, str]]:
    return list(zip(table["variant"].to_pylist(), table["cycle"].to_pylist()))


def _exactly_once(table, n: int, cycles) -> None:
    rows = _rows(table)
    assert len(rows) == len(set(rows)) == n * len(cycles)
    assert set(rows) == {(v, c) for v in range(n) for c in cycles}


def _same_numbers(a, b) -> None:
    """Two datasets' rows (sorted alike by read_results) give the same numbers (the in-process
    executor's are the reference: a block is the same code wherever it runs)."""
    da, db = a.to_pandas(), b.to_pandas()
    num = [c for c in da.columns if da[c].dtype.kind in "fi"]
    np.testing.assert_allclose(db[num].to_numpy(float), da[num].to_numpy(float), rtol=1e-12, atol=0)


def test_file_url_output_on_the_cluster_equals_in_process(cluster, tmp_path):
    spec = _spec("chassis.mass_kg=1300:1600:100", "motor.peak_power_w=60000,90000", cycles=("udds", "hwfet"))
    url = (tmp_path / "c.parquet").as_uri()  # file:///…
    rep = run_sweep(spec, url, scheduler=cluster.address, part_size=2)
    assert rep.executor == f"dask {cluster.address}" and rep.n_run == 8
    assert sorted(p.name for p in (tmp_path / "c.parquet").iterdir()) == ["_sweep.json", "cycle=hwfet", "cycle=udds"]
    local = run_sweep(spec, tmp_path / "l", workers=1, part_size=2)
    assert local.n_run == 8
    t, manifest = read_results(url)
    _exactly_once(t, 8, ("udds", "hwfet"))
    _same_numbers(read_results(tmp_path / "l")[0], t)
    assert manifest["n_variants"] == 8


def test_map_files_travel_with_the_plan(cluster, tmp_path, monkeypatch):
    """A vehicle with its own motor map, every variant built on the workers (a sampled key): the
    map file is moved away from its path once the client has read it into the plan, so a worker
    that read the path would fail; the workers build from the plan's copy."""
    src = Path(qsim.__file__).resolve().parents[1]
    mine = tmp_path / "mine"
    mine.mkdir()
    toml = (src / "vehicles" / f"{BEV}.toml").read_text()
    import tomllib

    raw = tomllib.loads(toml)
    map_name = raw["motor"]["efficiency_map"]
    shutil.copy(src / "maps" / f"{map_name}.csv", mine / "my_motor.csv")
    (mine / "car.toml").write_text(toml.replace(f'"{map_name}"', '"my_motor.csv"'))
    spec = SweepSpec(vehicle=str(mine / "car.toml"), cycles=("udds",),
                     params=(parse_set("road_load.drag_coefficient=normal(0.28,0.01)"),), mode="sample", samples=6)
    from qsim.sweeps import sweep as sweep_mod

    real = sweep_mod.collect

    def collect_then_hide(*a, **k):  # the bundle is read, then the file is gone from its path
        bundle = real(*a, **k)
        (mine / "my_motor.csv").rename(mine / "hidden.csv")
        return bundle

    monkeypatch.setattr(sweep_mod, "collect", collect_then_hide)
    rep = run_sweep(spec, tmp_path / "m", scheduler=cluster.address, part_size=2)
    t, _ = read_results(tmp_path / "m")
    assert rep.n_failed == 0 and t["error"].null_count == 6
    (mine / "hidden.csv").rename(mine / "my_motor.csv")
    first = t.to_pylist()[0]
    want = qsim.simulate(qsim.load_vehicle(str(mine / "car.toml"),
                                           {"road_load.drag_coefficient": first["road_load.drag_coefficient"]}),
                         "udds").summary()
    assert first["battery_j"] == pytest.approx(want["battery_j"], rel=1e-12)


# --------------------------------------------------------------------------- S3 (moto server)


@pytest.fixture(scope="module")
def s3(tmp_path_factory):
    pytest.importorskip("s3fs")
    pytest.importorskip("moto.server")
    port = _free_port()
    log = tmp_path_factory.mktemp("moto") / "moto.log"
    proc = _spawn([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)], log)
    endpoint = f"http://127.0.0.1:{port}"
    opts = {"key": "testing", "secret": "testing", "endpoint_url": endpoint,
            "client_kwargs": {"region_name": "us-east-1"}}
    import boto3
    import s3fs

    t0 = time.monotonic()
    while True:
        try:
            boto3.client("s3", endpoint_url=endpoint, aws_access_key_id="testing", aws_secret_access_key="testing",
                         region_name="us-east-1").create_bucket(Bucket="qsim-test")
            fs = s3fs.S3FileSystem(**opts, skip_instance_cache=True)
            break
        except Exception:  # noqa: BLE001 - not up yet (connection refused, or its HTTP error)
            if time.monotonic() - t0 > 30 or proc.poll() is not None:
                _stop(proc)
                raise RuntimeError("moto server did not start: " + log.read_text(errors="replace")[-2000:]) from None
            time.sleep(0.3)
    yield opts, fs
    _stop(proc)


def test_s3_output_and_resume_from_its_listing(cluster, s3, cli, tmp_path):
    opts, fs = s3
    url = "s3://qsim-test/sweeps/mass_power.parquet"
    args = ["sweep", BEV, "udds", "hwfet", "--set", "chassis.mass_kg=1300:1700:100",
            "--set", "motor.peak_power_w=60000,90000", "-o", url, "--scheduler", cluster.address, "-q", "--part-size", "2",
            *[a for k, v in (("key", "testing"), ("secret", "testing"), ("endpoint_url", opts["endpoint_url"]),
                             ("client_kwargs", '{"region_name": "us-east-1"}')) for a in ("--storage-option", f"{k}={v}")]]
    import json

    def go(*extra):
        res = run(cli, *args, *extra)
        assert res.exit_code == 0, res.output
        return res
    go()
    fs.invalidate_cache()
    parts = sorted(fs.find("qsim-test/sweeps/mass_power.parquet"))
    assert len(parts) == 1 + 2 * 5  # the manifest and a part per block and cycle
    t, _ = read_results(url, opts)
    _exactly_once(t, 10, ("udds", "hwfet"))
    run_sweep(_spec("chassis.mass_kg=1300:1700:100", "motor.peak_power_w=60000,90000",
                            cycles=("udds", "hwfet")), tmp_path / "l", workers=1, part_size=2)
    _same_numbers(read_results(tmp_path / "l")[0], t)
    # two blocks lose a part (one of their cycles'): --resume lists the location and runs those two
    gone = [p for p in parts if "cycle=hwfet/part-000000000" in p or "cycle=udds/part-000000004" in p]
    assert len(gone) == 2
    for p in gone:
        fs.rm_file(p)
    kept = {p: fs.info(p)["LastModified"] for p in parts if p not in gone and p.endswith(".parquet")}
    res = run(cli, *args, "--resume")
    assert res.exit_code == 0, res.output
    fs.invalidate_cache()
    assert sorted(fs.find("qsim-test/sweeps/mass_power.parquet")) == parts
    assert {p: fs.info(p)["LastModified"] for p in kept if "part-000000000" not in p and "part-000000004" not in p} \
        == {p: m for p, m in kept.items() if "part-000000000" not in p and "part-000000004" not in p}
    t2, _ = read_results(url, opts)
    _exactly_once(t2, 10, ("udds", "hwfet"))
    _same_numbers(t, t2)
    res = run(cli, *args)  # without --resume an existing output is refused, as a local folder is
    assert res.exit_code == 1 and res.stderr.startswith("Error: ") and "already exists" in res.stderr
    assert json.loads(fs.cat_file("qsim-test/sweeps/mass_power.parquet/_sweep.json"))["n_variants"] == 10


# --------------------------------------------------------------------------- a worker killed


def test_a_worker_killed_mid_sweep_leaves_every_row_exactly_once(cluster, tmp_path):
    """Kill one of the two workers (SIGKILL) once a few parts are written: the scheduler runs its
    blocks on the other; the sweep completes and every row is there once (run last: it costs the
    cluster a worker)."""
    n, size = 600, 10
    spec = _spec("chassis.mass_kg=1200:1790:10", "motor.peak_power_w=60000:105000:5000", cycles=("udds", "us06"))
    assert spec.n_variants() == n
    out = tmp_path / "k.parquet"
    result: dict = {}

    def sweep():
        try:
            result["rep"] = run_sweep(spec, out.as_uri(), scheduler=cluster.address, part_size=size,
                                      build_each=True)
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            result["error"] = exc

    th = threading.Thread(target=sweep)
    th.start()
    t0 = time.monotonic()
    while len(list(out.glob("cycle=us06/part-*.parquet"))) < 3 and time.monotonic() - t0 < 120 and th.is_alive():
        time.sleep(0.02)
    victim = cluster.workers[0]
    os.kill(victim.pid, signal.SIGKILL)
    at_kill = len(list(out.glob("cycle=us06/part-*.parquet")))
    victim.wait(10)
    th.join(240)
    assert not th.is_alive() and "error" not in result, result.get("error")
    assert 3 <= at_kill < n // size  # killed mid-sweep
    assert result["rep"].n_run == n
    t, _ = read_results(out)
    _exactly_once(t, n, ("udds", "us06"))
    assert t["error"].null_count == 2 * n
    row = t.to_pylist()[2 * 345]  # variant 345, udds: mass 1200 + 10·34, power 60000 + 5000·5
    assert (row["variant"], row["cycle"]) == (345, "udds")
    want = qsim.simulate(qsim.load_vehicle(BEV, {"chassis.mass_kg": 1540, "motor.peak_power_w": 85000}),
                         "udds").summary()
    assert (row["chassis.mass_kg"], row["motor.peak_power_w"]) == (1540, 85000)
    assert row["battery_j"] == pytest.approx(want["battery_j"], rel=1e-12)
