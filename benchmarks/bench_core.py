"""Core speed: one cycle run in-process, and `qsim run` from a cold start, with FASTSim in the same run.

    python -m benchmarks.bench_core [--cycle udds] [--repeats 200]

In-process timing covers `qsim.simulate(vehicle, cycle)` with the vehicle and cycle already loaded
(discretisation, chain, audit; the summary dict is built too) — the same scope as FASTSim's
`SimDrive.run()` timed by `benchmarks.peer_fastsim.time_runs` — array and compiled (`QSIM_KERNELS=numba`), and all
runs interleaved so that the medians and ratios see the same (drifting) machine. FASTSim 3 runs its bundled Renault
Zoe (battery-electric) and Ford Fusion (conventional) on the same trace. Cold start is the wall time
of a fresh `python -m qsim run ...` process (qsim's bytecode compiled first, as `pip install` does),
table and JSON output, taking turns with a fresh
`python -c "import numpy"` (the issue's yardstick for this machine: ~0.17 s) so that the target can
also be read against the machine's speed of the moment. Medians are reported.
"""

from __future__ import annotations

import argparse
import compileall
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import qsim
from benchmarks import peer_fastsim
from qsim.kernels import allocator


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


# the conventional car also with a shift schedule (its gear known before the run: one gear evaluated
# instead of five); illustrative manual-gearbox upshift speeds, 15 / 25 / 40 / 45 mph, in m/s
SCHEDULED = "midsize_conventional@shift"
FTP_MANUAL_UPSHIFTS_MPS = [15 * 0.44704, 25 * 0.44704, 40 * 0.44704, 45 * 0.44704]


def _vehicle(name: str):
    if name == SCHEDULED:
        return qsim.load_vehicle("midsize_conventional", {"gearbox.shift": "schedule",
                                                          "gearbox.upshift_speeds_mps": FTP_MANUAL_UPSHIFTS_MPS})
    return qsim.load_vehicle(name)


