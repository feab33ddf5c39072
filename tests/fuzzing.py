"""Hostile inputs for the ``qsim`` program and the judge of what it does with them.

Shared by the suite's fuzz test (``tests/cli/test_fuzz.py``, Hypothesis, about a minute) and the
longer campaign (``python scripts/fuzz.py --minutes 10``). Each *family* makes one case from a
random generator: input files in a temporary folder and the command line that reads them. The case
runs through the installed ``qsim`` in a subprocess with a timeout (a hang must be caught, and a
crash of the interpreter is a signal), and :func:`judge` says what was wrong, or ``None``:

* exit 0: stdout is JSON whose every number is finite, the audit closes (``|residual| ≤ 1e-9`` of
  the throughput), the SOC lies within the battery's window, no loss line of a component with
  η ≤ 1 is negative; stderr holds only ``Warning:`` lines;
* exit 1 (3 for ``--strict``, 4 for a moved baseline): exactly one ``Error:`` line on stderr and nothing
  else, and not an ``internal error`` (an exception qsim did not expect: a bug);
* exit 2 (a command-line usage error): click's ``Usage:``/``Try`` lines, then one ``Error:`` line;
* never a traceback, a hang (over :data:`TIMEOUT_S`) or a signal.
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

TIMEOUT_S = 30.0
ROOT = Path(__file__).resolve().parent.parent

#: loss lines of components whose efficiency is at most 1: never negative
NON_NEGATIVE = ("rolling", "friction_brakes", "final_drive", "gearbox", "motor", "generator", "engine",
                "battery_internal", "battery_coulombic", "clutch_slip", "alternator", "lv_battery_internal",
                "accessories")


def qsim_command() -> list[str]:
    """The installed ``qsim`` program (next to this interpreter), else ``python -m qsim``."""
    exe = Path(sys.executable).parent / "qsim"
    if exe.exists():
        return [str(exe)]
    found = shutil.which("qsim")
    return [found] if found else [sys.executable, "-m", "qsim"]


@dataclass
class Case:
    family: str
    args: list[str]
    folder: Path
    soc_window: tuple[float, float] = (0.0, 1.0)
    junit: Path | None = None
    notes: dict[str, Any] = field(default_factory=dict)


@dataclass
class Outcome:
    case: Case
    returncode: int | None
    stdout: str
    stderr: str
    elapsed_s: float
    problem: str | None  # None: fine

    @property
    def kind(self) -> str:
        """ok, traceback, hang, signal, misleading (exit 0, numbers wrong), message (not one Error line)."""
        if self.problem is None:
            return "ok"
        return self.problem.split(":", 1)[0]


def run_case(case: Case, timeout_s: float = TIMEOUT_S) -> Outcome:
    import time

    env = {**os.environ, "PYTHONWARNINGS": "default", "COLUMNS": "120"}
    env.pop("QSIM_DEBUG", None)
    t0 = time.perf_counter()
    try:
        p = subprocess.run([*qsim_command(), *case.args], cwd=case.folder, capture_output=True, text=True,
                           timeout=timeout_s, env=env, check=False, errors="replace")
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        return Outcome(case, None, out, err, time.perf_counter() - t0, f"hang: no exit within {timeout_s:g} s")
    elapsed = time.perf_counter() - t0
    problem = judge(case, p.returncode, p.stdout, p.stderr)
    if problem is None and p.returncode == 0 and case.family == "sweep":
        problem = _check_sweep(case)
    return Outcome(case, p.returncode, p.stdout, p.stderr, elapsed, problem)


def _check_sweep(case: Case) -> str | None:
    """A finished sweep's rows: each an error, or totals that pass :func:`_check_success`."""
    import pyarrow.parquet as pq

    out = case.folder / "out"
    if not out.is_dir():
        return "misleading: the sweep exited 0 without its dataset"
    try:
        rows = pq.read_table(out).to_pylist()
    except Exception as exc:  # noqa: BLE001
        return f"misleading: the sweep's dataset is unreadable ({type(exc).__name__})"
    for row in rows:
        if row.get("error") is not None:
            continue
        doc = {k: v for k, v in row.items() if not k.startswith("loss_")}
        doc["losses_j"] = {k[5:-2]: v for k, v in row.items() if k.startswith("loss_") and k.endswith("_j")}
        for k in ("cs_factor", "fuel_cs_corrected_j", "fuel_cs_corrected_l_per_100km", "trace_miss_worst_time_s"):
            if doc.get(k) is None:
                doc.pop(k, None)
        problem = _check_success(Case("sweep", [], case.folder, soc_window=(0.0, 1.0)), json.dumps(doc))
        if problem:
            return f"{problem} (variant {row.get('variant')})"
    return None


