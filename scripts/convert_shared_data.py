#!/usr/bin/env python3
"""Convert the shared reference data into qsim's bundled ``cycles/`` and ``maps/`` folders.

Re-runnable and deterministic (stdlib + numpy only). It reads ONLY from the ``--shared`` folder
(the reference data set described by its ``PROVENANCE.md``) and writes into the repository:

* ``cycles/``      drive cycles (copied byte for byte), ``cycles/sources/nedc_segment_table.csv``,
                   ``cycles/SOURCES.md`` (statistics recomputed here and checked against PROVENANCE.md)
* ``maps/``        qsim-format component maps converted from the ADVISOR JSON files and the measured
                   Nissan Leaf cell table, licence notices, ``maps/SOURCES.md``
* ``tests/data/``  the raw 25 °C HPPC log of the Nissan Leaf cell and a ``SOURCES.md`` note

Usage (from the repository root)::

    python3 scripts/convert_shared_data.py [--shared ../shared/data] [--out .]

The script stops with an error (and writes nothing further) if a recomputed cycle statistic does not
match PROVENANCE.md, or if a source table is malformed. Data are never altered silently: the only
alterations are the documented rules below, and every altered point is listed in ``maps/SOURCES.md``.

* motor/generator efficiency outside (0, 1] (or NaN) -> nearest valid value along the torque axis at
  the same speed (``fix_efficiency``; no such point exists in the present data),
* Nissan Leaf cell: SOC clipped into [0, 1]; charge resistance of the truncated (<5 s) charge pulses
  replaced by the discharge resistance of the same rest point; rows with NaN dropped (none present).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import re
import shutil
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent

# ---------------------------------------------------------------------------------------------
# Small helpers


def fmt(x: float) -> str:
    """Number as written in qsim CSVs: shortest repr that round-trips a float64."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite value {x!r} would be written")
    if x == 0.0:
        x = 0.0  # no "-0.0"
    return repr(x)


def write_csv(path: Path, header: list[str], rows: list[list[float]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(fmt(v) for v in r) + "\n")


def write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8", newline="\n")


def copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)


def sha256_16(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def fail(msg: str) -> None:
    sys.exit(f"convert_shared_data: ERROR: {msg}")


def strictly_increasing(a: np.ndarray) -> bool:
    return a.size >= 1 and bool(np.all(np.diff(a) > 0))


def md_table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def g(x: float, digits: int = 4) -> str:
    return f"{float(x):.{digits}g}"


# ---------------------------------------------------------------------------------------------
# 1. Cycles

EPA_PD = "US Government work (EPA), public domain"
ADVISOR_LIC = "ADVISOR licence (MIT-style), `LICENSE-ADVISOR.txt`"
FASTSIM_LIC = "Apache-2.0 (FASTSim 2.1.5), `LICENSE-Apache-2.0.txt`"
JRC_LIC = "EUPL (JRC `wltp` 0.1.2a0); data from UN GTR No. 15"
NEDC_LIC = "regulation data (UNECE R83/R101) as tabulated in JRC co2mpas 4.3.7 (EUPL)"

# file -> (what, source, licence); "source" is carried over from PROVENANCE.md
CYCLE_META: dict[str, tuple[str, str, str]] = {
    "udds.csv": ("EPA Urban Dynamometer Driving Schedule (FTP-72, LA-4)",
                 "EPA schedule text `uddscol.txt` (mph); identical to ADVISOR's and FASTSim's copies", EPA_PD),
    "ftp75.csv": ("EPA FTP-75, 0–1874 s (UDDS + first 505 s again; no 10-min soak)",
                  "EPA `ftpcol.txt` (mph)", EPA_PD),
    "hwfet.csv": ("EPA Highway Fuel Economy Test",
                  ("FASTSim 2.1.5 `resources/cycles/hwfet.csv`; agrees with ADVISOR's copy to 4e-4 m/s; "
                   "16.507 km = EPA's 10.26 mi"), FASTSIM_LIC + "; the schedule itself is an EPA (public-domain) work"),
    "us06.csv": ("EPA US06 aggressive cycle", "EPA `us06col.txt` (mph)", EPA_PD),
    "sc03.csv": ("EPA SC03 (air-conditioning cycle)", "ADVISOR `CYC_SC03` (only copy found)", ADVISOR_LIC),
    "nycc.csv": ("EPA New York City Cycle", "EPA `nycccol.txt` (mph)", EPA_PD),
    "la92.csv": ("LA92 unified cycle", "ADVISOR `CYC_LA92` (only copy found)", ADVISOR_LIC),
    "hudds.csv": ("EPA heavy-duty UDDS", "EPA `huddscol.txt` (mph)", EPA_PD),
    "japan_10_15.csv": ("Japanese 10-15 mode",
                        "ADVISOR `CYC_1015` breakpoints, linearly interpolated to 1 Hz", ADVISOR_LIC),
    "im240.csv": ("EPA IM240", "ADVISOR `CYC_IM240`", ADVISOR_LIC),
    "wltc_class1.csv": ("WLTC class 1 (Low1 + Medium1 + Low1)",
                        "JRC `wltp` 0.1.2a0, arrays from the UN GTR No. 15; third phase appended from Low1", JRC_LIC),
    "wltc_class2.csv": ("WLTC class 2", "JRC `wltp` 0.1.2a0; speed sum = GTR checksum 81536.9", JRC_LIC),
    "wltc_class3a.csv": ("WLTC class 3a", "JRC `wltp` 0.1.2a0; checksum 83496.9", JRC_LIC),
    "wltc_class3b.csv": ("WLTC class 3b", "JRC `wltp` 0.1.2a0; checksum 83758.6", JRC_LIC),
    "nedc.csv": ("NEDC = 4 × ECE-15 + EUDC",
                 ("linear interpolation of the regulation's breakpoint table (`sources/nedc_segment_table.csv`, "
                  "as given in JRC co2mpas 4.3.7 `NEDC.py`, manual-gearbox variant)"), NEDC_LIC),
    "ece15.csv": ("one ECE-15 urban cycle", "first 195 s of `nedc.csv`", NEDC_LIC),
    "tsdc_trip_42648.csv": ("Real-world recorded trip (time_s, speed_mps, grade as a fraction)",
                            ("NREL Transportation Secure Data Center trip 42648, as shipped in FASTSim 2.1.5 "
                             "`resources/cycles/TSDC_tripno_42648_cycle.csv` "
                             "(shared `real_world/tsdc_trip_42648.csv`)"),
                            FASTSIM_LIC),
}
WLTC_CHECKSUMS = {"wltc_class2.csv": 81536.9, "wltc_class3a.csv": 83496.9, "wltc_class3b.csv": 83758.6}


def cycle_stats(path: Path) -> dict[str, float]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip() for h in rows[0]]
    if header[:2] != ["time_s", "speed_mps"]:
        fail(f"{path}: unexpected header {header}")
    a = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    t, v = a[:, 0], a[:, 1]
    if not strictly_increasing(t) or not np.all(np.isfinite(a)) or np.any(v < 0):
        fail(f"{path}: time not strictly increasing, or non-finite / negative speed")
    dt = np.diff(t)
    return {
        "duration_s": float(t[-1] - t[0]),
        "distance_km": float(np.sum(0.5 * (v[1:] + v[:-1]) * dt)) / 1000.0,
        "vmax_kmh": float(v.max() * 3.6),
        "speed_sum_kmh": float(np.sum(v * 3.6)),
        "n": len(t),
        "dt_min": float(dt.min()),
        "dt_max": float(dt.max()),
        "columns": ",".join(header),
        "extra": {h: (float(a[:, j].min()), float(a[:, j].max())) for j, h in enumerate(header) if j >= 2},
    }


