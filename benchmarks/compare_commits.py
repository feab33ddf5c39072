"""Speed of this tree against an older commit: bench_core and bench_sweep, each commit timed by its
own scripts, the two taking turns so that both see the same (drifting) machine. Medians per row and
the ratio new/old (speed: > 1 is faster) are printed; a refactor that must not cost speed wants
every ratio ≥ 0.95.

    python benchmarks/compare_commits.py --old 49e375e            # 3 rounds of each benchmark
    python benchmarks/compare_commits.py --old 49e375e --rounds 5 --only core

The old commit is unpacked with ``git archive`` into a temporary folder; both trees run with this
interpreter (numba and fastsim installed: ``pip install '.[fast,bench]'``); each benchmark script
puts its own tree first on ``sys.path``, so each times its own commit's qsim.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROW = re.compile(r"^(\S+)\s+([\d.]+)\s+([\d.]+|-)\s+\S+\s+(?:[\d.]+|-)\s+")
COLD = re.compile(r"^\s+compact_bev \S+ --format (\w+)\s*: ([\d.]+) s")


def core(tree: Path) -> dict[str, float]:
    """bench_core's medians: in-process run times (ms, array and compiled) and cold starts (s)."""
    out = subprocess.run([sys.executable, "benchmarks/bench_core.py", "--repeats", "100", "--cold-repeats", "5"],
                         cwd=tree, capture_output=True, text=True, check=True).stdout
    rows: dict[str, float] = {}
    for line in out.splitlines():
        if m := ROW.match(line):
            rows[f"core {m.group(1)} array ms"] = float(m.group(2))
            if m.group(3) != "-":
                rows[f"core {m.group(1)} compiled ms"] = float(m.group(3))
        elif m := COLD.match(line):
            rows[f"cold start --format {m.group(1)} s"] = float(m.group(2))
    return rows


def sweep(tree: Path) -> dict[str, float]:
    """bench_sweep --quick's throughputs (M vehicle-s/s per core, end to end and evaluation alone)."""
    with tempfile.TemporaryDirectory() as tmp:
        js = Path(tmp) / "sweep.json"
        subprocess.run([sys.executable, "benchmarks/bench_sweep.py", "--quick", "--rounds", "0", "--json", str(js)],
                       cwd=tree, capture_output=True, text=True, check=True)
        rep = json.loads(js.read_text())
    rows: dict[str, float] = {}
    for key, label in (("sizes", "bev"), ("series_hev", "series")):
        for n, v in rep.get(key, {}).items():
            rows[f"sweep {label} N={n} M/s"] = v["sweep"]["per_core"] / 1e6
            rows[f"sweep {label} N={n} chain M/s"] = v["chain"]["vehicle_s_per_s"] / 1e6
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", required=True, help="the commit to compare with (e.g. 49e375e)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--only", choices=("core", "sweep"), help="one benchmark only")
    a = ap.parse_args(argv)
    benches = [b for b in (core, sweep) if a.only in (None, b.__name__)]
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        old.mkdir()
        archive = subprocess.run(["git", "archive", a.old], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        seen: dict[tuple[str, str], list[float]] = {}
        for r in range(a.rounds):
            for bench in benches:
                for label, tree in (("old", old), ("new", ROOT)) if r % 2 == 0 else (("new", ROOT), ("old", old)):
                    for k, v in bench(tree).items():
                        seen.setdefault((k, label), []).append(v)
            print(f"round {r + 1} of {a.rounds} done", file=sys.stderr)
    print(f"{a.rounds} rounds, the two trees taking turns; medians (old = {a.old}, new = this tree)")
    print(f"{'row':44s} {'old':>10s} {'new':>10s} {'new/old speed':>14s}")
    worst = None
    for k in sorted({k for k, _ in seen}):
        o, n = seen.get((k, "old")), seen.get((k, "new"))
        if not o or not n:
            continue
        mo, mn = statistics.median(o), statistics.median(n)
        speed = mn / mo if "M/s" in k else mo / mn  # throughput: higher is faster; times: lower is
        worst = speed if worst is None else min(worst, speed)
        print(f"{k:44s} {mo:10.3f} {mn:10.3f} {speed:14.3f}")
    if worst is not None:
        print(f"slowest row: new/old speed {worst:.3f} ({'≥' if worst >= 0.95 else '<'} 0.95)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