def judge(case: Case, rc: int, stdout: str, stderr: str) -> str | None:
    """What is wrong with this exit (module docstring), or None."""
    if "Traceback (most recent call last)" in stderr or "Traceback (most recent call last)" in stdout:
        return "traceback: " + stderr.strip().splitlines()[-1][:200] if stderr.strip() else "traceback"
    if rc < 0:
        return f"signal: {-rc}"
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    if rc == 0:
        other = [ln for ln in lines if not ln.startswith(("Warning: ", "plot written", "wrote "))
                 and not (case.family == "sweep" and "variants/s" in ln)]  # (a sweep's progress bar)
        if other:
            return f"message: exit 0 with stderr {other[0][:200]!r}"
        return _check_success(case, stdout)
    if rc == 2:
        errors = [ln for ln in lines if ln.startswith("Error: ")]
        rest = [ln for ln in lines if not ln.startswith(("Error: ", "Usage: ", "Try ", "  ")) and ln.strip()]
        if len(errors) != 1 or rest or not lines[-1].startswith("Error: "):
            return f"message: usage error without one Error: line: {lines[-3:]!r}"[:300]
        return None
    if rc in (1, 3, 4, 130, 143):
        if rc in (3, 4):  # --strict's trace miss, qsim check's moved lines: a result, not an error
            return None if not any(ln.startswith("Error: ") for ln in lines) else "message: an error with exit 3/4"
        if len(lines) != 1 or not lines[0].startswith("Error: "):
            return f"message: exit {rc} without exactly one Error: line: {lines[:3]!r}"[:300]
        if lines[0].startswith("Error: internal error"):
            return f"internal: {lines[0][:200]}"
        return None
    return f"message: unexpected exit code {rc}"


