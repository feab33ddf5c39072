"""Sweep throughput and memory, with FASTSim measured in the same run.

The sweep: the battery-electric ``compact_bev`` (AC75 speed–torque motor map, Rint pack with
SOC-dependent OCV and resistance) over UDDS, varying the vehicle mass and the motor size together
(a grid of ``chassis.mass_kg`` × ``motor.peak_power_w``), so every variant has its own mass *and*
its own motor scaling and no stage's work is shared between variants.

Reported, for N = 1, 10, 100, 1 000, 10 000, 100 000 variants, in vehicle-seconds simulated per
wall-clock second per core (``N × 1369 s / wall``), medians of ``--repeats`` runs:

* ``sweep``: ``qsim.sweeps.sweep.run_sweep`` end to end on one core (``workers=1``, in-process): the
  plan (probe vehicles, verification), per-variant schema validation, the array passes and writing
  the Parquet dataset;
* ``chain``: the evaluation alone (``qsim.sweeps.groups.evaluate_group`` on the built group: the array
  passes, or with the compiled solver the compiled totals of :mod:`qsim.kernels.bev`), without the
  plan and the Parquet output;
* ``zip``: the same sweep zipped (every variant's vehicle built from the TOML dict), N = 1 000;
* ``pool``: all cores (``workers = os.cpu_count()``), N = 10 000, per core;
* ``series_hev``: the series hybrid with the thermostat strategy (``control.strategy =
  "thermostat"``) on the same kind of grid, N = 1 … 10 000, both columns; from
  ``qsim.kernels.choice.AUTO_MIN_INTERVALS_SERIES`` variant-intervals (with numba) the strategy runs
  compiled and the variants are stacked in array passes like the battery-electric ones;
* FASTSim 3.1.0 (``benchmarks/peer_fastsim.sweep_throughput``, Renault Zoe, mass and motor power
  ±20 %, no history, qsim's UDDS trace), 1 and 2 processes — skipped without fastsim;
* the ratio to FASTSim again with the two taking turns, each in a fresh process, for ``--rounds``
  rounds (N = 10 000; qsim's second sweep of its process, warm, and its first, which loads the
  compiled solver): the ratio per round sees the same minutes of the machine, whose speed drifts.

Peak memory of the 100 000-variant sweep: the maximum resident set size of a fresh process that
runs only that sweep (``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss``).

    python benchmarks/bench_sweep.py              # everything (a few minutes)
    python benchmarks/bench_sweep.py --quick      # N ≤ 10 000, no 100 000 memory run
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np

from qsim.kernels import allocator

VEHICLE = "compact_bev"
CYCLE = "udds"
SIZES = (1, 10, 100, 1_000, 10_000, 100_000)


#: Targets of issue 5 (§5): end-to-end sweep throughput per core, and the 100 000-variant peak memory.
TARGET_BEV = 5e6
ISSUE_FASTSIM_VPS = 28e3  # FASTSim 3.1.0, one process, as the issue measured it when it set TARGET_BEV
TARGET_SERIES = 1e6
TARGET_PEAK_MB = 4000.0


def grid_shape(n: int) -> tuple[int, int]:
    """Mass values × motor sizes with a product of exactly ``n`` (as square as possible)."""
    a = math.isqrt(n)
    while n % a:
        a -= 1
    return n // a, a


SERIES = "series_hev"
MASS_KG = {VEHICLE: (1300.0, 1800.0), SERIES: (1150.0, 1450.0)}


def spec_for(n: int, mode: str = "grid", vehicle: str = VEHICLE):
    """The benchmark sweep of ``n`` variants: mass × motor size; for the series hybrid also
    ``control.strategy = "thermostat"`` (its file's strategy is ECMS)."""
    from qsim.sweeps.spec import SweepSpec, parse_spec

    lo, hi = MASS_KG[vehicle]
    if mode == "zip":
        m = np.linspace(lo, hi, n)
        p = np.linspace(60e3, 120e3, n)[::-1]
    else:
        a, b = grid_shape(n)
        m = np.linspace(lo, hi, a)
        p = np.linspace(60e3, 120e3, b)
    params = (parse_spec("chassis.mass_kg", [float(x) for x in m]),
              parse_spec("motor.peak_power_w", [float(x) for x in p]))
    if vehicle == SERIES:
        params += (parse_spec("control.strategy", ["thermostat"]),)
    return SweepSpec(vehicle, (CYCLE,), params, mode=mode)


def time_sweep(n: int, repeats: int, mode: str = "grid", workers: int = 1, vehicle: str = VEHICLE) -> dict:
    from qsim.sweeps.sweep import run_sweep

    walls, cpus = [], []
    rep = None
    for _ in range(repeats):
        d = Path(tempfile.mkdtemp(prefix="qsim-bench-"))
        try:
            t0, c0 = time.perf_counter(), time.process_time()
            rep = run_sweep(spec_for(n, mode, vehicle), d / "r.parquet", workers=workers)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        finally:
            shutil.rmtree(d, ignore_errors=True)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    return {"n": n, "mode": mode, "workers": workers, "wall_s": wall, "cpu_s": cpu, "plan": rep.mode,
            "executor": rep.executor, "vehicle_s_per_s": n * 1369.0 / wall, "per_core": n * 1369.0 / wall / workers,
            "per_cpu_s": n * 1369.0 / cpu if workers == 1 else None, "solver": rep.battery_solver}


def time_chain(n: int, repeats: int, vehicle: str = VEHICLE) -> dict:
    from qsim.core.cycle import discretise
    from qsim.sweeps.groups import evaluate_group
    from qsim.sweeps.sweep import prepare

    _, cycles, _, codes, plan = prepare(spec_for(n, vehicle=vehicle))
    groups, _ = plan.build(codes)
    cyc = cycles[0]
    iv = discretise(cyc)
    walls, cpus = [], []
    from qsim.kernels import choice as kernels

    solver = kernels.for_sweep(n * iv.n, kernels.AUTO_MIN_INTERVALS_SERIES if vehicle == SERIES else None)
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        with kernels.using(solver):
            for g in groups:
                evaluate_group(g, cyc, iv)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    return {"n": n, "wall_s": wall, "vehicle_s_per_s": n * cyc.duration_s / wall,
            "per_cpu_s": n * cyc.duration_s / cpu, "groups": len(groups), "solver": solver}


def child_100k(out: str) -> None:
    """Run only the 100 000-variant sweep (for a clean peak-memory figure)."""
    from qsim.sweeps.sweep import run_sweep

    t0 = time.perf_counter()
    run_sweep(spec_for(100_000), Path(out) / "r.parquet", workers=1)
    print(json.dumps({"wall_s": time.perf_counter() - t0,
                      "self_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


def child_sweep(n: int) -> None:
    """Two ``n``-variant sweeps in this fresh process: the first pays the process's start-up (the
    compiled solver's loading), the second runs warm."""
    out = []
    for _ in range(2):
        d = Path(tempfile.mkdtemp(prefix="qsim-bench-"))
        try:
            from qsim.sweeps.sweep import run_sweep

            t0 = time.perf_counter()
            run_sweep(spec_for(n), d / "r.parquet", workers=1)
            out.append(n * 1369.0 / (time.perf_counter() - t0))
        finally:
            shutil.rmtree(d, ignore_errors=True)
    print(json.dumps(out))


def child_fastsim(n: int) -> None:
    r = fastsim(n, 1)
    print(json.dumps(None if r is None else r["per_core"]))


def taking_turns(rounds: int, n: int, fastsim_variants: int) -> dict | None:
    """qsim's ``n``-variant sweep and FASTSim's sweep, each in a fresh process, taking turns for
    ``rounds`` rounds: the ratio per round sees the same minutes of this (drifting) machine, and
    neither peer runs in a process the other has used (in one process FASTSim measured up to ~15 %
    slower after qsim's sweeps)."""
    rows = []
    for _ in range(rounds):
        q = subprocess.run([sys.executable, __file__, "--child-sweep", str(n)], capture_output=True, text=True, check=True)
        f = subprocess.run([sys.executable, __file__, "--child-fastsim", str(fastsim_variants)], capture_output=True,
                           text=True, check=True)
        cold, warm = json.loads(q.stdout.strip().splitlines()[-1])
        fs = json.loads(f.stdout.strip().splitlines()[-1])
        if fs is None:
            return None
        rows.append({"cold": cold, "warm": warm, "fastsim": fs})
    med = {k: statistics.median(r[k] for r in rows) for k in ("cold", "warm", "fastsim")}
    med["ratio_warm"] = statistics.median(r["warm"] / r["fastsim"] for r in rows)
    med["ratio_cold"] = statistics.median(r["cold"] / r["fastsim"] for r in rows)
    return {"rounds": rows, "median": med}


def memory_100k() -> dict:
    d = tempfile.mkdtemp(prefix="qsim-bench-")
    try:
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        p = subprocess.run([sys.executable, __file__, "--child-100k", d], capture_output=True, text=True, check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        info = json.loads(p.stdout.strip().splitlines()[-1])
        info["children_maxrss_mb"] = max(before, after) / 1024
        info["vehicle_s_per_s"] = 100_000 * 1369.0 / info["wall_s"]
        return info
    finally:
        shutil.rmtree(d, ignore_errors=True)


def fastsim(n: int, processes: int) -> dict | None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import peer_fastsim as pf
    except ImportError:
        return None
    if not pf.available():
        return None
    from qsim.core.cycle import load_cycle

    c = load_cycle(CYCLE)
    r = pf.sweep_throughput("zoe", n_variants=n, processes=processes, time_s=c.time_s, speed_mps=c.speed_mps)
    r["per_core"] = r["vehicle_seconds_per_s"] / processes
    return r


def main(argv=None) -> int:
    allocator.tune()  # the heap settings the qsim command runs with (qsim.kernels.allocator), child processes too
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N ≤ 10 000 and no 100 000-variant memory run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fastsim-variants", type=int, default=100)
    ap.add_argument("--json", help="write the measurements to this file")
    ap.add_argument("--rounds", type=int, default=5,
                    help="rounds of the N = 10 000 sweep and FASTSim taking turns in fresh processes (0: skip)")
    ap.add_argument("--child-100k", help=argparse.SUPPRESS)
    ap.add_argument("--child-sweep", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--child-fastsim", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child_100k:
        child_100k(a.child_100k)
        return 0
    if a.child_sweep:
        child_sweep(a.child_sweep)
        return 0
    if a.child_fastsim:
        child_fastsim(a.child_fastsim)
        return 0
    import qsim

    sizes = [n for n in SIZES if not (a.quick and n > 10_000)]
    cores = os.cpu_count() or 1
    from qsim.kernels import choice as kernels

    print(f"qsim {qsim.__version__}, numpy {np.__version__}, {cores} cores; {VEHICLE} over {CYCLE} (1369 s), "
          f"mass × motor size grid")
    print(f"battery solver: QSIM_KERNELS={kernels.mode()} (auto: the array solver below "
          f"{kernels.AUTO_MIN_INTERVALS:,} variant-intervals per sweep, compiled above when numba is installed; "
          f"the chain column follows the same rule as a sweep of that size)")
    time_sweep(10, 1)  # warm-up: imports, map caches
    report: dict = {"sizes": {}, "cores": cores}
    fs1 = fastsim(a.fastsim_variants, 1)
    fs2 = fastsim(a.fastsim_variants, 2) if fs1 else None
    fs_core = fs1["per_core"] if fs1 else None
    print("(M/s: million vehicle-seconds per second of wall time on one core; in brackets per CPU-second"
          " of the process, which excludes time lost to other processes on a shared machine)")
    print(f"\n{'N':>7} {'sweep wall s':>12} {'sweep M/s':>16} {'chain M/s':>16} {'plan':>6} {'solver':>8}"
          + ("  ×FASTSim" if fs_core else ""))
    for n in sizes:
        reps = 1 if n >= 100_000 else a.repeats
        s = time_sweep(n, reps)
        c = time_chain(n, reps)
        report["sizes"][n] = {"sweep": s, "chain": c}
        ratio = f"  {s['per_core'] / fs_core:8.0f}" if fs_core else ""
        print(f"{n:>7} {s['wall_s']:12.3f} {s['per_core'] / 1e6:7.3f} ({s['per_cpu_s'] / 1e6:6.3f}) "
              f"{c['vehicle_s_per_s'] / 1e6:7.3f} ({c['per_cpu_s'] / 1e6:6.3f}) {s['plan']:>6} {c['solver']:>8}{ratio}")
    best_bev = max(v["sweep"]["per_core"] for v in report["sizes"].values())
    best_chain = max(v["chain"]["vehicle_s_per_s"] for v in report["sizes"].values())
    print(f"target ≥ {TARGET_BEV / 1e6:.0f} M vehicle-s/s per core (battery-electric sweep, end to end): "
          f"best {best_bev / 1e6:.2f} M, {'met' if best_bev >= TARGET_BEV else 'NOT met'} "
          f"(evaluation alone: best {best_chain / 1e6:.2f} M)")
    if fs_core:  # the machine's speed drifts: the target read as the ratio to FASTSim in this run
        need = TARGET_BEV / ISSUE_FASTSIM_VPS
        print(f"  as a ratio (FASTSim {ISSUE_FASTSIM_VPS / 1e3:.0f} k vehicle-s/s when the target was set: "
              f"≥ {need:.0f}× needed) {best_bev / fs_core:.0f}×, {'met' if best_bev / fs_core >= need else 'NOT met'}")
    if fs_core and a.rounds > 0:
        t = taking_turns(a.rounds, 10_000, a.fastsim_variants)
        report["taking_turns"] = t
        md = t["median"]
        need = TARGET_BEV / ISSUE_FASTSIM_VPS
        print(f"  N = 10 000 and FASTSim taking turns in fresh processes, {a.rounds} rounds (medians): qsim "
              f"{md['warm'] / 1e6:.2f} M warm, {md['cold'] / 1e6:.2f} M as a fresh process's first sweep (the "
              f"compiled solver loading), FASTSim {md['fastsim'] / 1e3:.1f} k: {md['ratio_warm']:.0f}× warm "
              f"({md['ratio_cold']:.0f}× first sweep), {'met' if md['ratio_warm'] >= need else 'NOT met'}")
    z = time_sweep(1000, a.repeats, mode="zip")
    report["zip_1000"] = z
    print(f"\nzip (each variant built from the file), N = 1000: {z['per_core'] / 1e6:.3f} M vehicle-s/s per core")
    if cores > 1:
        p = time_sweep(10_000, 1, workers=cores)
        report["pool_10000"] = p
        print(f"process pool, {cores} workers, N = 10000: {p['vehicle_s_per_s'] / 1e6:.3f} M vehicle-s/s total, "
              f"{p['per_core'] / 1e6:.3f} M per core")
    print(f"\n{SERIES}, thermostat strategy, the same mass × motor size grid (compiled above "
          f"{kernels.AUTO_MIN_INTERVALS_SERIES:,} variant-intervals)")
    print(f"{'N':>7} {'sweep wall s':>12} {'sweep M/s':>16} {'chain M/s':>16} {'plan':>6} {'solver':>8}")
    report["series_hev"] = {}
    for n in [n for n in sizes if n <= 10_000]:
        s = time_sweep(n, a.repeats, vehicle=SERIES)
        c = time_chain(n, a.repeats, vehicle=SERIES)
        report["series_hev"][n] = {"sweep": s, "chain": c}
        print(f"{n:>7} {s['wall_s']:12.3f} {s['per_core'] / 1e6:7.3f} ({s['per_cpu_s'] / 1e6:6.3f}) "
              f"{c['vehicle_s_per_s'] / 1e6:7.3f} ({c['per_cpu_s'] / 1e6:6.3f}) {s['plan']:>6} {c['solver']:>8}")
    best_series = max(v["sweep"]["per_core"] for v in report["series_hev"].values())
    print(f"target ≥ {TARGET_SERIES / 1e6:.0f} M vehicle-s/s per core (series hybrid, thermostat, end to end): "
          f"best {best_series / 1e6:.2f} M, {'met' if best_series >= TARGET_SERIES else 'NOT met'}")
    if not a.quick:
        m = memory_100k()
        report["memory_100k"] = m
        print(f"\n100 000-variant sweep in a fresh process: peak RSS {m['self_maxrss_mb']:.0f} MB, "
              f"wall {m['wall_s']:.1f} s ({m['vehicle_s_per_s'] / 1e6:.3f} M vehicle-s/s); target ≤ "
              f"{TARGET_PEAK_MB / 1000:.0f} GB: {'met' if m['self_maxrss_mb'] <= TARGET_PEAK_MB else 'NOT met'}")
    if fs1:
        report["fastsim"] = {"1": fs1, "2": fs2}
        print(f"\nFASTSim {fs1['fastsim_version']} (zoe, {fs1['n_variants']} variants, no history): "
              f"{fs1['vehicle_seconds_per_s']:,.0f} vehicle-s/s with 1 process, "
              f"{fs2['vehicle_seconds_per_s']:,.0f} with 2 ({fs2['per_core']:,.0f} per core)")
        best = max(v["sweep"]["per_core"] for v in report["sizes"].values())
        print(f"qsim / FASTSim per core: {best / fs1['per_core']:,.0f}× (best sweep size), "
              f"{report['sizes'][sizes[0]]['sweep']['per_core'] / fs1['per_core']:,.1f}× at N = {sizes[0]}")
    else:
        print("\nFASTSim not installed: peer comparison skipped (pip install 'qsim-vehicle[bench]')")
    if a.json:
        Path(a.json).write_text(json.dumps(report, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