def provenance_cycle_table(prov: Path) -> dict[str, tuple[float, float, float]]:
    """file -> (duration s, distance km, vmax km/h) from PROVENANCE.md's drive-cycle table."""
    out = {}
    for line in prov.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\|\s*([\w.]+\.csv)\s*\|", line)
        if not m:
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 6:
            continue
        num = [re.match(r"^[-+]?\d+(\.\d+)?", c) for c in cells[-3:]]
        if not all(num):
            continue
        out[m.group(1)] = tuple(float(n.group(0)) for n in num)
    return out


def convert_cycles(shared: Path, out: Path) -> None:
    src_dir = shared / "cycles"
    dst_dir = out / "cycles"
    files = sorted(p for p in src_dir.glob("*.csv") if p.name != "nedc_segment_table.csv")
    for p in files:
        if p.name not in CYCLE_META:
            fail(f"cycle {p.name} has no entry in CYCLE_META (add what/source/licence)")
        copy(p, dst_dir / p.name)
    copy(shared / "real_world" / "tsdc_trip_42648.csv", dst_dir / "tsdc_trip_42648.csv")
    copy(src_dir / "nedc_segment_table.csv", dst_dir / "sources" / "nedc_segment_table.csv")
    copy(shared / "maps" / "advisor" / "LICENSE-ADVISOR.txt", dst_dir / "LICENSE-ADVISOR.txt")
    if not (dst_dir / "LICENSE-Apache-2.0.txt").is_file():
        print("convert_shared_data: note: cycles/LICENSE-Apache-2.0.txt (standard Apache-2.0 text) is not "
              "generated by this script; keep the committed copy", file=sys.stderr)

    expected = provenance_cycle_table(shared / "PROVENANCE.md")
    names = [p.name for p in files] + ["tsdc_trip_42648.csv"]
    stats = {n: cycle_stats(dst_dir / n) for n in names}
    problems = []
    for n in names:
        s = stats[n]
        if n == "tsdc_trip_42648.csv":
            continue  # not in PROVENANCE's table
        if n not in expected:
            problems.append(f"{n}: not in PROVENANCE.md's table")
            continue
        dur, dist, vmax = expected[n]
        if abs(s["duration_s"] - dur) > 1e-9:
            problems.append(f"{n}: duration {s['duration_s']} s vs PROVENANCE {dur}")
        if abs(s["distance_km"] - dist) > 0.0005 + 1e-9:
            problems.append(f"{n}: distance {s['distance_km']:.4f} km vs PROVENANCE {dist}")
        if abs(s["vmax_kmh"] - vmax) > 0.05 + 1e-9:
            problems.append(f"{n}: vmax {s['vmax_kmh']:.3f} km/h vs PROVENANCE {vmax}")
    for n in expected:
        if n not in stats:
            problems.append(f"{n}: in PROVENANCE.md but not copied")
    for n, cs in WLTC_CHECKSUMS.items():
        if abs(stats[n]["speed_sum_kmh"] - cs) > 0.05:
            problems.append(f"{n}: speed sum {stats[n]['speed_sum_kmh']:.2f} km/h vs GTR checksum {cs}")
    if problems:
        fail("cycle statistics disagree with PROVENANCE.md:\n  " + "\n  ".join(problems))

    rows = []
    for n in names:
        what, source, lic = CYCLE_META[n]
        s = stats[n]
        rows.append([f"`{n}`", what, source, lic, f"{s['duration_s']:.0f}", f"{s['distance_km']:.3f}",
                     f"{s['vmax_kmh']:.1f}"])
    wltc_rows = [[f"`{n}`", f"{stats[n]['speed_sum_kmh']:.1f}", f"{WLTC_CHECKSUMS[n]:.1f}"] for n in WLTC_CHECKSUMS]
    wltc_rows.append(["`wltc_class1.csv`", f"{stats['wltc_class1.csv']['speed_sum_kmh']:.1f}",
                      "— (not given in PROVENANCE.md)"])
    tsdc = stats["tsdc_trip_42648.csv"]
    g_lo, g_hi = tsdc["extra"]["grade"]
    text = f"""# Bundled drive cycles — sources

Generated by `scripts/convert_shared_data.py` from the project's reference data set (its
`PROVENANCE.md`); do not edit by hand, re-run the script. Every `*.csv` here is a byte-for-byte copy
of the reference file; the numbers in the table are recomputed from the copied files by the script
and checked against PROVENANCE.md (duration exact, distance ±0.0005 km, vmax ±0.05 km/h); the script
stops if they disagree.

Format: `time_s,speed_mps` at 1 Hz (`tsdc_trip_42648.csv` adds `grade`, a fraction = rise/run).
mph sources were converted with ×0.44704 exactly, km/h sources with /3.6, 6 decimals. Distance is
the trapezoid integral of the file; vmax is the file's maximum speed × 3.6.

{md_table(["file", "what", "source", "licence", "duration s", "distance km (trapezoid)", "vmax km/h"], rows)}
## Notes carried over from the provenance

* **NEDC.** Several NEDC renditions exist and differ (some hold 35 km/h through the gear change,
  some are 10.93 km long with extra idle); `nedc.csv` follows the regulation's breakpoint table as
  given in JRC co2mpas 4.3.7 `NEDC.py` (manual-gearbox variant), linearly interpolated to 1 Hz.
  That breakpoint table is bundled as a data source (not a cycle) in
  `sources/nedc_segment_table.csv` (`part,time_in_part_s,speed_kmh`; ECE15 part 0–195 s, EUDC part
  0–400 s; NEDC = 4 × ECE15 + EUDC = 1180 s). It sits in a sub-folder so that qsim does not list it
  as a bundled cycle. No JC08 trace was available.
* **WLTC checksums.** The speed sum in km/h (Σ speed_mps × 3.6 over all 1 Hz samples) equals the
  UN GTR No. 15 checksum:

{md_table(["file", "Σ speed km/h (this file)", "GTR checksum"], wltc_rows)}
* **WLTC class 1** is Low1 + Medium1 + Low1; the third phase was appended from Low1.
* **HWFET** is FASTSim 2.1.5's copy; it agrees with ADVISOR's copy to 4e-4 m/s; 16.507 km = EPA's 10.26 mi.
* **TSDC trip 42648** is a recorded real-world trip from NREL's Transportation Secure Data Center, as
  shipped in FASTSim 2.1.5 `resources/cycles/TSDC_tripno_42648_cycle.csv` under the Apache License 2.0
  (full text: `LICENSE-Apache-2.0.txt`). {tsdc['n']} samples, grade {g_lo:g} … {g_hi:g}. Its time
  column carries floating-point noise from the source (e.g. `15.000000000000002`; time steps
  {tsdc['dt_min']!r} … {tsdc['dt_max']!r} s); it is copied unchanged.
* **ADVISOR** cycles (`sc03`, `la92`, `japan_10_15`, `im240`) are NREL ADVISOR 2003 data under the
  ADVISOR licence; its notice is kept here as `LICENSE-ADVISOR.txt`.
* EPA schedules (`udds`, `ftp75`, `us06`, `nycc`, `hudds`) are works of the US Government.
* `LICENSE-Apache-2.0.txt` is the standard Apache License 2.0 text (not produced by the conversion
  script; kept in the repository).
"""
    write_text(dst_dir / "SOURCES.md", text)
    print(f"cycles: {len(names)} cycles written and checked against PROVENANCE.md")


