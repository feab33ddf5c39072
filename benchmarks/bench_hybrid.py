"""Series-hybrid speed: every supervisory strategy on one cycle in-process, FASTSim's Prius in the same run.

    python -m benchmarks.bench_hybrid [--cycle udds] [--repeats 100] [--dp-repeats 5]

In-process timing covers `qsim.simulate(vehicle, cycle, strategy=...)` with the vehicle and cycle
already loaded, and the summary built (the scope of `benchmarks/bench_core.py`): the wheel side, the
strategy (ECMS including its equivalence-factor search), the genset and battery on the schedule, the
audit and the CS correction. Targets (issue 3): thermostat, power follower and ECMS ≤ 5 ms per
UDDS; DP with a 500-point SOC grid ≤ 2 s. Also reported: ECMS with its SOC penalty (a time loop),
the rule strategies with the initial-SOC iteration, and DP with a start penalty and a minimum on
time (engine state in the DP state). FASTSim 3 runs its bundled 2016 Toyota Prius (a power-split
hybrid, re-run by FASTSim until SOC balance) on the same trace, timed by
`benchmarks.peer_fastsim.time_runs` (one `SimDrive.run()`). Medians are reported; the load average
is printed because the figures scale with a busy machine.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import qsim
from benchmarks import peer_fastsim
from qsim.kernels import allocator


def median_run(veh, cyc, strategy: str, repeats: int, warmup: int = 2) -> dict:
    for _ in range(warmup):
        qsim.simulate(veh, cyc, strategy=strategy).summary()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        s = qsim.simulate(veh, cyc, strategy=strategy).summary()
        times.append(time.perf_counter() - t0)
    return {"median_s": statistics.median(times), "min_s": min(times), "summary": s}


def main(argv=None) -> int:
    allocator.tune()  # the heap settings the qsim command runs with (qsim.kernels.allocator)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--vehicle", default="series_hev")
    ap.add_argument("--repeats", type=int, default=100)
    ap.add_argument("--dp-repeats", type=int, default=5)
    args = ap.parse_args(argv)
    cyc = qsim.load_cycle(args.cycle)
    base = qsim.load_vehicle(args.vehicle)
    iterated = qsim.load_vehicle(base, {"control.soc_iteration": True})
    penalised = qsim.load_vehicle(base, {"control.ecms.soc_penalty": 1.0})
    starts = qsim.load_vehicle(base, {"genset.start_fuel_g": 0.6, "genset.min_on_time_s": 3.0})
    grid = base.control.dp.soc_grid_points
    rows = [
        ("thermostat", base, "thermostat", args.repeats, 5e-3),
        ("power_follower", base, "power_follower", args.repeats, 5e-3),
        ("ecms (s found by root finding)", base, "ecms", args.repeats, 5e-3),
        ("ecms + SOC penalty", penalised, "ecms", max(3, args.repeats // 20), None),
        ("thermostat + SOC iteration", iterated, "thermostat", max(3, args.repeats // 10), None),
        ("power_follower + SOC iteration", iterated, "power_follower", max(3, args.repeats // 10), None),
        (f"dp, {grid}-point SOC grid", base, "dp", args.dp_repeats, 2.0),
        (f"dp, {grid} points + engine state (start 0.6 g, min on 3 s)", starts, "dp", max(1, args.dp_repeats // 2),
         None),
    ]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"qsim {qsim.__version__}: {args.vehicle} on {args.cycle} ({cyc.duration_s:.0f} s), in-process, "
          f"load average {load:.1f} on {os.cpu_count()} CPUs")
    print(f"{'strategy':58s} {'median ms':>10s} {'min ms':>9s} {'target':>8s} {'fuel cs L/100km':>16s} "
          f"{'ΔSOC':>8s} {'starts':>6s}")
    for label, veh, strat, n, target in rows:
        r = median_run(veh, cyc, strat, n, warmup=1 if strat == "dp" else 2)
        s = r["summary"]
        tgt = "-" if target is None else (f"{target * 1e3:.0f} ms" if target < 1 else f"{target:.0f} s")
        ok = "" if target is None else (" ok" if r["median_s"] <= target else " SLOW")
        print(f"{label:58s} {r['median_s'] * 1e3:10.2f} {r['min_s'] * 1e3:9.2f} {tgt:>8s} "
              f"{s['fuel_cs_corrected_l_per_100km']:16.3f} {s['delta_soc']:+8.4f} {s['engine_starts']:6d}{ok}")
    # for scale: the core electric chain on the same cycle (the series chain's wheel side + battery)
    bev = qsim.load_vehicle("compact_bev")
    ref = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        qsim.simulate(bev, cyc).summary()
        ref.append(time.perf_counter() - t0)
    print(f"{'(for scale: compact_bev, core electric chain)':58s} {statistics.median(ref) * 1e3:10.2f} "
          f"{min(ref) * 1e3:9.2f}")
    if peer_fastsim.available():
        f = peer_fastsim.time_runs("prius", cyc.time_s, cyc.speed_mps, repeats=30)
        label = f"FASTSim {peer_fastsim.fastsim_version()} 2016 Prius (power-split HEV), SimDrive.run()"
        print(f"{label:58s} "
              f"{f['median_s'] * 1e3:10.2f} {f['min_s'] * 1e3:9.2f}")
    else:
        print("FASTSim not installed (pip install '.[bench]'): no peer figure")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
