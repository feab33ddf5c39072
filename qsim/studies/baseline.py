"""CI regression on cycle energy totals: record a baseline once, check later runs against it.

:func:`record` runs every vehicle × cycle and keeps the totals of :meth:`Result.summary`
(energies, distance, SOC, trace miss) with every loss (``losses_j.<line>``) and source
(``sources_j.<line>``) line, plus qsim's version and the SHA-256 of each vehicle and cycle file.
:func:`check` re-runs the same pairs and compares line by line: a line *moved* when
``|current - baseline| > atol + rtol·|baseline|`` (``atol`` in the line's own SI unit). Lines that
appear only now are reported as notes (a new loss line moves energy out of the others, which then
fail); a changed input hash is a note too, so a report says whether the model or its inputs moved.

The baseline file is JSON (``qsim_kind = "baseline"``). Vehicle and cycle files given as paths are
stored relative to the baseline's folder, so a repository can keep both together.
"""

from __future__ import annotations

import json
import math
import os
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qsim.core.errors import QsimError, read_input_bytes

FORMAT_VERSION = 1
KIND = "baseline"
EXIT_MOVED = 4  # `qsim check`: some totals moved, or a run failed (a check that cannot run exits 1)

#: Scalar totals of Result.summary() recorded and compared.
TOTALS = ("duration_s", "distance_m", "test_mass_kg", "fuel_j", "fuel_g", "fuel_l", "battery_j",
          "battery_terminal_j", "soc_end", "regen_j", "traction_j", "throughput_j", "trace_miss_s")


class BaselineError(QsimError):
    """A baseline file is missing, unreadable or not a baseline."""


def _ref(given: str, kind: str, base_dir: Path) -> str:
    """How an input is stored: a bundled name as is, a path relative to the baseline's folder."""
    p = Path(given).expanduser()
    if p.is_file():
        try:
            return Path(os.path.relpath(p.resolve(), base_dir.resolve())).as_posix()
        except ValueError:  # another drive (Windows)
            return str(p.resolve())
    return given


def _resolve(ref: str, base_dir: Path) -> str:
    p = Path(ref)
    if not p.is_absolute() and (base_dir / p).is_file():
        return str(base_dir / p)
    return ref


def totals_of(summary: dict[str, Any]) -> dict[str, float]:
    """The compared lines of one run, flat: ``battery_j``, ``losses_j.aero`` …"""
    out: dict[str, float] = {}
    for k in TOTALS:
        v = summary.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out[k] = float(v)
    for group in ("losses_j", "sources_j"):
        for k, v in (summary.get(group) or {}).items():
            out[f"{group}.{k}"] = float(v)
    return out


def _run(vehicle: str, cycle: str):
    from qsim.core.cycle import load_cycle
    from qsim.core.simulation import simulate
    from qsim.io.vehicle import load_vehicle

    veh = load_vehicle(vehicle)
    cyc = load_cycle(cycle)
    return veh, cyc, simulate(veh, cyc).summary()


def record(vehicles: list[str], cycles: list[str], output: str | Path | None = None) -> dict[str, Any]:
    """Run every vehicle × cycle and return the baseline document (paths relative to ``output``'s folder)."""
    from qsim._version import __version__

    if not vehicles:
        raise BaselineError("no vehicle given", fix="e.g. qsim baseline compact_bev --cycles udds,hwfet -o b.json")
    if not cycles:
        raise BaselineError("no cycle given", fix="e.g. --cycles udds,hwfet")
    base_dir = Path(output).parent if output is not None else Path(".")
    entries = []
    for v in vehicles:
        for c in cycles:
            veh, cyc, s = _run(v, c)
            entries.append({"vehicle": _ref(v, "vehicles", base_dir), "vehicle_name": veh.name,
                            "vehicle_sha256": veh.sha256, "cycle": _ref(c, "cycles", base_dir),
                            "cycle_name": cyc.name, "cycle_sha256": cyc.sha256, "totals": totals_of(s)})
    return {"qsim_kind": KIND, "format_version": FORMAT_VERSION, "qsim_version": __version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "entries": entries}


def write(doc: dict[str, Any], path: str | Path) -> Path:
    from qsim.io.output import atomic_write

    path = Path(path)
    atomic_write(path, lambda fh: fh.write(json.dumps(doc, indent=1, allow_nan=False) + "\n"), mode="w")
    return path