# ---------------------------------------------------------------------------------------------
# 2. Maps

ADVISOR_DIR = "maps/advisor"
ADVISOR_SOURCE_LIC = "ADVISOR (MIT-style), `LICENSE-ADVISOR.txt`"


def fix_efficiency(eff: np.ndarray, spd: np.ndarray, trq: np.ndarray) -> tuple[np.ndarray, list[tuple]]:
    """Replace efficiencies outside (0, 1] (or NaN) by the nearest valid value along the torque axis
    at the same speed (nearest in |Δtorque|; a tie goes to the larger |torque|). If a whole speed row
    is invalid, the nearest valid speed row at the same torque is used. Returns the new grid and a
    list of (speed, torque, old, new) for every replaced point."""
    e = eff.copy()
    valid = np.isfinite(eff) & (eff > 0) & (eff <= 1)
    changes = []
    for i in range(e.shape[0]):
        good = np.flatnonzero(valid[i])
        for j in np.flatnonzero(~valid[i]):
            if good.size:
                d = np.abs(trq[good] - trq[j])
                cand = good[d == d.min()]
                k = cand[np.argmax(np.abs(trq[cand]))]
                new = eff[i, k]
            else:
                col_good = np.flatnonzero(valid[:, j])
                if not col_good.size:
                    fail("efficiency map has a row and a column with no valid value")
                d = np.abs(spd[col_good] - spd[i])
                new = eff[col_good[np.argmin(d)], j]
            e[i, j] = new
            changes.append((float(spd[i]), float(trq[j]), float(eff[i, j]), float(new)))
    return e, changes


def grid_rows(spd: np.ndarray, trq: np.ndarray, z: np.ndarray) -> list[list[float]]:
    return [[spd[i], trq[j], z[i, j]] for i in range(spd.size) for j in range(trq.size)]


def sorted_axes(name: str, spd, trq, *grids):
    spd = np.asarray(spd, float)
    trq = np.asarray(trq, float)
    si, ti = np.argsort(spd, kind="stable"), np.argsort(trq, kind="stable")
    spd, trq = spd[si], trq[ti]
    if not strictly_increasing(spd) or not strictly_increasing(trq):
        fail(f"{name}: duplicate axis values")
    out = []
    for gr in grids:
        gr = np.asarray(gr, float)
        if gr.shape != (si.size, ti.size):
            fail(f"{name}: grid shape {gr.shape} != ({si.size}, {ti.size})")
        out.append(gr[np.ix_(si, ti)])
    return spd, trq, si, out


def describe_placeholders(eff: np.ndarray, spd: np.ndarray, trq: np.ndarray) -> list[str]:
    """Plain-language notes on suspicious (placeholder / duplicated) rows of an efficiency grid."""
    notes = []
    for i in np.flatnonzero(spd == 0):
        row = eff[i]
        if np.all(row == row[0]):
            notes.append(f"zero-speed row is a constant placeholder η = {row[0]:g}")
        elif i + 1 < spd.size and np.array_equal(row, eff[i + 1]):
            notes.append(f"zero-speed row is a copy of the {spd[i + 1]:.4g} rad/s row")
    for j in np.flatnonzero(trq == 0):
        col = eff[:, j]
        nz = np.flatnonzero(spd != 0)
        if np.all(col[nz] == col[nz][0]):
            notes.append(f"zero-torque column is a constant placeholder η = {col[nz][0]:g} (at every non-zero speed)")
        else:
            for k, side in ((j - 1, "next lower"), (j + 1, "next higher")):
                if 0 <= k < trq.size and np.array_equal(col, eff[:, k]):
                    notes.append(f"zero-torque column is a copy of the {side} torque column ({trq[k]:g} N·m)")
                    break
    lo = np.unravel_index(np.argmin(eff), eff.shape)
    notes.append(f"lowest η = {eff[lo]:g} at {spd[lo[0]]:.4g} rad/s, {trq[lo[1]]:g} N·m")
    return notes


