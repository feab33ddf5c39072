"""Core speed: one cycle run in-process, and `qsim run` from a cold start, with FASTSim in the same run.

    python -m benchmarks.bench_core [--cycle udds] [--repeats 200]

In-process timing covers `qsim.simulate(vehicle, cycle)` with the vehicle and cycle already loaded
(discretisation, chain, audit; the summary dict is built too) — the same scope as FASTSim's
`SimDrive.run()` timed by `benchmarks.peer_fastsim.time_runs`. FASTSim 3 runs its bundled Renault
Zoe (battery-electric) and Ford Fusion (conventional) on the same trace. Cold start is the wall time
of a fresh `python -m qsim run ...` process, table and JSON output. Medians are reported.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import qsim  # noqa: E402
from benchmarks import peer_fastsim  # noqa: E402


def time_qsim(vehicle: str, cycle: str, repeats: int, solver: str = "numpy") -> dict:
    """Median of ``repeats`` runs with the battery solver ``solver`` (``QSIM_KERNELS``)."""
    old = os.environ.get("QSIM_KERNELS")
    os.environ["QSIM_KERNELS"] = solver
    try:
        veh = qsim.load_vehicle(vehicle)
        cyc = qsim.load_cycle(cycle)
        for _ in range(5):
            qsim.simulate(veh, cyc).summary()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            qsim.simulate(veh, cyc).summary()
            times.append(time.perf_counter() - t0)
    finally:
        if old is None:
            os.environ.pop("QSIM_KERNELS")
        else:
            os.environ["QSIM_KERNELS"] = old
    return {"median_s": statistics.median(times), "min_s": min(times)}


def cold_start(args: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "qsim", *args], check=True, capture_output=True, cwd=ROOT)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--cold-repeats", type=int, default=9)
    args = ap.parse_args(argv)
    cyc = qsim.load_cycle(args.cycle)
    rows = []
    pairs = [("compact_bev", "zoe"), ("bolt_ev_coastdown", "zoe"), ("midsize_conventional", "fusion")]
    fs = {}
    if peer_fastsim.available():
        for name in {"zoe", "fusion"}:
            fs[name] = peer_fastsim.time_runs(name, cyc.time_s, cyc.speed_mps, repeats=30)["median_s"]
    from qsim import kernels

    compiled = kernels.available()
    for ours, peer in pairs:
        q = time_qsim(ours, args.cycle, args.repeats, "numpy")["median_s"]
        qc = time_qsim(ours, args.cycle, args.repeats, "numba")["median_s"] if compiled else None
        p = fs.get(peer)
        rows.append((ours, q, qc, peer, p))
    print(f"One {args.cycle} run in-process (median of {args.repeats}; FASTSim {peer_fastsim.fastsim_version()}, "
          f"median of 30). qsim with the array battery solver (the default) and the compiled one "
          f"(QSIM_KERNELS=numba, needs qsim[fast]; the conventional car has no traction battery):")
    print(f"{'qsim vehicle':24s} {'array ms':>9s} {'compiled ms':>12s}   {'FASTSim vehicle':16s} {'FASTSim ms':>10s} "
          f"{'ratio':>7s}")
    for ours, q, qc, peer, p in rows:
        best = min(q, qc) if qc else q
        ratio = f"{p / best:7.1f}x" if p else "      -"
        pm = f"{p * 1e3:10.2f}" if p else "         -"
        qcs = f"{qc * 1e3:12.3f}" if qc else "           -"
        print(f"{ours:24s} {q * 1e3:9.3f} {qcs}   {peer:16s} {pm} {ratio}")
    print()
    print(f"`qsim run` cold start, wall time (median of {args.cold_repeats}):")
    for fmt in ("table", "json"):
        t = cold_start(["run", "compact_bev", args.cycle, "--format", fmt], args.cold_repeats)
        print(f"  compact_bev {args.cycle} --format {fmt:5s}: {t:.3f} s")
    base = cold_start(["--version"], args.cold_repeats)
    print(f"  (qsim --version: {base:.3f} s; python -c pass: "
          f"{statistics.median([_py_start() for _ in range(args.cold_repeats)]):.3f} s)")
    mods = subprocess.run([sys.executable, "-c", "import sys, qsim.cli; from qsim import simulate;"
                           "print(int('pandas' in sys.modules), int('scipy' in sys.modules))"],
                          capture_output=True, text=True, cwd=ROOT).stdout.split()
    print(f"  run path imports pandas: {bool(int(mods[0]))}, scipy: {bool(int(mods[1]))}")
    return 0


def _py_start() -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    return time.perf_counter() - t0


if __name__ == "__main__":
    raise SystemExit(main())