def _numbers(node: Any, path: str = "") -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _numbers(v, f"{path}.{k}" if path else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _numbers(v, f"{path}[{i}]")
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        out.append((path, float(node)))
    return out


def _check_success(case: Case, stdout: str) -> str | None:
    if case.notes.get("json") is False:
        return None
    try:
        doc = json.loads(stdout, parse_constant=lambda c: float("nan"))
    except ValueError:
        return f"misleading: exit 0 without JSON on stdout: {stdout[:120]!r}"
    for path, x in _numbers(doc):
        if not math.isfinite(x):
            return f"misleading: {path} = {x}"
    if case.junit is not None and case.junit.exists():
        try:
            ET.parse(case.junit)
        except ET.ParseError as exc:
            return f"misleading: the JUnit XML is not well-formed ({exc})"
    runs = doc if isinstance(doc, list) else [doc]
    for s in runs:
        if not isinstance(s, dict) or "balance_residual_j" not in s:
            continue
        thr = s.get("throughput_j")
        res = s.get("balance_residual_j")
        if thr is None or res is None:
            return "misleading: a run without throughput or residual (NaN totals)"
        if abs(res) > 1e-9 * abs(thr) + 1e-6:
            return f"misleading: audit residual {res:g} J of {thr:g} J"
        for line in NON_NEGATIVE:
            v = (s.get("losses_j") or {}).get(line)
            if v is not None and v < -1e-9 * abs(thr) - 1e-6:
                return f"misleading: negative loss {line} = {v:g} J"
        lo, hi = case.soc_window
        for key in ("soc_start", "soc_end", "soc_min_reached", "soc_max_reached"):
            v = s.get(key)
            if v is not None and not lo - 1e-9 <= v <= hi + 1e-9:
                return f"misleading: {key} = {v:g} outside the window [{lo:g}, {hi:g}]"
        for key in ("distance_m", "duration_s"):
            v = s.get(key)
            if v is not None and v < 0:
                return f"misleading: {key} = {v:g}"
    return None


# ---------------------------------------------------------------------------------- hostile values

NUMBERS = ["inf", "-inf", "nan", "1e308", "-1e308", "1e300", "1e20", "-1", "0", "0.0", "-0.0", "1e-300",
           "5e-324", "1", "2", "100", "1e6", "12345678901234567890", "9" * 400, "-9" * 3]
TOML_VALUES = NUMBERS + ['"2.22"', '""', "true", "false", "[]", "[1, 2]", "{}", '"' + "x" * 200_000 + '"',
                         '"\\u0000"', '"a\\nb"', "1979-05-27T07:32:00Z", "[[[[1]]]]"]
CSV_CELLS = NUMBERS + ["", "abc", "1,5", "0x10", "1e", "--1", " 3 ", "NaN", "Infinity", "x" * 140_000, "1_000",
                       "\u00a0", "١٢"]


def _deep_toml(depth: int) -> str:
    return "x = " + "[" * depth + "1" + "]" * depth + "\n"


def _bundled(kind: str, name: str) -> Path:
    from qsim.io.resources import data_dir

    return data_dir(kind) / name


def _leaves(node: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in node.items():
        if isinstance(v, dict):
            out += _leaves(v, f"{prefix}{k}.")
        else:
            out.append(prefix + k)
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def dump_toml(doc: dict[str, Any], raw: dict[str, str] | None = None) -> str:
    """``doc`` as TOML; ``raw``: dotted keys whose value is written as the given TOML text."""
    raw = raw or {}
    lines: list[str] = []

    def table(prefix: str, node: dict[str, Any]) -> None:
        scalars = {k: v for k, v in node.items() if not isinstance(v, dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            key = f"{prefix}.{k}" if prefix else k
            lines.append(f"{k} = {raw[key] if key in raw else _toml_value(v)}")
        for k, v in node.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}" if prefix else k, v)

    table("", doc)
    return "\n".join(lines) + "\n"


VEHICLES = ("compact_bev", "lev_trike", "midsize_conventional", "series_hev", "bolt_ev_coastdown",
            "midsize_conventional_powernet")
SHORT_CYCLES = ("udds", "us06", "hwfet", "nycc", "ece15", "japan_10_15")


def _soc_window(doc: dict[str, Any]) -> tuple[float, float]:
    b = doc.get("battery") if isinstance(doc, dict) else None
    if not isinstance(b, dict):
        return (0.0, 1.0)
    lo, hi = b.get("soc_min", 0.0), b.get("soc_max", 1.0)
    ok = all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in (lo, hi))
    return (float(lo), float(hi)) if ok else (0.0, 1.0)


def vehicle_case(rng: random.Random, folder: Path) -> Case:
    """A bundled vehicle with one to three keys made hostile (or the file itself)."""
    name = rng.choice(VEHICLES)
    text = _bundled("vehicles", f"{name}.toml").read_text(encoding="utf-8")
    doc = tomllib.loads(text)
    raw: dict[str, str] = {}
    how = rng.random()
    if how < 0.08:
        out = rng.choice([_deep_toml(rng.choice([50, 500, 3000])), "", "\x00\x01", text[: rng.randrange(len(text))],
                          text.replace("=", "==", 1), "x" * 200_000 + "\n" + text])
    else:
        leaves = _leaves(doc)
        for _ in range(rng.randint(1, 3)):
            key = rng.choice(leaves)
            r = rng.random()
            if r < 0.7:
                raw[key] = rng.choice(TOML_VALUES)
            elif r < 0.8:  # delete it
                parts = key.split(".")
                node = doc
                for p in parts[:-1]:
                    node = node[p]
                node.pop(parts[-1], None)
                leaves = _leaves(doc)
            elif r < 0.9:  # an unknown key next to it
                raw[key.rsplit(".", 1)[0] + ".bogus_key" if "." in key else "bogus_key"] = "1"
                parts = key.split(".")
                node = doc
                for p in parts[:-1]:
                    node = node[p]
                node["bogus_key"] = 1
            else:  # a plausible but extreme number
                raw[key] = repr(rng.choice([-1.0, 0.0, 1e-9, 1e9, 1e12]) * rng.choice([1, 3.7]))
        out = dump_toml(doc, raw)
    path = folder / "v.toml"
    path.write_text(out, encoding="utf-8", errors="surrogatepass")
    args = ["run", "v.toml", rng.choice(SHORT_CYCLES), "--format", "json"]
    if rng.random() < 0.3:
        args += ["--trace-miss", "follow"]
    return Case("vehicle", args, folder, soc_window=_soc_window(doc))


def _csv(rows: list[list[str]]) -> str:
    return "\n".join(",".join(r) for r in rows) + "\n"


def map_case(rng: random.Random, folder: Path) -> Case:
    """A map or table file (motor efficiency, engine fuel, cell table, envelope) made hostile."""
    kind = rng.choice(["motor_map", "envelope", "fuel_map", "cell"])
    if kind in ("motor_map", "envelope"):
        vehicle, key = "compact_bev", ("motor.efficiency_map" if kind == "motor_map" else "motor.envelope")
    elif kind == "fuel_map":
        vehicle, key = "midsize_conventional", "engine.fuel_map"
    else:
        vehicle, key = "compact_bev", "battery.cell"
    doc = tomllib.loads(_bundled("vehicles", f"{vehicle}.toml").read_text(encoding="utf-8"))
    sec, leaf = key.split(".")
    src = _bundled("maps", f"{doc[sec][leaf]}.csv")
    lines = src.read_text(encoding="utf-8").splitlines()
    rows = [ln.split(",") for ln in lines if ln and not ln.startswith("#")]
    how = rng.random()
    if how < 0.1:
        text = rng.choice(["", "\n", rows and ",".join(rows[0]) + "\n", "\x00", "a,b,c\n1,2,3\n"])
    else:
        body = rows[1:]
        for _ in range(rng.randint(1, 4)):
            r = rng.random()
            if r < 0.6 and body:
                i, j = rng.randrange(len(body)), rng.randrange(len(body[0]))
                body[i][j] = rng.choice(CSV_CELLS)
            elif r < 0.75 and body:
                body = body[: rng.randrange(len(body))]
            elif r < 0.85 and body:
                j = rng.randrange(len(body[0]))
                sign = rng.choice([-1.0, 1.0, 0.0])
                for row in body:
                    try:
                        row[j] = repr(sign * abs(float(row[j])))
                    except ValueError:
                        pass
            else:
                body = body + [list(body[0])] if body else body
        text = _csv([rows[0]] + body)
    (folder / "m.csv").write_text(text, encoding="utf-8")
    doc[sec][leaf] = "m.csv"
    (folder / "v.toml").write_text(dump_toml(doc), encoding="utf-8")
    return Case("map", ["run", "v.toml", "udds", "--format", "json"], folder, soc_window=_soc_window(doc))


def cycle_case(rng: random.Random, folder: Path) -> Case:
    """A cycle CSV with hostile columns and values, on a bundled vehicle."""
    n = rng.choice([2, 3, 10, 60, 600])
    t = [float(k) for k in range(n)]
    v = [max(0.0, 15.0 + 10.0 * math.sin(k / 9.0)) for k in range(n)]
    cols: dict[str, list[str]] = {"time_s": [repr(x) for x in t], "speed_mps": [repr(x) for x in v]}
    r = rng.random()
    if r < 0.15:
        cols["grade"] = [repr(rng.uniform(-0.3, 0.3)) for _ in range(n)]
    elif r < 0.3:
        cols["wind_mps"] = [repr(rng.uniform(-20, 20)) for _ in range(n)]
    elif r < 0.4:
        cols["gear"] = [str(rng.randint(0, 6)) for _ in range(n)]
    elif r < 0.45:
        cols["elevation_m"] = [repr(100.0 + k) for k in range(n)]
    for _ in range(rng.randint(0, 3)):
        c = rng.choice(list(cols))
        cols[c][rng.randrange(n)] = rng.choice(CSV_CELLS)
    if rng.random() < 0.1:  # a whole column scaled beyond belief
        c = rng.choice(list(cols))
        cols[c] = [repr(float(x) * 1e300) if _is_float(x) else x for x in cols[c]]
    header = list(cols)
    if rng.random() < 0.1:
        header[rng.randrange(len(header))] = rng.choice(["speed_kmh", "speed_mph", "time_s", "", "x" * 300])
    text = _csv([header] + [[cols[c][k] for c in cols] for k in range(n)])
    if rng.random() < 0.05:
        text = rng.choice(["", "time_s,speed_mps\n", "\ufeff" + text, text.replace("\n", "\r\n"), text[:len(text) // 2]])
    (folder / "c.csv").write_text(text, encoding="utf-8", errors="surrogatepass")
    vehicle = rng.choice(VEHICLES)
    args = ["run", vehicle, "c.csv", "--format", "json"]
    if rng.random() < 0.4:
        args += ["--trace-miss", "follow"]
    if rng.random() < 0.1:
        args = ["run", vehicle, "+".join(["c.csv"] * rng.choice([2, 40])), "--format", "json"]
    doc = tomllib.loads(_bundled("vehicles", f"{vehicle}.toml").read_text(encoding="utf-8"))
    return Case("cycle", args, folder, soc_window=_soc_window(doc))


def _is_float(x: str) -> bool:
    try:
        float(x)
    except ValueError:
        return False
    return True


def trip_case(rng: random.Random, folder: Path) -> Case:
    """A recorded trip (GPX or CSV) with hostile points, imported with random options."""
    n = rng.choice([1, 2, 5, 40, 200])
    lat0, lon0 = 48.1, 11.5
    if rng.random() < 0.5:
        pts = []
        for k in range(n):
            lat, lon = repr(lat0 + 1e-4 * k), repr(lon0 + 1e-4 * k)
            tm, ele = f"2024-05-01T10:{k // 60 % 60:02d}:{k % 60:02d}Z", repr(500.0 + 0.1 * k)
            if rng.random() < 0.05:
                which = rng.choice(["lat", "lon", "tm", "ele"])
                bad = rng.choice(["abc", "", "nan", "inf", "1e308", "-999", "2024-13-45T99:99:99Z"])
                lat, lon, tm, ele = [bad if w == which else x for w, x in
                                     zip(("lat", "lon", "tm", "ele"), (lat, lon, tm, ele))]
            pts.append(f'<trkpt lat="{lat}" lon="{lon}"><ele>{ele}</ele><time>{tm}</time></trkpt>')
        text = ('<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>'
                + "".join(pts) + "</trkseg></trk></gpx>")
        if rng.random() < 0.1:
            text = rng.choice([text[: len(text) // 2], "<gpx>" * 2000, "<notgpx/>", ""])
        name = "t.gpx"
    else:
        rows = [["time_s", "lat", "lon", "alt"]]
        for k in range(n):
            rows.append([repr(float(k)), repr(lat0 + 1e-4 * k), repr(lon0 + 1e-4 * k), repr(500.0 + 0.1 * k)])
        for _ in range(rng.randint(0, 3)):
            if n:
                rows[1 + rng.randrange(n)][rng.randrange(4)] = rng.choice(CSV_CELLS)
        text = _csv(rows)
        name = "t.csv"
    (folder / name).write_text(text, encoding="utf-8", errors="surrogatepass")
    args = ["trip", "import", name, "-o", "out.csv"]
    for opt in ("--smooth-s", "--grade-window-m", "--max-grade", "--max-speed-mps", "--gap-s"):
        if rng.random() < 0.2:
            args += [opt, rng.choice(NUMBERS[:12] + ["abc"])]
    return Case("trip", args, folder, notes={"json": False})


SWEEP_KEYS = ("chassis.mass_kg", "road_load.drag_coefficient", "battery.cells_series", "wheel.radius_m",
              "battery.soc_init", "final_drive.ratio", "no_such.key", "chassis", "motor.model")


def sweep_case(rng: random.Random, folder: Path) -> Case:
    """A sweep (command line or sweep file) with hostile specs, seeds and sample counts."""
    key = rng.choice(SWEEP_KEYS)
    spec = rng.choice(["1200,1400", "1e308,-1e308", "-1e308:1e308:1", "1:2:0", "1:2:inf", "nan,1", "uniform(1,2)",
                       "normal(1500,-5)", "normal(1,1e308)", "uniform(2,1)", "1:3:1", "0", "-5", "'text'",
                       "true,false", "", ",", "1:2", "1e6", "0.5,0.9"])
    if rng.random() < 0.3:
        conf = {"vehicle": rng.choice(["compact_bev", 5, ""]), "cycles": rng.choice([["udds"], "udds", [1], []]),
                "seed": rng.choice([0, -1, 2 ** 70, "x", 1.5]), "samples": rng.choice([None, 2, 0, -3, "x"]),
                "combine": rng.choice(["grid", "zip", "sample", "bogus"])}
        lines = [f"{k} = {_toml_value(v)}" for k, v in conf.items() if v is not None]
        lines += ["[set]", f"{json.dumps(key)} = {json.dumps(spec)}"]
        (folder / "s.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")
        args = ["sweep", "--sweep-file", "s.toml", "-o", "out", "--workers", "1"]
    else:
        args = ["sweep", "compact_bev", "udds", "--set", f"{key}={spec}", "-o", "out", "--workers", "1"]
        if rng.random() < 0.3:
            args += ["--sample", rng.choice(["2", "0", "-1", "x"]), "--seed", rng.choice(["0", "-1", "1e3", str(2 ** 64)])]
    return Case("sweep", args, folder, notes={"json": False})


def baseline_case(rng: random.Random, folder: Path) -> Case:
    """A small baseline file made hostile, checked with ``qsim check`` (and its JUnit XML)."""
    entry = {"vehicle": "lev_trike", "cycle": "nycc",
             "totals": {"battery_j": 1.0e5, "losses_j.aero": 2.0e4, "soc_end": 0.6}}
    doc: dict[str, Any] = {"qsim_kind": "baseline", "format_version": 1, "qsim_version": "0",
                           "entries": [entry]}
    text = None
    r = rng.random()
    if r < 0.15:
        entry["totals"]["battery_j"] = rng.choice([10 ** 400, "1", None, True, [1], {"a": 1}])
    elif r < 0.3:
        text = json.dumps(doc).replace("100000.0", rng.choice(["Infinity", "NaN", "-Infinity", "1e999"]))
    elif r < 0.45:
        entry[rng.choice(["vehicle", "cycle", "vehicle_name"])] = rng.choice([5, [1], None, "a\x01b", "\x1b[31m", "é" * 3,
                                                                             "x" * 5000, ""])
    elif r < 0.55:
        text = "[" * rng.choice([100, 5000]) + "]" * 3
    elif r < 0.65:
        text = rng.choice(["", "{", "null", "[]", '{"qsim_kind": "baseline"}', "\x00"])
    elif r < 0.75:
        doc["entries"] = rng.choice([[], {}, "x", [1], [entry] * 3])
    else:
        entry["totals"][rng.choice(["battery_j", "soc_end", "new\x07line"])] = rng.uniform(-1e6, 1e6)
    (folder / "b.json").write_text(text if text is not None else json.dumps(doc), encoding="utf-8")
    args = ["check", "b.json", "--format", "json", "--junit", "j.xml"]
    if rng.random() < 0.3:
        args += ["--rtol", rng.choice(["inf", "nan", "-1", "0", "1e308"])]
    return Case("baseline", args, folder, junit=folder / "j.xml", notes={"json": True})


FAMILIES: dict[str, Callable[[random.Random, Path], Case]] = {
    "vehicle": vehicle_case, "map": map_case, "cycle": cycle_case, "trip": trip_case, "sweep": sweep_case,
    "baseline": baseline_case,
}