def convert_machine(name: str, j: dict, shared: Path, out: Path) -> dict:
    d = j["data"]
    p = name[:2].lower()  # "mc" or "gc"
    kind = "motor" if p == "mc" else "generator"
    spd, trq, si, (eff,) = sorted_axes(name, d[f"{p}_map_spd"], d[f"{p}_map_trq"], d[f"{p}_eff_map"])
    eff_fixed, changes = fix_efficiency(eff, spd, trq)
    write_csv(out / "maps" / f"{name}_eff.csv", ["speed_radps", "torque_nm", "efficiency"],
              grid_rows(spd, trq, eff_fixed))

    tmax = np.asarray(d[f"{p}_max_trq"], float)[si]
    if f"{p}_max_gen_trq" in d:
        tmin = np.asarray(d[f"{p}_max_gen_trq"], float)[si]
        min_rule = f"`{p}_max_gen_trq` (source generating limit)"
    else:
        tmin = -tmax
        min_rule = f"no generating curve in the source: min = −`{p}_max_trq` (assumed symmetric)"
    if np.any(tmax < 0) or np.any(tmin > 0):
        fail(f"{name}: envelope signs unexpected")
    write_csv(out / "maps" / f"{name}_envelope.csv", ["speed_radps", "max_torque_nm", "min_torque_nm"],
              [[spd[i], tmax[i], tmin[i]] for i in range(spd.size)])

    pmax = tmax * spd
    k_over = d.get(f"{p}_overtrq_factor")
    power = f"τmax {g(tmax.max())} N·m; max τ·ω = {pmax.max() / 1000:.1f} kW"
    if k_over is not None and float(k_over) != 1.0:
        power += (f"; `mc_overtrq_factor` {g(k_over)} → ADVISOR peak ≈ {g(k_over * tmax.max())} N·m, "
                  f"{k_over * pmax.max() / 1000:.1f} kW")
    notes = describe_placeholders(eff, spd, trq)
    outside = []
    if tmax.max() > trq.max() + 1e-9 or tmin.min() < trq.min() - 1e-9:
        outside.append("envelope exceeds the map's torque range")
    if k_over is not None and float(k_over) != 1.0 and k_over * tmax.max() > trq.max() + 1e-9:
        outside.append(f"the efficiency grid (to {g(trq.max())} N·m) does not reach the ADVISOR peak torque "
                       f"{g(k_over * tmax.max())} N·m")
    return {
        "name": name, "kind": kind, "description": d[f"{p}_description"], "power": power,
        "mass": d.get(f"{p}_mass"), "inertia": d.get(f"{p}_inertia"),
        "stems": [f"{name}_eff", f"{name}_envelope"], "source": j["source"], "min_rule": min_rule,
        "changes": changes, "notes": notes + outside, "grid": f"{spd.size} speeds × {trq.size} torques",
        "speed_range": (spd.min(), spd.max()), "trq_range": (trq.min(), trq.max()),
        "overtrq": k_over, "extra_vars": [k for k in d if k in ("mc_max_cont_trq",)],
        "eff_range": (float(eff.min()), float(eff.max())),
    }


def convert_engine(name: str, j: dict, shared: Path, out: Path) -> dict:
    d = j["data"]
    spd, trq, si, (fuel,) = sorted_axes(name, d["fc_map_spd"], d["fc_map_trq"], d["fc_fuel_map"])
    if not np.all(np.isfinite(fuel)) or np.any(fuel < 0):
        fail(f"{name}: fuel map has non-finite or negative values")
    write_csv(out / "maps" / f"{name}_fuel.csv", ["speed_radps", "torque_nm", "fuel_rate_gps"],
              grid_rows(spd, trq, fuel))
    tmax = np.asarray(d["fc_max_trq"], float)[si]
    tct = np.asarray(d["fc_ct_trq"], float)[si]
    write_csv(out / "maps" / f"{name}_envelope.csv", ["speed_radps", "max_torque_nm", "closed_throttle_torque_nm"],
              [[spd[i], tmax[i], tct[i]] for i in range(spd.size)])
    notes = []
    over = spd[tmax > trq.max() + 1e-9]
    if over.size:
        notes.append(f"fc_max_trq exceeds the map's top torque ({g(trq.max())} N·m) at {over.size} of {spd.size} "
                     f"speeds ({g(over.min())}–{g(over.max())} rad/s; up to {g(tmax.max())} N·m): the fuel map must "
                     f"be extrapolated/clipped there")
    if np.all(tct == 0):
        notes.append("fc_ct_trq is 0 at every speed in the source (no motoring/friction torque given)")
    elif np.all(tct == tct[0]):
        notes.append(f"fc_ct_trq is a constant {g(tct[0])} N·m in the source")
    if trq.min() > 0:
        notes.append(f"map starts at {g(trq.min())} N·m (no zero-torque/idle column); below it qsim clips or extrapolates")
    return {
        "name": name, "kind": "engine", "description": d["fc_description"],
        "power": f"τmax {g(tmax.max())} N·m; fc_max_pwr {float(d['fc_max_pwr']):.1f} kW",
        "mass": d.get("fc_mass"), "inertia": d.get("fc_inertia"),
        "lhv": float(d["fc_fuel_lhv"]) * 1000.0, "density": float(d["fc_fuel_den"]) / 1000.0,
        "fuel_type": d.get("fc_fuel_type"), "disp": d.get("fc_disp"),
        "stems": [f"{name}_fuel", f"{name}_envelope"], "source": j["source"], "notes": notes,
        "grid": f"{spd.size} speeds × {trq.size} torques", "speed_range": (spd.min(), spd.max()),
        "trq_range": (trq.min(), trq.max()), "fuel_range": (float(fuel.min()), float(fuel.max())),
    }


CELL_HEADER = ["temperature_c", "soc", "ocv_v", "r_discharge_ohm", "r_charge_ohm", "capacity_ah",
               "coulombic_efficiency"]


