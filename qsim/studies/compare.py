"""Results for presentation, and side-by-side comparison of several runs.

A :class:`ResultData` is what the presentation layer (``qsim compare``, ``qsim plot``, ``qsim
report``) needs from a run, whether it was just simulated or read back from a saved Parquet file:
the time-series columns (SI names), the summary dict, the units and a way to get the vehicle (for
its maps). :func:`load_item` turns one command-line argument — a saved ``.parquet`` result or a run
spec ``VEHICLE:CYCLE[:STRATEGY]`` — into a :class:`ResultData`; :func:`compare` lines several up:
totals, grouped losses and each line, with differences against the first run.

Energies are kept in J (SI, as in the summary); the table renderer converts to kWh for display.
"""

from __future__ import annotations

import hashlib
import inspect
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from qsim.core.audit import GROUPS, LABELS, SINKS, SOURCES
from qsim.core.errors import OptionError, QsimError

REQUIRED_COLUMNS = ("time_s", "dt_s", "speed_mps", "wheel_power_w", "trace_miss")


# one colour per loss group, shared by the loss bars (qsim.reports.plot_losses) and the Sankey diagram (qsim.reports.sankey)
GROUP_COLORS = {
    "road": "#4c72b0", "brakes": "#da8bc3", "driveline": "#dd8452", "machines": "#55a868", "engine": "#c44e52",
    "accessories": "#8172b3", "battery": "#937860", "stored": "#2a9d8f",
}


# --------------------------------------------------------------------------------------------
# One result


@dataclass(frozen=True)
class ResultData:
    """A run's data as the presentation layer sees it (immutable).

    ``columns`` are the time-series arrays (one value per interval, SI names as in
    :meth:`qsim.core.result.Result.timeseries_arrays`), ``summary`` is :meth:`qsim.core.result.Result.summary`,
    ``extra`` holds optional presentation hooks (``operating_line``: ``{"speed_radps": [...],
    "torque_nm": [...]}`` for a hybrid's optimal engine operating line), ``origin`` is ``"run"`` or
    the path of the Parquet file read.
    """

    label: str
    columns: dict[str, np.ndarray]
    summary: dict[str, Any]
    units: dict[str, str]
    origin: str = "run"
    extra: dict[str, Any] = field(default_factory=dict)
    vehicle_obj: Any = None  # the Vehicle when the run was made in this process
    strategy: str | None = None

    @property
    def name(self) -> str:
        """``vehicle on cycle`` for titles."""
        return f"{self.summary['vehicle']} on {self.summary['cycle']}"

    def has(self, column: str) -> bool:
        return column in self.columns

    @cached_property
    def vehicle_note(self) -> str | None:
        """A note when the vehicle file found differs from the one the run used (else ``None``)."""
        veh = self.vehicle
        want = self.summary.get("vehicle_sha256")
        if want and veh.sha256 and veh.sha256 != want:
            return (f"note: {veh.source} has changed since this result was written "
                    f"(sha256 {veh.sha256[:12]} ≠ {want[:12]}); maps may differ")
        return None

    @cached_property
    def vehicle(self):
        """The vehicle of the run: the in-memory one, else reloaded from ``vehicle_source``.

        A saved result names the vehicle file it was made from; if that file is gone, a bundled
        vehicle of the same name and hash is used. Raises :class:`QsimError` when neither exists.
        """
        if self.vehicle_obj is not None:
            return self.vehicle_obj
        from qsim.io.vehicle import load_vehicle

        source = self.summary.get("vehicle_source") or ""
        if source and Path(source).is_file():
            return load_vehicle(Path(source))
        name = self.summary.get("vehicle", "")
        try:
            veh = load_vehicle(name)
        except QsimError:
            veh = None
        if veh is not None and veh.sha256 == self.summary.get("vehicle_sha256"):
            return veh
        raise QsimError(f"cannot find the vehicle file {source or name!r} this result was made with "
                        "(needed for its maps)", file=self.origin,
                        fix="restore the vehicle file, or re-run and save the result again")


