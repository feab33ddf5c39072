"""Sweep throughput on a real Dask cluster of local workers, against a single process.

The sweep: ``compact_bev`` over UDDS on a grid of ``chassis.mass_kg`` × ``motor.peak_power_w``
(every variant its own mass and motor scaling, as in ``bench_sweep.py``), N variants (default 10⁶:
1 000 × 1 000). Two runs, one after the other:

* ``cluster``: a ``dask scheduler`` and ``--workers`` ``dask worker --nthreads 1`` processes on
  127.0.0.1 (as in ``tests/sweeps/test_cluster.py``), the workers writing their parts to a local
  folder; ``qsim sweep … --scheduler tcp://…`` semantics (:func:`qsim.sweeps.sweep.run_sweep`);
* ``single``: the same sweep in one process (``workers=1``, in-process), ``--single-n`` variants
  (default: the same N).

Reported: wall time, million vehicle-seconds simulated per second (``N × 1369 s / wall``), that
figure per worker core, and per CPU-second of the workers (``/proc/<pid>/stat`` user + system time:
on a shared machine the wall-clock figures move with the other users' load, the CPU-time ones much
less). The client's own CPU time (plan, manifest, bookkeeping) is printed separately.

    python benchmarks/bench_cluster.py                     # 10⁶ variants (several minutes on 2 cores)
    python benchmarks/bench_cluster.py -n 20000 --single-n 20000
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a live process (Linux)."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _spec(n: int):
    from qsim.sweeps.spec import SweepSpec, parse_set

    side = round(n ** 0.5)
    if side * side != n:
        raise SystemExit(f"-n must be a square (a side × side grid), got {n}")
    sets = (f"chassis.mass_kg=1000:{1000 + side - 1}:1", f"motor.peak_power_w=50000:{50000 + 100 * (side - 1)}:100")
    return SweepSpec(vehicle="compact_bev", cycles=("udds",), params=tuple(parse_set(s) for s in sets))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cluster_run(n: int, workers: int, out: Path, logs: Path) -> dict:
    from distributed import Client

    from qsim.sweeps.sweep import run_sweep

    dask = [str(Path(sys.executable).with_name("dask"))]
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=open(logs / "scheduler.log", "wb"), stderr=subprocess.STDOUT)]  # noqa: SIM115
    ws = [subprocess.Popen([*dask, "worker", addr, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                            "--local-directory", str(logs / f"w{i}")],
                           stdout=open(logs / f"worker{i}.log", "wb"),  # noqa: SIM115 (the process's log)
                           stderr=subprocess.STDOUT) for i in range(workers)]
    procs += ws
    try:
        t_start = time.monotonic()
        while True:
            try:
                with Client(addr, timeout="5s") as c:
                    c.wait_for_workers(workers, timeout=60)
                break
            except (OSError, TimeoutError):
                if time.monotonic() - t_start > 90:
                    raise
                time.sleep(0.5)
        cpu0 = [_cpu_s(w.pid) for w in ws]
        client0 = time.process_time()
        t0 = time.perf_counter()
        rep = run_sweep(_spec(n), out, scheduler=addr)
        wall = time.perf_counter() - t0
        cpu = sum(_cpu_s(w.pid) - c for w, c in zip(ws, cpu0))
        return {"n": n, "workers": workers, "wall_s": wall, "workers_cpu_s": cpu,
                "client_cpu_s": time.process_time() - client0, "rows": rep.n_run, "failed": rep.n_failed,
                "battery_solver": rep.battery_solver, "vehicles": rep.mode}
    finally:
        for p in reversed(procs):  # (the workers first)
            p.terminate()
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(20)


def single_run(n: int, out: Path) -> dict:
    """In a fresh process (its own numba start-up, as a worker has)."""
    res = subprocess.run([sys.executable, __file__, "--single-only", str(n), str(out)], capture_output=True,
                         text=True, check=True)
    return {"n": n, **json.loads(res.stdout.strip().splitlines()[-1])}


def _single_only(n: int, out: str) -> None:
    from qsim.sweeps.sweep import run_sweep

    t0, c0 = time.perf_counter(), time.process_time()
    r = run_sweep(_spec(n), out, workers=1)
    print(json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "rows": r.n_run,
                      "battery_solver": r.battery_solver, "executor": r.executor}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=1_000_000)
    ap.add_argument("--single-n", type=int)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--single-only", nargs=2, metavar=("N", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.single_only:
        _single_only(int(args.single_only[0]), args.single_only[1])
        return
    from qsim.core.cycle import load_cycle

    dur = load_cycle("udds").duration_s
    tmp = Path(tempfile.mkdtemp(prefix="qsim-bench-cluster-"))
    try:
        logs = tmp / "logs"
        logs.mkdir()
        c = cluster_run(args.n, args.workers, tmp / "cluster.parquet", logs)
        s = single_run(args.single_n or args.n, tmp / "single.parquet")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    def m(x: float) -> str:
        return f"{x / 1e6:.2f} M"

    vs_c, vs_s = c["n"] * dur, s["n"] * dur
    print(f"cluster ({c['workers']} dask workers, {c['n']:,} variants, solver {c['battery_solver']}, "
          f"vehicles {c['vehicles']}): {c['wall_s']:.1f} s wall, {m(vs_c / c['wall_s'])} vehicle-s/s, "
          f"{m(vs_c / c['wall_s'] / c['workers'])} per worker core, {m(vs_c / c['workers_cpu_s'])} per worker "
          f"CPU-second ({c['workers_cpu_s']:.1f} CPU-s in the workers, {c['client_cpu_s']:.1f} in the client)")
    print(f"single process ({s['n']:,} variants, solver {s['battery_solver']}): {s['wall_s']:.1f} s wall, "
          f"{m(vs_s / s['wall_s'])} vehicle-s/s, {m(vs_s / s['cpu_s'])} per CPU-second")
    print(f"per worker core / single process: {(vs_c / c['wall_s'] / c['workers']) / (vs_s / s['wall_s']):.2f} "
          f"(wall), {(vs_c / c['workers_cpu_s']) / (vs_s / s['cpu_s']):.2f} (CPU time)")
    print(json.dumps({"cluster": c, "single": s, "cycle_s": dur}))


if __name__ == "__main__":
    main()