def convert_ess(name: str, j: dict, shared: Path, out: Path) -> dict:
    d = j["data"]
    tmp = np.asarray(d["ess_tmp"], float)
    soc = np.asarray(d["ess_soc"], float)
    ti, si = np.argsort(tmp, kind="stable"), np.argsort(soc, kind="stable")
    tmp, soc = tmp[ti], soc[si]
    if not strictly_increasing(tmp) or not strictly_increasing(soc) or soc.min() < 0 or soc.max() > 1:
        fail(f"{name}: bad temperature/SOC axes")
    grids = {}
    for k in ("ess_voc", "ess_r_dis", "ess_r_chg"):
        a = np.asarray(d[k], float)
        if a.shape != (ti.size, si.size):
            fail(f"{name}: {k} shape {a.shape}")
        grids[k] = a[np.ix_(ti, si)]
    cap = np.asarray(d["ess_max_ah_cap"], float)[ti]
    ce = np.asarray(d["ess_coulombic_eff"], float)[ti]
    if np.any(grids["ess_r_dis"] <= 0) or np.any(grids["ess_r_chg"] <= 0) or np.any(cap <= 0) \
            or np.any(ce <= 0) or np.any(ce > 1):
        fail(f"{name}: non-positive resistance/capacity or Coulombic efficiency outside (0, 1]")
    rows = [[tmp[a], soc[b], grids["ess_voc"][a, b], grids["ess_r_dis"][a, b], grids["ess_r_chg"][a, b],
             cap[a], ce[a]] for a in range(tmp.size) for b in range(soc.size)]
    write_csv(out / "maps" / f"{name}_cell.csv", CELL_HEADER, rows)
    notes = []
    for k, label in (("ess_voc", "OCV"), ("ess_r_dis", "R_dis"), ("ess_r_chg", "R_chg")):
        if tmp.size > 1 and all(np.array_equal(grids[k][0], grids[k][a]) for a in range(tmp.size)):
            notes.append(f"{label} identical at every temperature")
    if np.array_equal(grids["ess_r_dis"], grids["ess_r_chg"]):
        notes.append("R_chg = R_dis everywhere")
    return {
        "name": name, "kind": "battery", "description": d["ess_description"],
        "power": "capacity " + ", ".join(f"{g(c)} Ah @ {g(t)} °C" for t, c in zip(tmp, cap))
                 + f"; OCV {g(grids['ess_voc'].min())}–{g(grids['ess_voc'].max())} V per module",
        "mass": d.get("ess_module_mass"), "inertia": None, "stems": [f"{name}_cell"], "source": j["source"],
        "vmin": d.get("ess_min_volts"), "vmax": d.get("ess_max_volts"), "module_num": d.get("ess_module_num"),
        "temps": tmp, "soc": soc, "ce": ce, "cap": cap, "notes": notes,
    }


LEAF_RATED_AH = 33.1
LEAF_CE = 0.99
LEAF_SHORT_PULSE_S = 5.0  # nominal charge pulse is 10 s; anything shorter was cut off


def convert_leaf(shared: Path, out: Path) -> dict:
    src = shared / "battery" / "nissan_leaf_2013_cell" / "ocv_resistance_from_hppc.csv"
    with src.open(newline="") as f:
        raw = list(csv.DictReader(f))
    needed = ["temp_degC", "soc", "ocv_V_end_of_1h_rest", "R_dis_end_of_pulse_ohm", "R_chg_end_of_pulse_ohm",
              "chg_pulse_s", "Ah_total_discharged_to_end_of_file"]
    dropped, kept = [], []
    for ln, r in enumerate(raw, start=2):
        try:
            vals = {k: float(r[k]) for k in r if k is not None}
        except (TypeError, ValueError):
            dropped.append((ln, "non-numeric value"))
            continue
        if any(not math.isfinite(vals.get(k, float("nan"))) for k in needed):
            dropped.append((ln, "NaN/missing in a needed column"))
            continue
        vals["_line"] = ln
        kept.append(vals)
    clipped, fallback, rows, per_temp = [], [], [], {}
    for v in sorted(kept, key=lambda v: (v["temp_degC"], v["soc"])):
        t, s = v["temp_degC"], v["soc"]
        s_c = min(max(s, 0.0), 1.0)
        if s_c != s:
            clipped.append((t, s, s_c))
        r_dis, r_chg = v["R_dis_end_of_pulse_ohm"], v["R_chg_end_of_pulse_ohm"]
        if v["chg_pulse_s"] < LEAF_SHORT_PULSE_S:
            fallback.append((t, s_c, v["chg_pulse_s"], v["chg_pulse_A"], r_chg, r_dis))
            r_chg = r_dis
        cap = v["Ah_total_discharged_to_end_of_file"]
        pt = per_temp.setdefault(t, {"soc": [], "cap": set(), "chg_A": set(), "dis_A": set(), "dis_s": set(),
                                     "chg_s": set()})
        pt["soc"].append(s_c)
        pt["cap"].add(cap)
        pt["dis_A"].add(v["dis_pulse_A"]), pt["dis_s"].add(v["dis_pulse_s"])
        if v["chg_pulse_s"] >= LEAF_SHORT_PULSE_S:
            pt["chg_A"].add(v["chg_pulse_A"]), pt["chg_s"].add(round(v["chg_pulse_s"], 6))
        rows.append([t, s_c, v["ocv_V_end_of_1h_rest"], r_dis, r_chg, cap, LEAF_CE])
    for t, pt in per_temp.items():
        if len(pt["cap"]) != 1:
            fail(f"Leaf cell: Ah_total_discharged_to_end_of_file not constant at {t} °C")
        if not strictly_increasing(np.array(pt["soc"])):
            fail(f"Leaf cell: SOC not strictly increasing at {t} °C after clipping")
    if any(r[3] <= 0 or r[4] <= 0 for r in rows):
        fail("Leaf cell: non-positive resistance")
    write_csv(out / "maps" / "nissan_leaf_2013_cell.csv", CELL_HEADER, rows)
    ok = [v for v in kept if v["chg_pulse_s"] >= LEAF_SHORT_PULSE_S]
    first_dis = [1 - v["R_dis_first_sample_ohm"] / v["R_dis_end_of_pulse_ohm"] for v in kept]
    first_chg = [1 - v["R_chg_first_sample_ohm"] / v["R_chg_end_of_pulse_ohm"] for v in ok]
    chg_dis = [v["R_chg_end_of_pulse_ohm"] / v["R_dis_end_of_pulse_ohm"] for v in ok]
    return {"name": "nissan_leaf_2013_cell", "kind": "battery", "per_temp": per_temp, "clipped": clipped,
            "fallback": fallback, "dropped": dropped, "n_rows": len(rows), "source_rows": len(raw),
            "first_dis": (min(first_dis), max(first_dis)), "first_chg": (min(first_chg), max(first_chg)),
            "chg_dis": (min(chg_dis), max(chg_dis))}