def load(path: str | Path) -> dict[str, Any]:
    """Read and validate a baseline file."""
    label = str(path)
    if not Path(path).exists():
        raise BaselineError("no such baseline file", file=label, fix="record one with 'qsim baseline'")
    try:
        text = read_input_bytes(path, BaselineError).decode("utf-8")
    except UnicodeDecodeError:
        raise BaselineError("not a qsim baseline (binary data, not JSON text)", file=label,
                            fix="give a file written by 'qsim baseline -o'") from None
    try:
        doc = json.loads(text, parse_constant=_no_constant)
    except _NonFinite as exc:
        raise BaselineError(f"a baseline total is {exc} (a total never moves from it)", file=label,
                            fix="re-record it with 'qsim baseline'") from None
    except RecursionError:
        raise BaselineError("not a qsim baseline (nested too deeply)", file=label,
                            fix="give a file written by 'qsim baseline -o'") from None
    except ValueError:
        raise BaselineError("not a qsim baseline (not JSON)", file=label,
                            fix="give a file written by 'qsim baseline -o'") from None
    if not isinstance(doc, dict) or doc.get("qsim_kind") != KIND:
        raise BaselineError("not a qsim baseline (no qsim_kind = \"baseline\")", file=label,
                            fix="give a file written by 'qsim baseline -o'")
    if doc.get("format_version") != FORMAT_VERSION:
        raise BaselineError(f"baseline format {doc.get('format_version')!r} is not {FORMAT_VERSION}", file=label,
                            fix="re-record it with this qsim's 'qsim baseline'")
    entries = doc.get("entries")
    ok = isinstance(entries, list) and entries and all(
        isinstance(e, dict) and _name(e.get("vehicle")) and _name(e.get("cycle"))
        and all(e.get(k) is None or _name(e[k]) for k in ("vehicle_name", "cycle_name"))
        and isinstance(e.get("totals"), dict) and all(_name(k) for k in e["totals"])
        and all(_number(v) for v in e["totals"].values())
        for e in entries)
    if not ok:
        raise BaselineError("malformed baseline (entries need vehicle and cycle names without control characters, "
                            "and finite numeric totals)", file=label, fix="re-record it with 'qsim baseline'")
    return doc


class _NonFinite(ValueError):
    pass


def _no_constant(name: str) -> float:
    raise _NonFinite(name)  # NaN, Infinity, -Infinity: not JSON (RFC 8259), and no total is one


def _name(x: Any) -> bool:
    """A vehicle, cycle or line name: a non-empty string of printable characters."""
    return isinstance(x, str) and 0 < len(x) <= 4096 and x.isprintable()


def _number(v: Any) -> bool:
    """A total: a finite float, or an integer a float holds (a 400-digit integer overflows)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    if isinstance(v, int):
        return abs(v) < 2 ** 1000
    return math.isfinite(v)


@dataclass
class Moved:
    line: str
    baseline: float | None
    current: float | None

    @property
    def abs_diff(self) -> float:
        if self.baseline is None or self.current is None:
            return math.nan
        return self.current - self.baseline

    @property
    def rel_diff(self) -> float:
        if self.baseline in (None, 0.0) or self.current is None:
            return math.nan
        return (self.current - self.baseline) / abs(self.baseline)

    def as_dict(self) -> dict[str, Any]:
        return {"line": self.line, "baseline": self.baseline, "current": self.current,
                "abs_diff": _finite(self.abs_diff), "rel_diff": _finite(self.rel_diff)}


def _finite(x: float) -> float | None:
    return x if x is not None and math.isfinite(x) else None


@dataclass
class EntryResult:
    vehicle: str
    cycle: str
    status: str  # "ok" | "moved" | "error"
    moved: list[Moved] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    error: str | None = None
    time_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"vehicle": self.vehicle, "cycle": self.cycle, "status": self.status,
                "moved": [m.as_dict() for m in self.moved], "notes": self.notes, "error": self.error,
                "time_s": self.time_s}


@dataclass
class CheckReport:
    path: str
    rtol: float
    atol: float
    entries: list[EntryResult]
    qsim_version: str
    baseline_qsim_version: str

    @property
    def passed(self) -> bool:
        return all(e.status == "ok" for e in self.entries)

    def as_dict(self) -> dict[str, Any]:
        return {"baseline": self.path, "passed": self.passed, "rtol": self.rtol, "atol": self.atol,
                "qsim_version": self.qsim_version, "baseline_qsim_version": self.baseline_qsim_version,
                "n_entries": len(self.entries), "n_moved": sum(e.status == "moved" for e in self.entries),
                "n_errors": sum(e.status == "error" for e in self.entries),
                "entries": [e.as_dict() for e in self.entries]}


def within(current: float, baseline: float, rtol: float, atol: float) -> bool:
    if current == baseline or (math.isnan(current) and math.isnan(baseline)):
        return True  # (an unchanged line passes whatever the tolerances: inf·0 would be NaN)
    return abs(current - baseline) <= atol + rtol * abs(baseline)


def check(path: str | Path, rtol: float = 1e-3, atol: float = 1e-6) -> CheckReport:
    """Re-run a baseline's vehicle × cycle pairs and compare every line (module docstring)."""
    from qsim._version import __version__

    if not (rtol >= 0 and atol >= 0):
        raise BaselineError(f"tolerances must be >= 0 (got rtol={rtol:g}, atol={atol:g})",
                            fix="give --rtol and --atol as numbers >= 0")
    doc = load(path)
    base_dir = Path(path).parent
    results = []
    for e in doc["entries"]:
        t0 = time.perf_counter()
        res = EntryResult(vehicle=e.get("vehicle_name") or e["vehicle"], cycle=e.get("cycle_name") or e["cycle"],
                          status="ok")
        try:
            veh, cyc, s = _run(_resolve(e["vehicle"], base_dir), _resolve(e["cycle"], base_dir))
        except QsimError as exc:
            res.status, res.error = "error", exc.message
            results.append(res)
            continue
        now = totals_of(s)
        for line, old in e["totals"].items():
            new = now.get(line)
            if new is None:
                res.moved.append(Moved(line, float(old), None))
            elif not within(new, float(old), rtol, atol):
                res.moved.append(Moved(line, float(old), new))
        for line in now.keys() - e["totals"].keys():
            res.notes.append(f"new line {line} = {now[line]:.6g}")
        if e.get("vehicle_sha256") and e["vehicle_sha256"] != veh.sha256:
            res.notes.append("vehicle file changed since the baseline")
        if e.get("cycle_sha256") and e["cycle_sha256"] != cyc.sha256:
            res.notes.append("cycle file changed since the baseline")
        if res.moved:
            res.status = "moved"
        res.time_s = time.perf_counter() - t0
        results.append(res)
    return CheckReport(path=str(path), rtol=rtol, atol=atol, entries=results, qsim_version=__version__,
                       baseline_qsim_version=str(doc.get("qsim_version", "")))