def interleaved(pairs, cycle: str, repeats: int, blocks: int = 30) -> dict:
    """Medians of qsim runs (array and, if numba is installed, compiled solvers) taken in
    ``blocks`` interleaved rounds — ``repeats // blocks`` runs per vehicle and solver each, the
    solvers alternating — so that both solvers see the same machine (this shared VM's speed drifts by
    up to 2× within seconds); FASTSim's runs (15 consecutive ones per peer vehicle right before and
    15 right after, its warm steady state: interleaved with qsim it measured ~30 % slower) bracket
    them."""
    from qsim.kernels import choice as kernels

    solvers = ["numpy", "numba"] if kernels.available() else ["numpy"]
    cyc = qsim.load_cycle(cycle)
    vehicles = {ours: _vehicle(ours) for ours, _ in pairs}
    peers = sorted({peer for _, peer in pairs}) if peer_fastsim.available() else []
    old = os.environ.get("QSIM_KERNELS")
    times: dict = {key: [] for key in [(o, m) for o in vehicles for m in solvers] + peers}
    try:
        for ours, veh in vehicles.items():  # warm-up: map caches, the compiled kernel
            for m in solvers:
                os.environ["QSIM_KERNELS"] = m
                for _ in range(5):
                    qsim.simulate(veh, cyc).summary()
        per = max(1, repeats // blocks)

        def fastsim_block() -> None:
            for peer in peers:
                r = peer_fastsim.time_runs(peer, cyc.time_s, cyc.speed_mps, repeats=15, warmup=2)
                times[peer].extend(r["times_s"])

        fastsim_block()
        for _ in range(blocks):
            for ours, veh in vehicles.items():
                for _ in range(per):
                    for m in solvers:
                        os.environ["QSIM_KERNELS"] = m
                        times[(ours, m)].append(_timed(lambda veh=veh: qsim.simulate(veh, cyc).summary()))
        fastsim_block()
    finally:
        if old is None:
            os.environ.pop("QSIM_KERNELS", None)
        else:
            os.environ["QSIM_KERNELS"] = old
    return {k: statistics.median(v) for k, v in times.items()}


def cold_starts(commands: dict[str, list[str]], repeats: int) -> dict[str, float]:
    """Median wall time of each command (a fresh process each time), the commands taking turns."""
    times: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(repeats):
        for key, cmd in commands.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
            times[key].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


AUTOMATIC = "camry_2018_at8"  # a torque-converter automatic with a shift map (issue 22)
TARGET_AUTOMATIC_RATIO = 2.0  # issue 22: an automatic's conventional run within 2× the manual car's time

TARGET_RUN_S = 1e-3  # issue 2 §9: one UDDS run in-process, battery-electric and conventional car
TARGET_COLD_S = 0.6  # issue 2 §9: `qsim run` to a table or JSON from a cold start
ISSUE_NUMPY_IMPORT_S = 0.17  # `import numpy` on this machine, as the issue quotes it beside that target
ISSUE_FASTSIM_S = {"zoe": 52e-3, "fusion": 16e-3}  # FASTSim 3.1.0 on this machine, as the issue quotes it


def main(argv=None) -> int:
    allocator.tune()  # the heap settings the qsim command runs with (qsim.kernels.allocator)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--cold-repeats", type=int, default=9)
    args = ap.parse_args(argv)
    pairs = [("compact_bev", "zoe"), ("bolt_ev_coastdown", "zoe"), ("midsize_conventional", "fusion"),
             (SCHEDULED, "fusion"), (AUTOMATIC, "fusion")]
    med = interleaved(pairs, args.cycle, args.repeats)
    print(f"One {args.cycle} run in-process: qsim with its array passes (the default) and compiled "
          f"(QSIM_KERNELS=numba, needs qsim-vehicle[fast]: the battery's SOC solver; the conventional car's min_fuel "
          f"gear choice, qsim.kernels.gear), "
          f"{args.repeats} runs each, interleaved; FASTSim {peer_fastsim.fastsim_version()}, 15 runs before and "
          f"15 after; medians:")
    print(f"{'qsim vehicle':28s} {'array ms':>9s} {'compiled ms':>12s}   {'FASTSim vehicle':16s} {'FASTSim ms':>10s} "
          f"{'ratio':>7s}")
    for ours, peer in pairs:
        q, qc, p = med[(ours, "numpy")], med.get((ours, "numba")), med.get(peer)
        best = min(q, qc) if qc else q
        ratio = f"{p / best:7.1f}x" if p else "      -"
        pm = f"{p * 1e3:10.2f}" if p else "         -"
        qcs = f"{qc * 1e3:12.3f}" if qc else "           -"
        print(f"{ours:28s} {q * 1e3:9.3f} {qcs}   {peer:16s} {pm} {ratio}")
    if args.cycle == "udds":  # the targets of issue 2 (§9): one UDDS run in-process, default solver
        # the machine's speed drifts (up to 2×): the issue measured FASTSim at about 52 ms (Zoe) and
        # 16 ms (Fusion), so the target is also read as the ratio to FASTSim in this same run
        for ours, peer in (("compact_bev", "zoe"), ("midsize_conventional", "fusion")):
            for solver, label in (("numpy", "array"), ("numba", "compiled")):
                q, p = med.get((ours, solver)), med.get(peer)
                if q is None:
                    continue
                line = (f"target ≤ {TARGET_RUN_S * 1e3:.0f} ms, {ours} ({label}): {q * 1e3:.3f} ms, "
                        f"{'met' if q <= TARGET_RUN_S else 'NOT met'}")
                if p:
                    need = ISSUE_FASTSIM_S[peer] / TARGET_RUN_S
                    line += (f"; as a ratio (FASTSim {peer} {ISSUE_FASTSIM_S[peer] * 1e3:.0f} ms when the target was "
                             f"set: ≥ {need:.0f}× needed) {p / q:.1f}×, {'met' if p / q >= need else 'NOT met'}")
                print(line)
    for solver, label in (("numpy", "array"), ("numba", "compiled")):  # issue 22: automatic against manual
        a, m = med.get((AUTOMATIC, solver)), med.get(("midsize_conventional", solver))
        if a is not None and m is not None:
            print(f"target automatic ≤ {TARGET_AUTOMATIC_RATIO:g}× the manual car ({label}): {AUTOMATIC} "
                  f"{a * 1e3:.3f} ms / midsize_conventional {m * 1e3:.3f} ms = {a / m:.2f}×, "
                  f"{'met' if a / m <= TARGET_AUTOMATIC_RATIO else 'NOT met'}")
    print()
    # what an installed qsim starts from: `pip install` compiles the package's bytecode. Python
    # writes it itself on a first import, but not with PYTHONDONTWRITEBYTECODE set (as in some CI
    # and sandbox shells), where every start would compile qsim's ~30 modules again (+80 ms here)
    compileall.compile_dir(ROOT / "qsim", quiet=1)
    dont = os.environ.get("PYTHONDONTWRITEBYTECODE")
    print(f"`qsim run` cold start, wall time (median of {args.cold_repeats}, the commands taking turns; qsim's "
          f"bytecode compiled first, as pip install does{'; PYTHONDONTWRITEBYTECODE is set here' if dont else ''}):")
    qsim_cmd = [sys.executable, "-m", "qsim"]
    cold = cold_starts({"table": qsim_cmd + ["run", "compact_bev", args.cycle, "--format", "table"],
                        "json": qsim_cmd + ["run", "compact_bev", args.cycle, "--format", "json"],
                        "version": qsim_cmd + ["--version"], "numpy": [sys.executable, "-c", "import numpy"],
                        "pass": [sys.executable, "-c", "pass"]}, args.cold_repeats)
    for fmt in ("table", "json"):
        print(f"  compact_bev {args.cycle} --format {fmt:5s}: {cold[fmt]:.3f} s")
    worst = max(cold["table"], cold["json"])
    print(f"  target ≤ {TARGET_COLD_S} s: {'met' if worst <= TARGET_COLD_S else 'NOT met'}; against `import numpy` "
          f"in the same minutes ({cold['numpy']:.3f} s here, {ISSUE_NUMPY_IMPORT_S} s when the target was set: "
          f"≤ {TARGET_COLD_S / ISSUE_NUMPY_IMPORT_S:.1f}× needed) {worst / cold['numpy']:.1f}×, "
          f"{'met' if worst / cold['numpy'] <= TARGET_COLD_S / ISSUE_NUMPY_IMPORT_S else 'NOT met'}")
    print(f"  (qsim --version: {cold['version']:.3f} s; python -c pass: {cold['pass']:.3f} s)")
    mods = subprocess.run([sys.executable, "-c", ("import sys, qsim.cli.app; from qsim import simulate;"
                            "print(int('pandas' in sys.modules), int('scipy' in sys.modules))")],
                          capture_output=True, text=True, cwd=ROOT, check=False).stdout.split()
    print(f"  run path imports pandas: {bool(int(mods[0]))}, scipy: {bool(int(mods[1]))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