def convert_maps(shared: Path, out: Path) -> None:
    adv = shared / "maps" / "advisor"
    maps_dir = out / "maps"
    maps_dir.mkdir(parents=True, exist_ok=True)
    copy(adv / "LICENSE-ADVISOR.txt", maps_dir / "LICENSE-ADVISOR.txt")
    copy(shared / "battery" / "nissan_leaf_2013_cell" / "LICENSE.txt", maps_dir / "LICENSE-nissan-leaf-cell.txt")
    infos = []
    for path in sorted(adv.glob("*.json")):
        j = json.loads(path.read_text(encoding="utf-8"))
        name = j["name"]
        if name != path.stem:
            fail(f"{path}: name {name!r} != file stem")
        if name.startswith(("MC_", "GC_")):
            infos.append(convert_machine(name, j, shared, out))
        elif name.startswith("FC_"):
            infos.append(convert_engine(name, j, shared, out))
        elif name.startswith("ESS_"):
            infos.append(convert_ess(name, j, shared, out))
        else:
            fail(f"{path}: unknown component prefix")
        infos[-1]["json"] = f"{ADVISOR_DIR}/{path.name}"
        infos[-1]["json_sha"] = sha256_16(path)
    leaf = convert_leaf(shared, out)
    write_text(maps_dir / "SOURCES.md", maps_sources_md(infos, leaf))
    n_pts = sum(len(i.get("changes", [])) for i in infos)
    print(f"maps: {len(infos) + 1} components written; {n_pts} efficiency points replaced; "
          f"Leaf: {len(leaf['clipped'])} SOC clipped, {len(leaf['fallback'])} R_chg fallbacks, "
          f"{len(leaf['dropped'])} rows dropped")


def num(x, digits=6) -> str:
    return "—" if x is None else g(x, digits)