def describe(m: Moved) -> str:
    if m.current is None:
        return f"{m.line}: {m.baseline:.9g} → (line missing)"
    rel = m.rel_diff
    pct = f" ({rel * 100:+.4g} %)" if math.isfinite(rel) else ""
    return f"{m.line}: {m.baseline:.9g} → {m.current:.9g}, Δ {m.abs_diff:+.6g}{pct}"


def junit_xml(report: CheckReport) -> str:
    """The report as JUnit XML: one test case per vehicle × cycle."""
    n = len(report.entries)
    failures = sum(e.status == "moved" for e in report.entries)
    errors = sum(e.status == "error" for e in report.entries)
    total_time = sum(e.time_s for e in report.entries)
    suites = ET.Element("testsuites", name="qsim check", tests=str(n), failures=str(failures), errors=str(errors),
                        time=f"{total_time:.3f}")
    suite = ET.SubElement(suites, "testsuite", name=f"qsim check {Path(report.path).name}", tests=str(n),
                          failures=str(failures), errors=str(errors), time=f"{total_time:.3f}")
    props = ET.SubElement(suite, "properties")
    for k, v in (("rtol", report.rtol), ("atol", report.atol), ("qsim_version", report.qsim_version),
                 ("baseline_qsim_version", report.baseline_qsim_version)):
        ET.SubElement(props, "property", name=k, value=str(v))
    for e in report.entries:
        case = ET.SubElement(suite, "testcase", classname=f"qsim.{e.vehicle}", name=e.cycle, time=f"{e.time_s:.3f}")
        if e.status == "moved":
            fail = ET.SubElement(case, "failure", type="moved",
                                 message=f"{len(e.moved)} line(s) moved beyond rtol={report.rtol:g}, "
                                         f"atol={report.atol:g}")
            fail.text = "\n".join([describe(m) for m in e.moved] + e.notes)
        elif e.status == "error":
            err = ET.SubElement(case, "error", type="error", message=e.error or "")
            err.text = e.error
        if e.notes and e.status == "ok":
            ET.SubElement(case, "system-out").text = "\n".join(e.notes)
    ET.indent(suites)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + _xml_chars(ET.tostring(suites, encoding="unicode")) + "\n"


def _xml_chars(text: str) -> str:
    """``text`` with the characters XML 1.0 forbids (control characters but tab and newline, e.g. in
    an error message quoting a file) written as ``\\xNN``, so that the document stays well-formed."""
    return "".join(c if c in "\t\n\r" or (" " <= c and c not in "\ufffe\uffff" and not "\ud800" <= c <= "\udfff")
                   else repr(c)[1:-1] for c in text)
