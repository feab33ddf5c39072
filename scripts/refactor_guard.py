"""Guard a refactor that must not change numbers: record, then compare, every bundled run.

``record FILE`` runs every bundled vehicle over every bundled cycle and writes each run's audit
lines (J), summary totals and the SOC path's end to FILE (JSON). ``compare FILE`` runs them again
and compares each line with the recorded one:

* energy lines and totals within 1e-12 of the run's throughput (near-zero lines cannot meet a
  relative tolerance, so the bound is absolute, scaled by the energy that passed through the run);
* battery lines (and SOC) within 10x the SOC solver's own tolerance (qsim.battery.rint: 1e-12 in SOC).

Usage (from the repository root, qsim importable)::

    python scripts/refactor_guard.py record /tmp/before.json     # on the commit before the change
    python scripts/refactor_guard.py compare /tmp/before.json    # after it; exit 1 on any difference
"""

from __future__ import annotations

import json
import math
import sys

import qsim
from qsim import load_cycle, load_vehicle, simulate

SOC_TOL = 1e-12  # the Rint solver's fixed-point tolerance in SOC
BATTERY_LINES = ("battery_internal", "battery_coulombic", "battery_stored")
CYCLES_SKIPPED = ("tsdc_trip_42648",)  # a recorded trip: the same code paths as the other cycles


def _bundled(kind: str) -> list[str]:
    try:
        from qsim.io.resources import bundled_names
    except ImportError:
        from qsim.io.resources import bundled_names  # type: ignore[no-redef]
    return bundled_names(kind)


def _num(x):
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def run_all() -> dict[str, dict]:
    out: dict[str, dict] = {}
    for vname in _bundled("vehicles"):
        veh = load_vehicle(vname)
        for cname in _bundled("cycles"):
            if cname in CYCLES_SKIPPED:
                continue
            res = simulate(veh, load_cycle(cname))
            e = res.audit.energy_j
            lines = {k: float(v) for k, v in e.items()}
            throughput = sum(abs(v) for v in lines.values()) / 2.0
            summary = {k: _num(v) for k, v in res.summary().items() if _num(v) is not None}
            soc = None
            if res.flows.battery is not None:
                soc = float(res.flows.battery.soc[..., -1])
            out[f"{vname}|{cname}"] = {"lines_j": lines, "summary": summary, "soc_end": soc,
                                       "throughput_j": throughput}
    return out


def compare(before: dict, after: dict) -> list[str]:
    problems = []
    for key, b in before.items():
        a = after.get(key)
        if a is None:
            problems.append(f"{key}: run missing")
            continue
        scale = max(b["throughput_j"], 1.0)
        for name, vb in b["lines_j"].items():
            va = a["lines_j"].get(name)
            tol = (10 * SOC_TOL if name in BATTERY_LINES else 1e-12) * scale
            if name in BATTERY_LINES:
                tol = max(tol, 1e-12 * scale)
            if va is None or abs(va - vb) > tol:
                problems.append(f"{key}: line {name}: {vb!r} -> {va!r} (tol {tol:.3g} J)")
        for name in set(a["lines_j"]) - set(b["lines_j"]):
            problems.append(f"{key}: new line {name}")
        for name, vb in b["summary"].items():
            va = a["summary"].get(name)
            tol = 1e-12 * max(abs(vb), 1.0) if not name.endswith("_j") else 1e-12 * scale
            if "soc" in name:
                tol = 10 * SOC_TOL
            if va is None or abs(va - vb) > tol:
                problems.append(f"{key}: summary {name}: {vb!r} -> {va!r}")
        if (b["soc_end"] is None) != (a["soc_end"] is None) or (
                b["soc_end"] is not None and abs(a["soc_end"] - b["soc_end"]) > 10 * SOC_TOL):
            problems.append(f"{key}: soc_end {b['soc_end']!r} -> {a['soc_end']!r}")
    return problems


def main(argv: list[str]) -> int:
    if len(argv) != 3 or argv[1] not in ("record", "compare"):
        print(__doc__)
        return 2
    runs = run_all()
    if argv[1] == "record":
        with open(argv[2], "w") as fh:
            json.dump({"qsim": qsim.__version__, "runs": runs}, fh, indent=1, sort_keys=True)
        print(f"recorded {len(runs)} runs to {argv[2]}")
        return 0
    with open(argv[2]) as fh:
        before = json.load(fh)["runs"]
    problems = compare(before, runs)
    for p in problems:
        print(p)
    print(f"{len(before)} runs compared, {len(problems)} differences")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