def maps_sources_md(infos: list[dict], leaf: dict) -> str:
    order = {"motor": 0, "generator": 1, "engine": 2, "battery": 3}
    infos = sorted(infos, key=lambda i: (order[i["kind"]], i["name"]))
    rows = []
    for i in infos:
        inertia = "—" if i["kind"] == "battery" else num(i["inertia"])
        if i["kind"] in ("motor", "generator") and i["inertia"] == 0:
            inertia = "0 (as given: not specified)"
        lhv = f"{i['lhv']:.0f}" if "lhv" in i else "—"
        den = f"{i['density']:.4g}" if "density" in i else "—"
        desc = i["description"] + (f" ({i['fuel_type']}, {g(i['disp'])} L)" if i.get("fuel_type") else "")
        rows.append([f"`{i['name']}`", i["kind"], desc, i["power"],
                     num(i["mass"]) + (" per module" if i["kind"] == "battery" else ""), inertia, lhv, den,
                     ", ".join(f"`{s}`" for s in i["stems"]), f"`{i['json']}` (sha256 {i['json_sha']}…)", ADVISOR_SOURCE_LIC])
    pt = leaf["per_temp"]
    temps = sorted(pt)
    caps = ", ".join(f"{g(next(iter(pt[t]['cap'])))} Ah @ {g(t)} °C" for t in temps)
    rows.append(["`nissan_leaf_2013_cell`", "battery",
                 "2013 Nissan Leaf cell, LiMn2O4/LiNiO2 – graphite laminate, ORNL HPPC tests (per CELL)",
                 f"rated 33.1 Ah; measured HPPC discharge capacity {caps}", "0.799 (cell, README)", "—", "—", "—",
                 "`nissan_leaf_2013_cell`",
                 "`battery/nissan_leaf_2013_cell/ocv_resistance_from_hppc.csv`",
                 "MIT, `LICENSE-nissan-leaf-cell.txt`; doi:10.5281/zenodo.2580327"])
    table = md_table(["name", "kind", "description (from the source)", "peak power / max torque", "mass kg",
                      "inertia kg·m²", "fuel LHV J/kg", "fuel density kg/L", "qsim stems (file names)",
                      "source (reference data set)", "licence"], rows)

    # data-check table (replaced efficiency points)
    check_rows = []
    for i in infos:
        if i["kind"] in ("motor", "generator"):
            ch = i["changes"]
            lo, hi = i["eff_range"]
            check_rows.append([f"`{i['name']}_eff`", i["grid"], f"{lo:g} … {hi:g}", str(len(ch)),
                               "; ".join(f"({a:g} rad/s, {b:g} N·m): {c!r} → {d!r}" for a, b, c, d in ch) or "—"])
    checks = md_table(["map", "grid", "η range in source", "points replaced", "replaced points"], check_rows)

    notes = []
    for i in infos:
        lines = []
        if i["kind"] in ("motor", "generator"):
            lines.append(f"grid {i['grid']}, speed {g(i['speed_range'][0])} … {g(i['speed_range'][1])} rad/s, "
                         f"torque {g(i['trq_range'][0])} … {g(i['trq_range'][1])} N·m; envelope min: {i['min_rule']}")
            lines += i["notes"]
        elif i["kind"] == "engine":
            lines.append(f"grid {i['grid']}, speed {g(i['speed_range'][0])} … {g(i['speed_range'][1])} rad/s, "
                         f"torque {g(i['trq_range'][0])} … {g(i['trq_range'][1])} N·m, fuel "
                         f"{g(i['fuel_range'][0])} … {g(i['fuel_range'][1])} g/s")
            lines += i["notes"]
        lines += MAP_NOTES.get(i["name"], [])
        if lines:
            notes.append(f"* **{i['name']}**: " + "; ".join(lines) + ".")
    ess_rows = []
    for i in infos:
        if i["kind"] == "battery":
            ess_rows.append([f"`{i['name']}`", i["description"], num(i["mass"]), num(i["vmin"]), num(i["vmax"]),
                             num(i["module_num"]), ", ".join(g(t) for t in i["temps"]),
                             f"{g(i['soc'].min())} … {g(i['soc'].max())} ({i['soc'].size} points)",
                             ", ".join(g(c) for c in i["ce"]), "; ".join(i["notes"]) or "—"])
    ess_table = md_table(["name", "description", "module mass kg", "min module V", "max module V",
                          "modules in ADVISOR default pack", "temperatures °C", "SOC", "Coulombic eff. per T",
                          "notes"], ess_rows)

    leaf_soc = "; ".join(f"{g(t)} °C: {g(min(pt[t]['soc']))} … {g(max(pt[t]['soc']))} ({len(pt[t]['soc'])} points)"
                         for t in temps)
    clipped = "; ".join(f"{g(t)} °C: {s!r} → {c!r}" for t, s, c in leaf["clipped"]) or "none"
    fb = "; ".join(f"{g(t)} °C, SOC {s:g}: charge pulse {dur:.3g} s at {amp:g} A, R_chg {rc!r} → {rd!r} Ω"
                   for t, s, dur, amp, rc, rd in leaf["fallback"]) or "none"
    dropped = "; ".join(f"line {ln}: {why}" for ln, why in leaf["dropped"]) or "none (the file has no NaN rows)"
    chg_A = sorted(set().union(*(pt[t]["chg_A"] for t in temps)))
    chg_s = sorted(set().union(*(pt[t]["chg_s"] for t in temps)))
    dis_A = sorted(set().union(*(pt[t]["dis_A"] for t in temps)))
    dis_s = sorted(set().union(*(pt[t]["dis_s"] for t in temps)))

    return f"""# Bundled component maps — sources

Generated by `scripts/convert_shared_data.py` from the project's reference data set; do not edit by
hand, re-run the script. qsim refers to a map by its file stem (e.g. `MC_PM49_eff`,
`MC_PM49_envelope`, `FC_SI95_fuel`, `ESS_LI7_temp_cell`, `nissan_leaf_2013_cell`).

ADVISOR maps: NREL ADVISOR 2003 data files, © Alliance for Sustainable Energy, LLC, under the
ADVISOR licence (MIT-style; notice kept in `LICENSE-ADVISOR.txt`). The reference data set holds each
ADVISOR `.m` file's variables evaluated with GNU Octave and written out unchanged as JSON
(`maps/advisor/<NAME>.json`, from github sateesh12/impact-of-uc-on-li-ion @ d8096cba,
`advisor/data/<kind>/<NAME>.m`); the JSON is the authoritative source used here (the CSVs beside it
are 6-digit long-format copies and were not used). This folder contains derived works of ADVISOR
data; it is not the ADVISOR® software.

## Maps

{table}
Peak power for motors/generators is max(τmax(ω)·ω) of the shipped envelope. Fuel LHV and density
are converted from ADVISOR's J/g (× 1000) and g/L (÷ 1000).

## File formats (qsim)

Long format, one row per grid point, sorted by speed then torque, the full source grid (no point
missing, none added), numbers written as Python `repr(float)` (round-trips the source float64).
Headers carry SI unit suffixes.

* `<MC|GC>_*_eff.csv` — `speed_radps,torque_nm,efficiency` from `mc_eff_map` / `gc_eff_map`
  (rows = `*_map_spd`, columns = `*_map_trq`). Torque < 0 = generating (ADVISOR convention for
  `mc_`; see GC_PRIUS_JPN below). Efficiencies include the inverter/controller.
* `<MC|GC>_*_envelope.csv` — `speed_radps,max_torque_nm,min_torque_nm`: max = `*_max_trq`
  (motoring), min = `mc_max_gen_trq` (generating limit, ≤ 0). **ADVISOR semantics:**
  `mc_overtrq_factor` is ADVISOR's ratio of short-time (over-torque) to continuous torque, i.e.
  ADVISOR lets the motor reach `mc_overtrq_factor × mc_max_trq` for short periods. The envelope is
  shipped as in the source (`mc_max_trq`, unscaled); where the factor is ≠ 1 (MC_AC75, MC_PM100_UQM,
  MC_PM32) the table above gives the implied peak, which a user wanting peak capability must apply
  (and the efficiency grid may not reach it, see the notes).
* `FC_*_fuel.csv` — `speed_radps,torque_nm,fuel_rate_gps` from `fc_fuel_map` (g/s).
* `FC_*_envelope.csv` — `speed_radps,max_torque_nm,closed_throttle_torque_nm` from `fc_max_trq` and
  `fc_ct_trq` (closed-throttle torque is negative in the source; sign kept).
* `*_cell.csv` — `temperature_c,soc,ocv_v,r_discharge_ohm,r_charge_ohm,capacity_ah,coulombic_efficiency`,
  one row per temperature × SOC, sorted by temperature then SOC; capacity and Coulombic efficiency
  are per temperature (repeated on each row of that temperature). ADVISOR ESS values are **per
  module** (as in the source), the Nissan Leaf values **per cell**.

ADVISOR grids extend beyond the maximum-torque curve (extrapolated points): judge feasibility with
the `_envelope.csv` curves, not the map.

## Efficiency data check

Every motor/generator efficiency was checked against (0, 1]. Rule for values outside it (or NaN):
replace only those points by the nearest valid value along the torque axis at the same speed
(nearest |Δtorque|, a tie going to the larger |torque|; if a whole speed row were invalid, the
nearest valid speed row at the same torque). The table lists every replaced point; **in the present
data no point is outside (0, 1], so nothing was replaced.** Several maps do hold placeholder values
at zero speed or zero torque (valid numbers, but not measurements, listed under notes): there the
efficiency is meaningless anyway (no mechanical power), and qsim's efficiency-to-loss conversion
replaces the loss at ω = 0 and T = 0 from neighbouring points.

{checks}
## Notes per map

{chr(10).join(notes)}

## ADVISOR batteries (per module)

{ess_table}
## Nissan Leaf 2013 cell — `nissan_leaf_2013_cell.csv` (per cell)

Source: ORNL measurements of a 2013 Nissan Leaf cell (33.1 Ah rated, 3.8 V average, 0.799 kg),
Gavin Wiggins, Srikanth Allu and Hsin Wang, "Battery cell data from a 2013 Nissan Leaf", Oak Ridge
National Laboratory, doi:10.5281/zenodo.2580327, MIT licence (`LICENSE-nissan-leaf-cell.txt`).
Converted from the reference data set's `battery/nissan_leaf_2013_cell/ocv_resistance_from_hppc.csv`
({leaf['source_rows']} rows, derived there from the 10/25/40 °C HPPC logs; {leaf['n_rows']} rows shipped).

* `temperature_c` = `temp_degC`; `soc` = `soc` (from Ah discharged; sorted, strictly increasing per
  temperature); `ocv_v` = `ocv_V_end_of_1h_rest`.
* `r_discharge_ohm` = `R_dis_end_of_pulse_ohm`, `r_charge_ohm` = `R_chg_end_of_pulse_ohm`: the
  resistance at the END of the pulse (discharge pulses {', '.join(g(a) for a in dis_A)} A for
  {', '.join(g(s) for s in dis_s)} s; charge pulses {', '.join(g(a) for a in chg_A)} A for
  {', '.join(g(s) for s in chg_s)} s — note the charge pulse is shorter and smaller than the
  30 A/30 s discharge pulse). The end-of-pulse value includes the fast polarisation (charge
  transfer, diffusion over the pulse), which a single-resistance Rint model must lump into R; the
  source also gives the first-sample (≈ 0.5 s, ohmic) values `R_dis_first_sample_ohm` /
  `R_chg_first_sample_ohm`, which are {100 * leaf['first_dis'][0]:.0f}–{100 * leaf['first_dis'][1]:.0f} % (discharge)
  and {100 * leaf['first_chg'][0]:.0f}–{100 * leaf['first_chg'][1]:.0f} % (charge) lower and are not shipped.
* `capacity_ah` = measured `Ah_total_discharged_to_end_of_file` per temperature ({caps}),
  i.e. the charge actually drawn in the HPPC test from full to the end of the log; SOC in the source
  is 1 − Ah_discharged/that total, so this is the capacity consistent with the SOC column. The rated
  33.1 Ah is NOT used.
* `coulombic_efficiency` = {LEAF_CE}: the source has none; this is an **assumption**.
* SOC clipped into [0, 1] (the source's full-charge rows are slightly above 1): {clipped}.
* Unreliable charge resistance: at the first rest point of every temperature (full charge) the
  charge pulse lasted only ≈ 0.1 s at a reduced current (presumably cut by the 4.2 V charge limit:
  the cell rests at ≈ 4.18 V there), so `R_chg_end_of_pulse` there equals the first-sample value. Rule: where `chg_pulse_s` <
  {g(LEAF_SHORT_PULSE_S)} s, `r_charge_ohm` falls back to the discharge end-of-pulse resistance at
  the same point (conservative: elsewhere R_chg/R_dis = {leaf['chg_dis'][0]:.2f} … {leaf['chg_dis'][1]:.2f}).
  Replaced: {fb}.
* Rows dropped for NaN: {dropped}.
* Covered SOC range (no points invented at the ends; qsim holds the end values beyond them):
  {leaf_soc}. The low end is ≈ 5–7 % SOC: the test stopped at the discharge cut-off voltage.
* Voltage limits from the test (README): charge to 4.2 V, discharge to 3.0 V.

The raw 25 °C HPPC log is bundled for battery-fitting tests as `tests/data/nissan_leaf_hppc_25C.csv`
(see `tests/data/SOURCES.md`).
"""