def from_result(result, label: str | None = None, strategy: str | None = None) -> ResultData:
    """Wrap an in-memory :class:`qsim.core.result.Result`."""
    from qsim.core.units import unit_of

    cols = result.timeseries_arrays()
    s = result.summary()
    extra: dict[str, Any] = {}
    hybrid = result.flows.hybrid
    line = hybrid.operating_line if hybrid is not None else None
    if line is not None:
        extra["operating_line"] = _operating_line(line, "run")
    return ResultData(label=label or f"{s['vehicle']}:{s['cycle']}", columns=cols, summary=s,
                      units={k: unit_of(k) for k in cols}, origin="run", extra=extra,
                      vehicle_obj=result.vehicle, strategy=strategy)


def _operating_line(raw: Any, origin: str) -> dict[str, np.ndarray]:
    try:
        w = np.asarray(raw["speed_radps"], dtype=float)
        t = np.asarray(raw["torque_nm"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise QsimError("operating_line must hold speed_radps and torque_nm lists", file=origin,
                        fix="write it as {\"speed_radps\": [...], \"torque_nm\": [...]}") from None
    if w.shape != t.shape or w.ndim != 1:
        raise QsimError("operating_line: speed_radps and torque_nm differ in length", file=origin,
                        fix="give one torque per speed")
    return {"speed_radps": w, "torque_nm": t}


def from_table(table, meta: dict[str, Any], origin: str = "(table)") -> ResultData:
    """Wrap a pyarrow table and metadata as returned by :func:`qsim.io.output.read_result_parquet`."""
    names = table.column_names
    missing = [c for c in REQUIRED_COLUMNS if c not in names]
    if missing:
        raise QsimError(f"not a complete qsim result (no column {', '.join(missing)})", file=origin,
                        fix="give a .parquet written by 'qsim run --output'")
    cols = {n: table.column(n).to_numpy(zero_copy_only=False) for n in names}
    extra: dict[str, Any] = {}
    if "operating_line_json" in meta:
        try:
            raw = json.loads(meta["operating_line_json"])
        except json.JSONDecodeError:
            raise QsimError("operating_line_json metadata is not JSON", file=origin,
                            fix="re-write the result") from None
        extra["operating_line"] = _operating_line(raw, origin)
    elif isinstance(meta.get("operating_line"), dict):
        extra["operating_line"] = _operating_line(meta["operating_line"], origin)
    s = meta["summary"]
    return ResultData(label=Path(origin).name if origin != "(table)" else f"{s['vehicle']}:{s['cycle']}",
                      columns=cols, summary=s, units=dict(meta.get("units", {})), origin=origin, extra=extra)


def read_result(path: str | Path) -> ResultData:
    """Read a saved result (``.parquet`` written by ``qsim run -o``)."""
    from qsim.io.output import read_result_parquet

    p = Path(path)
    if p.suffix.lower() == ".csv":
        raise QsimError("CSV results cannot be read back (they carry no summary)", file=str(p),
                        fix="save the run as .parquet: qsim run VEHICLE CYCLE -o result.parquet")
    table, meta = read_result_parquet(p)
    return from_table(table, meta, origin=str(p))


def as_result_data(obj: Any) -> ResultData:
    """Accept a :class:`ResultData`, a ``Result``, a ``(table, meta)`` pair or a Parquet path."""
    if isinstance(obj, ResultData):
        return obj
    if isinstance(obj, (str, Path)):
        return read_result(obj)
    if isinstance(obj, tuple) and len(obj) == 2:
        return from_table(*obj)
    if hasattr(obj, "timeseries_arrays") and hasattr(obj, "summary"):
        return from_result(obj)
    raise TypeError(f"cannot present a {type(obj).__name__}")


# --------------------------------------------------------------------------------------------
# Run specs


@dataclass(frozen=True)
class RunSpec:
    """``VEHICLE:CYCLE[:STRATEGY]`` from the command line."""

    vehicle: str
    cycle: str
    strategy: str | None = None

    @property
    def label(self) -> str:
        return ":".join(x for x in (self.vehicle, self.cycle, self.strategy) if x)


def parse_spec(text: str) -> RunSpec:
    """Split ``VEHICLE:CYCLE[:STRATEGY]`` (raises :class:`OptionError` when malformed)."""
    parts = text.split(":")
    if len(parts) not in (2, 3) or not all(parts):
        raise OptionError(f"{text!r} is neither a saved result (.parquet) nor VEHICLE:CYCLE[:STRATEGY]",
                          fix="e.g. compact_bev:udds or results/run1.parquet")
    return RunSpec(parts[0], parts[1], parts[2] if len(parts) == 3 else None)


def simulate_accepts_strategy() -> bool:
    """Whether this qsim's :func:`qsim.simulate` takes a ``strategy`` keyword (hybrids)."""
    from qsim.core.simulation import simulate

    return "strategy" in inspect.signature(simulate).parameters


def run_options(strategy: str | None, soc_init: float | None = None, trace_miss: str = "flag") -> dict[str, Any]:
    """Keyword options for :func:`qsim.simulate`; a strategy only where simulate takes one."""
    opts: dict[str, Any] = {"soc_init": soc_init, "trace_miss": trace_miss}
    if strategy is not None:
        if not simulate_accepts_strategy():
            raise OptionError(f"strategy {strategy!r} given, but this qsim has no energy-management "
                              "strategies (simulate() takes no 'strategy')",
                              fix="leave the strategy out; strategies are for hybrid vehicles")
        opts["strategy"] = strategy
    return opts


def run_spec(spec: RunSpec, soc_init: float | None = None, trace_miss: str = "flag") -> ResultData:
    """Simulate a :class:`RunSpec` and wrap the result."""
    from qsim.core.simulation import simulate

    opts = run_options(spec.strategy, soc_init, trace_miss)
    return from_result(simulate(spec.vehicle, spec.cycle, **opts), label=spec.label, strategy=spec.strategy)


def load_item(text: str, soc_init: float | None = None, trace_miss: str = "flag") -> ResultData:
    """One command-line item: a saved ``.parquet`` result (read, not re-run) or a run spec."""
    if text.lower().endswith((".parquet", ".csv")) or (Path(text).is_file() and ":" not in text):
        return read_result(text)
    return run_spec(parse_spec(text), soc_init=soc_init, trace_miss=trace_miss)


# --------------------------------------------------------------------------------------------
# Comparison


@dataclass(frozen=True)
class Row:
    """One compared quantity: its value per run and the differences against the first run."""

    key: str  # e.g. "losses_j.aero", "loss_groups_j.road", "fuel_l_per_100km"
    label: str
    unit: str  # SI unit of ``values`` (J, m, s, kg) or the summary's presentation unit
    kind: str  # "total" | "source" | "group" | "line"
    values: tuple[float | None, ...]
    noise: float = 0.0  # magnitudes up to this are round-off (no relative difference is given)

    @property
    def diffs(self) -> tuple[float | None, ...]:
        """``value - first`` per run (``None`` for the first run or missing values)."""
        base = self.values[0]
        return (None,) + tuple(None if v is None or base is None else v - base for v in self.values[1:])

    @property
    def diffs_pct(self) -> tuple[float | None, ...]:
        """Relative difference against the first run in %, where the first is non-zero."""
        base = self.values[0]
        if base is None or abs(base) <= max(self.noise, 1e-12):
            return (None,) * len(self.values)
        return (None,) + tuple(None if v is None else 100.0 * (v - base) / abs(base) for v in self.values[1:])

    def to_dict(self) -> dict[str, Any]:
        return {"key": self.key, "label": self.label, "unit": self.unit, "kind": self.kind,
                "values": list(self.values), "diff": list(self.diffs), "diff_pct": list(self.diffs_pct)}


@dataclass(frozen=True)
class Comparison:
    """Several runs side by side (the first is the reference for differences)."""

    runs: tuple[ResultData, ...]
    rows: tuple[Row, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``qsim compare --format json``); energies in J."""
        return {
            "reference": self.runs[0].label,
            "runs": [{"label": r.label, "origin": r.origin, "vehicle": r.summary["vehicle"],
                      "cycle": r.summary["cycle"], "strategy": r.strategy, "summary": r.summary}
                     for r in self.runs],
            "rows": [row.to_dict() for row in self.rows],
        }


def source_energy_j(summary: dict[str, Any]) -> float:
    """Energy supplied: the sum of the positive source lines (the "% of source" base)."""
    return float(sum(v for v in summary["sources_j"].values() if v > 0))


TOTALS = (  # (key, label, unit, present when)
    ("distance_m", "distance", "m", None),
    ("duration_s", "duration", "s", None),
    ("test_mass_kg", "test mass", "kg", None),
    ("source_j", "energy supplied (sources)", "J", None),
    ("source_j_per_m", "energy supplied per distance", "J/m", None),
    ("fuel_l_per_100km", "fuel consumption", "L/100km", "fuel_j"),
    ("co2_g_per_km", "CO2", "g/km", "fuel_j"),
    ("battery_j", "battery energy (electrochemical)", "J", "soc_start"),
    ("electric_wh_per_km", "electric consumption", "Wh/km", "soc_start"),
    ("soc_end", "final SOC", "fraction", "soc_start"),
    ("regen_j", "regenerated (machine shaft)", "J", "regen_j"),
    ("trace_miss_s", "trace miss", "s", None),
    ("balance_residual_j", "balance residual", "J", None),
)


def _total(s: dict[str, Any], key: str) -> float | None:
    if key == "source_j":
        return source_energy_j(s)
    if key == "source_j_per_m":
        return source_energy_j(s) / s["distance_m"] if s["distance_m"] > 0 else None
    v = s.get(key)
    return None if v is None else float(v)


def compare(runs: Sequence[ResultData]) -> Comparison:
    """Line up totals, sources, loss groups and loss lines of ``runs`` (the first is the reference).

    A quantity appears when at least one run has it (fuel figures only when some run burns fuel,
    SOC only when some run has a battery, a loss line only when some powertrain has it); runs
    without it show ``None`` (a BEV has no fuel line, not a zero one).
    """
    if len(runs) < 2:
        raise OptionError("compare needs at least two results", fix="give two or more items: A B [C…]")
    sums = [r.summary for r in runs]
    # energies below a billionth of the largest source energy are round-off (e.g. the kinetic line of
    # a cycle that starts and ends at rest): no relative difference is computed against them
    noise_j = 1e-9 * max(source_energy_j(s) for s in sums)
    rows: list[Row] = []
    for key, label, unit, when in TOTALS:
        if when is not None and not any(s.get(when) for s in sums):
            continue
        rows.append(Row(key, label, unit, "total", tuple(_total(s, key) for s in sums),
                        noise_j if unit == "J" else 0.0))
    for src in SOURCES:
        if any(src in s["sources_j"] for s in sums):
            rows.append(Row(f"sources_j.{src}", LABELS.get(src, src), "J", "source",
                            tuple(s["sources_j"].get(src) for s in sums), noise_j))
    for group, lines in GROUPS.items():
        present = [k for k in lines if any(k in s["losses_j"] for s in sums)]
        if not present:
            continue
        rows.append(Row(f"loss_groups_j.{group}", group, "J", "group",
                        tuple(sum(s["losses_j"].get(k, 0.0) for k in present)
                              if any(k in s["losses_j"] for k in present) else None for s in sums), noise_j))
        for k in present:
            rows.append(Row(f"losses_j.{k}", LABELS.get(k, k), "J", "line",
                            tuple(s["losses_j"].get(k) for s in sums), noise_j))
    # a loss line outside GROUPS (a newer core) must not vanish from the comparison
    grouped = {k for ls in GROUPS.values() for k in ls}
    for k in sorted({k for s in sums for k in s["losses_j"]} - grouped, key=_sink_order):
        rows.append(Row(f"losses_j.{k}", LABELS.get(k, k), "J", "line",
                        tuple(s["losses_j"].get(k) for s in sums), noise_j))
    return Comparison(runs=tuple(runs), rows=tuple(rows))


def _sink_order(name: str) -> tuple[int, str]:
    return (SINKS.index(name) if name in SINKS else len(SINKS), name)


# --------------------------------------------------------------------------------------------
# Display units (tables and reports)


def display(value: float | None, unit: str) -> tuple[float | None, str]:
    """Convert an SI value to its display unit: J → kWh, m → km, J/m → Wh/km, fraction → %."""
    if value is None:
        return None, unit
    if unit == "J":
        return value / 3.6e6, "kWh"
    if unit == "m":
        return value / 1000.0, "km"
    if unit == "J/m":
        return value / 3.6, "Wh/km"
    if unit == "fraction":
        return 100.0 * value, "%"
    return value, unit


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (for the report's list of inputs)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()