# notes that need a person's reading of the source (kept short; appended to the automatic ones)
MAP_NOTES: dict[str, list[str]] = {
    "GC_PRIUS_JPN": [
        ("the source grid is four-quadrant: speeds −576 … +576 rad/s (negative speeds kept as in the source) "
         "and torques ±55 N·m; η is exactly mirror-symmetric in speed and in torque, so the torque sign "
         "convention (ADVISOR's generator block takes positive torque as mechanical input) does not change "
         "the values; the zero-speed row equals the ±52 rad/s rows"),
        "no `gc_overtrq_factor` in the source",
    ],
    "MC_PM100_UQM": [
        ("`mc_max_trq` (267 N·m) is the peak curve divided by `mc_overtrq_factor` 2.06 (peak 550 N·m, "
         "≈ 100 kW, the UQM rating); the source's separate continuous curve `mc_max_cont_trq` (≤ 302 N·m, "
         "≈ 55 kW) is larger than `mc_max_trq` at low speed and is not shipped"),
        "`mc_inertia` is 0 in the source",
    ],
    "MC_AC75": ["`mc_max_trq` is the 75 kW continuous curve; `mc_inertia` is 0 in the source"],
    "MC_PM32": [("`mc_max_trq` and `mc_max_gen_trq` are 0 at the top speed (733 rad/s), so the envelope is "
                 "0/0 there")],
    "MC_PM49": [("the generating limit (−170 N·m, ≤ 45 kW) is not the mirror of the motoring limit "
                 "(274.4 N·m, 49 kW); the torque grid is not symmetric (−176.4 … 274.4 N·m)")],
    "FC_CI67_emis": [("ORNL notes: map points above the attainable torque repeat the value at the highest "
                      "attainable torque")],
    "FC_SI63_emis": ["the source's BSFC map (not shipped) reaches 3e18 g/kWh at its zero-torque column"],
    "FC_SI41_emis": ["transient-test data (FTP), per the source's warning"],
    "FC_SI102_emis": ["transient-test data (FTP), per the source's warning"],
}


# ---------------------------------------------------------------------------------------------
# 3. Test data


def convert_test_data(shared: Path, out: Path) -> None:
    src = shared / "battery" / "nissan_leaf_2013_cell" / "hppc_25C.csv"
    dst = out / "tests" / "data" / "nissan_leaf_hppc_25C.csv"
    copy(src, dst)
    with dst.open(newline="") as f:
        n = sum(1 for _ in f) - 1
    write_text(out / "tests" / "data" / "SOURCES.md", f"""# Test data — sources

Generated by `scripts/convert_shared_data.py`; do not edit by hand.

* `nissan_leaf_hppc_25C.csv` — raw hybrid pulse power characterisation (HPPC) log of a 2013 Nissan
  Leaf cell (33.1 Ah rated) at 25 °C, byte-for-byte copy of the reference data set's
  `battery/nissan_leaf_2013_cell/hppc_25C.csv` ({n} data rows; sha256 {sha256_16(dst)}…). Columns as
  logged by the cycler: `Exclude,Time(s),Cycle,Loop,Loop,Loop,Step,StepTime(s),Current(A),Voltage(V),
  Power(W),Capacity(Ah),Energy(Wh),Mode,Data` (every line ends with a trailing comma; `Mode` is
  CHRG/DCHG/REST, `Data` holds flags). Per the source README: 30 s discharge pulse, 40 s rest, 10 s
  regen pulse, discharge to the next 10 % SOC step, 1 h rest, repeated until empty.
  Source: ORNL, Gavin Wiggins, Srikanth Allu and Hsin Wang, "Battery cell data from a 2013 Nissan
  Leaf", doi:10.5281/zenodo.2580327. Licence: MIT (Copyright (c) 2019 batterysim; full text in
  `maps/LICENSE-nissan-leaf-cell.txt`). Used for battery-fitting tests only.
""")
    print("tests/data: HPPC log copied")


# ---------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shared", type=Path, default=None,
                    help="reference data folder (default: ../shared/data relative to the repository root)")
    ap.add_argument("--out", type=Path, default=REPO, help="repository root to write into (default: this repo)")
    args = ap.parse_args(argv)
    shared = (args.shared if args.shared is not None else REPO / ".." / "shared" / "data").resolve()
    if not (shared / "PROVENANCE.md").is_file():
        fail(f"{shared} does not look like the reference data folder (no PROVENANCE.md)")
    out = args.out.resolve()
    convert_cycles(shared, out)
    convert_maps(shared, out)
    convert_test_data(shared, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
