"""Design sweeps: parameter specs, combination, and a resumable Parquet dataset of results.

A sweep is one vehicle, one or more cycles and a set of TOML keys, each with a SPEC:

* a list ``a,b,c`` (numbers, ``true``/``false`` or names such as a map file),
* a range ``start:stop:step`` (``stop`` included when the steps land on it; integers stay integers),
* a distribution for sampling: ``normal(mu,sigma)`` (σ > 0) or ``uniform(a,b)`` (a < b).

Combination: ``grid`` (Cartesian product, the first key varying slowest), ``zip`` (the i-th value of
every key) or ``sample`` (``N`` variants by Latin hypercube sampling, seeded: each key's range of
probability is cut into ``N`` equal strata, each stratum used once, in an independent random order
per key; McKay, Beckman & Conover 1979, *Technometrics* 21(2)). Lists and ranges are sampled as
discrete uniform distributions over their values.

The result is a Parquet *dataset*: a folder with a ``_sweep.json`` manifest and part files
``part-<first>-<end>.parquet``, each holding every cycle's rows of a fixed block of variants and
written atomically (temporary file, then rename), so an interrupted sweep keeps every finished part.
``resume`` re-runs only the blocks whose part is missing; the manifest's fingerprint (vehicle and
cycle hashes, parameter specs, combination, seed) must match, so a dataset of another sweep is
refused. One row per variant × cycle: ``variant``, ``cycle``, the varied keys (columns named by the
dotted key), the totals of :func:`qsim.sweeps.variants.summaries` and ``error`` (null unless the variant
failed; a failing variant does not stop the sweep).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qsim.kernels import choice as kernels
from qsim.core.cycle import Cycle, discretise, load_cycle
from qsim.core.errors import QsimError, VehicleError, did_you_mean
from qsim.io.output import atomic_write
from qsim.core.units import unit_of
from qsim.sweeps.variants import Plan, evaluate_group, make_plan, summary_columns
from qsim.io.vehicle import Vehicle, load_vehicle

FORMAT_VERSION = 1
MANIFEST = "_sweep.json"
MODES = ("grid", "zip", "sample")
MAX_VARIANTS = 10_000_000
PART_RE = re.compile(r"^part-(\d{9})-(\d{9})\.parquet$")


class SweepError(QsimError):
    """A sweep definition, its output folder or its executor is invalid."""


# --------------------------------------------------------------------------------------------
# Parameter specs


@dataclass(frozen=True)
class Param:
    """One varied key: ``kind`` is ``list``, ``range``, ``normal`` or ``uniform``."""

    key: str
    kind: str
    values: tuple = ()  # list and range
    args: tuple[float, ...] = ()  # distributions
    text: str = ""

    @property
    def is_distribution(self) -> bool:
        return self.kind in ("normal", "uniform")

    def levels(self) -> tuple[list[Any], list[int]]:
        """The distinct values (first occurrence first) and the position of each given value among
        them: a grid and a sample combine the distinct values, a zip pairs the values as given."""
        return distinct_values(self.values)

    def canonical(self) -> list:
        return [self.key, self.kind, list(self.values) if not self.is_distribution else list(self.args)]


_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?inf$", re.IGNORECASE)
_DIST = re.compile(r"^\s*([a-z_]+)\s*\((.*)\)\s*$", re.IGNORECASE)
DISTRIBUTIONS = {"normal": ("mu", "sigma"), "uniform": ("a", "b")}


def parse_value(text: str) -> Any:
    """One list item: an int, a float, ``true``/``false``, or a (possibly quoted) string."""
    s = text.strip()
    if len(s) >= 2 and s[0] == s[-1] and s[0] in "'\"":
        return s[1:-1]
    if s.lower() in ("true", "false"):
        return s.lower() == "true"
    if _INT.match(s):
        return int(s)
    if _FLOAT.match(s):
        return float(s)
    return s


def _number(text: str, what: str, key: str) -> float:
    v = parse_value(text)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SweepError(f"--set {key}: {what} must be a number (got {text.strip()!r})",
                         fix="e.g. --set chassis.mass_kg=1200:1800:100")
    return v


def parse_spec(key: str, spec: Any) -> Param:
    """Parse the SPEC of ``key`` (a string, or from a sweep file also a list or a single value)."""
    if not key or any(not part for part in key.split(".")):
        raise SweepError(f"--set needs KEY=SPEC with a dotted key (got {key!r})",
                         fix="e.g. --set chassis.mass_kg=1200,1400")
    if isinstance(spec, list):
        if not spec:
            raise SweepError(f"{key}: empty list of values", fix="give at least one value")
        return Param(key, "list", tuple(spec), text=json.dumps(spec))
    if not isinstance(spec, str):
        return Param(key, "list", (spec,), text=json.dumps(spec))
    text = spec.strip()
    if not text:
        raise SweepError(f"--set {key}: empty SPEC", fix="give a list a,b,c, a range start:stop:step, "
                         "normal(mu,sigma) or uniform(a,b)")
    m = _DIST.match(text)
    if m:
        name = m.group(1).lower()
        if name not in DISTRIBUTIONS:
            hint = did_you_mean(name, DISTRIBUTIONS)
            raise SweepError(f"--set {key}: unknown distribution {name!r}",
                             fix=(hint + " " if hint else "") + "use normal(mu,sigma) or uniform(a,b)")
        parts = [p for p in m.group(2).split(",")]
        names = DISTRIBUTIONS[name]
        if len(parts) != len(names) or any(not p.strip() for p in parts):
            raise SweepError(f"--set {key}: {name} takes {len(names)} parameters ({', '.join(names)}), "
                             f"got {text!r}", fix=f"e.g. {name}(1500,50)")
        a, b = (float(_number(p, f"{name} parameter {n}", key)) for p, n in zip(parts, names))
        if not (math.isfinite(a) and math.isfinite(b)):
            raise SweepError(f"--set {key}: {name} parameters must be finite (got {text!r})")
        if name == "normal" and not b > 0:
            raise SweepError(f"--set {key}: normal(mu,sigma) needs sigma > 0 (got {b:g})")
        if name == "uniform" and not a < b:
            raise SweepError(f"--set {key}: uniform(a,b) needs a < b (got {a:g}, {b:g})")
        return Param(key, name, args=(a, b), text=text)
    if ":" in text and not (text[0] in "'\"" and text[-1] == text[0]):
        parts = text.split(":")
        if len(parts) != 3:
            raise SweepError(f"--set {key}: a range is start:stop:step (got {text!r})", fix="e.g. 1200:1800:100")
        start, stop, step = (_number(p, w, key) for p, w in zip(parts, ("start", "stop", "step")))
        return Param(key, "range", tuple(_range(key, start, stop, step)), text=text)
    items = text.split(",")
    if any(not s.strip() for s in items):
        raise SweepError(f"--set {key}: empty item in the list {text!r}", fix="e.g. 1200,1400,1600")
    return Param(key, "list", tuple(parse_value(s) for s in items), text=text)


def distinct_values(values: Sequence[Any]) -> tuple[list[Any], list[int]]:
    """The distinct ``values`` in the order they first appear, and the index of each value among
    them. Values of different types are different (``1``, ``1.0`` and ``true``). One dictionary
    lookup a value; values that cannot be hashed (a TOML array or table) are compared one by one."""
    out: list[Any] = []
    index: list[int] = []
    seen: dict[tuple[type, Any], int] = {}
    for v in values:
        key = (type(v), v)
        try:
            j = seen.get(key)
        except TypeError:  # unhashable
            j = next((i for i, w in enumerate(out) if type(w) is type(v) and w == v), None)
            key = None
        if j is None:
            j = len(out)
            out.append(v)
            if key is not None:
                seen[key] = j
        index.append(j)
    return out, index


def _range(key: str, start: float, stop: float, step: float) -> list[Any]:
    if step == 0 or not all(math.isfinite(x) for x in (start, stop, step)):
        raise SweepError(f"--set {key}: range step must be a finite non-zero number (got {step:g})")
    count = math.floor((stop - start) / step * (1 + 1e-12) + 1e-9) + 1
    if count < 1:
        raise SweepError(f"--set {key}: empty range {start:g}:{stop:g}:{step:g}",
                         fix="stop must lie beyond start in the direction of step")
    if count > MAX_VARIANTS:
        raise SweepError(f"--set {key}: range has {count} values", fix="use a larger step")
    if all(isinstance(x, int) for x in (start, stop, step)):
        return [start + i * step for i in range(count)]
    return [float(start + i * step) for i in range(count)]


def parse_set(item: str) -> Param:
    """Parse one ``--set KEY=SPEC``."""
    key, eq, spec = item.partition("=")
    if not eq:
        raise SweepError(f"--set needs KEY=SPEC (got {item!r})", fix="e.g. --set chassis.mass_kg=1200:1800:100")
    return parse_spec(key.strip(), spec)


# --------------------------------------------------------------------------------------------
# Sweep definition and the variant table


@dataclass(frozen=True)
class SweepSpec:
    vehicle: str
    cycles: tuple[str, ...]
    params: tuple[Param, ...]
    mode: str = "grid"
    samples: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SweepError(f"unknown combination {self.mode!r}", fix=f"use one of {', '.join(MODES)}")
        keys = [p.key for p in self.params]
        dup = next((k for k in keys if keys.count(k) > 1), None)
        if dup:
            raise SweepError(f"--set {dup} given twice", fix="give each key once")
        if not self.cycles:
            raise SweepError("no cycle given", fix="e.g. qsim sweep compact_bev udds --set …")
        if self.mode == "sample":
            if self.samples is None or self.samples < 1:
                raise SweepError("--sample needs a number of variants >= 1")
        elif self.samples is not None:
            raise SweepError("--sample N cannot be combined with --zip or --grid", fix="choose one combination")
        for p in self.params:
            if p.is_distribution and self.mode != "sample":
                raise SweepError(f"--set {p.key}={p.text} is a distribution: it needs --sample N",
                                 fix="add --sample 1000, or give a list or range")
        if self.mode == "zip":
            lens = {p.key: len(p.values) for p in self.params}
            if len(set(lens.values())) > 1:
                desc = ", ".join(f"{k} has {n}" for k, n in lens.items())
                raise SweepError(f"--zip needs the same number of values for every key ({desc})",
                                 fix="give lists of equal length, or use --grid")

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(p.key for p in self.params)

    def n_variants(self) -> int:
        if not self.params:
            return 1
        if self.mode == "grid":
            return math.prod(len(p.levels()[0]) for p in self.params)
        if self.mode == "zip":
            return len(self.params[0].values)
        return int(self.samples)

    def describe(self) -> dict[str, Any]:
        return {"vehicle": self.vehicle, "cycles": list(self.cycles), "mode": self.mode,
                "samples": self.samples, "seed": self.seed,
                "set": {p.key: (p.text or p.canonical()[2]) for p in self.params}}


def variant_table(spec: SweepSpec) -> tuple[list[list[Any]], np.ndarray]:
    """Distinct values per key and the variants as value indices, shape ``(N, K)``."""
    n = spec.n_variants()
    if n > MAX_VARIANTS:
        raise SweepError(f"the sweep has {n:,} variants (more than {MAX_VARIANTS:,})",
                         fix="use fewer values, --zip or --sample N")
    k = len(spec.params)
    if k == 0:
        return [], np.zeros((1, 0), dtype=np.int64)
    levels = [p.levels() for p in spec.params]
    if spec.mode == "grid":  # (a value given twice is one value)
        sizes = [len(v) for v, _ in levels]
        codes = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(s) for s in sizes], indexing="ij")], axis=1)
        return [v for v, _ in levels], codes.astype(np.int64)
    if spec.mode == "zip":  # the i-th value of every key, repeated values included
        return [v for v, _ in levels], np.array([i for _, i in levels], dtype=np.int64).T
    rng = np.random.default_rng(spec.seed)
    values, cols = [], []
    for p in spec.params:
        u = (rng.permutation(n) + rng.random(n)) / n  # one point per stratum, in random order
        if p.kind == "normal":
            from scipy.special import ndtri

            values.append([float(x) for x in p.args[0] + p.args[1] * ndtri(u)])
            cols.append(np.arange(n))
        elif p.kind == "uniform":
            values.append([float(x) for x in p.args[0] + (p.args[1] - p.args[0]) * u])
            cols.append(np.arange(n))
        else:  # the distinct values, each as likely
            v = p.levels()[0]
            values.append(v)
            cols.append(np.minimum((u * len(v)).astype(np.int64), len(v) - 1))
    return values, np.stack(cols, axis=1).astype(np.int64)


def load_sweep_file(path: str | Path) -> dict[str, Any]:
    """Read a sweep TOML file (see docs/sweeps.md) into keyword arguments of :class:`SweepSpec`
    (``set`` as a list of :class:`Param`)."""
    p = Path(path)
    label = str(p)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError("no such sweep file", file=label, fix="check the path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"cannot read the sweep file ({exc})", file=label) from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"invalid TOML: {exc}", file=label, fix="fix the syntax") from None
    known = ("vehicle", "cycles", "combine", "samples", "seed", "set")
    for k in data:
        if k not in known:
            hint = did_you_mean(k, known)
            raise SweepError(f"unknown key {k}", file=label, fix=hint or f"known keys: {', '.join(known)}")
    cycles = data.get("cycles", [])
    if isinstance(cycles, str):
        cycles = [c.strip() for c in cycles.split(",") if c.strip()]
    out: dict[str, Any] = {"vehicle": data.get("vehicle"), "cycles": tuple(cycles),
                           "mode": data.get("combine", "grid"), "samples": data.get("samples"),
                           "seed": int(data.get("seed", 0))}
    params = []

    def walk(prefix: str, node: dict) -> None:
        for k, v in node.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            else:
                try:
                    params.append(parse_spec(prefix + k, v))
                except QsimError as exc:
                    raise SweepError(exc.what, file=label, fix=exc.fix) from None

    walk("", data.get("set", {}))
    out["set"] = params
    return out


def fingerprint(spec: SweepSpec, vehicle: Vehicle, cycles: Sequence[Cycle]) -> dict[str, Any]:
    """What identifies a sweep's results (the manifest's ``fingerprint`` is its SHA-256)."""
    return {
        "format_version": FORMAT_VERSION,
        "vehicle_sha256": vehicle.sha256,
        "cycles": [[c.name, c.sha256] for c in cycles],
        "params": [p.canonical() for p in spec.params],
        "mode": spec.mode,
        "samples": spec.samples,
        "seed": spec.seed if spec.mode == "sample" else None,
    }


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def check_keys(base: Vehicle, spec: SweepSpec, values: list[list[Any]]) -> None:
    """Fail early on an unknown key or a value of the wrong type (in the base vehicle's context).

    Values that are well typed but out of range (a negative mass from a range or distribution)
    fail only their own variants, which record the error.
    """
    from pydantic import ValidationError

    from qsim.io.schema import VehicleSpec
    from qsim.sweeps.variants import overrides_raw, validate

    fatal = ("extra_forbidden", "literal_error", "enum", "int_from_float", "union_tag_invalid")
    for p, vals in zip(spec.params, values):
        seen = vals if not p.is_distribution else vals[:1]
        for v in seen[:1000]:
            try:
                VehicleSpec.model_validate(overrides_raw(base.raw, {p.key: v}))
                continue
            except ValidationError as exc:
                kinds = [e.get("type", "") for e in exc.errors()]
            except QsimError as exc:  # a value where a table is expected, and the like
                raise SweepError(f"--set {p.key}: {exc.what}", file=None, fix=exc.fix) from None
            if any(k in fatal or k.endswith("_type") or k.endswith("_parsing") for k in kinds):
                try:
                    validate(base, {p.key: v})
                except VehicleError as exc:
                    shown = v if isinstance(v, (int, float)) else repr(v)
                    raise SweepError(f"--set {p.key}={shown}: {exc.what}", fix=exc.fix) from None


# --------------------------------------------------------------------------------------------
# Columns and the dataset


def param_column_type(values: Sequence[Any]):
    import pyarrow as pa

    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def arrow_schema(keys: Sequence[str], values: Sequence[Sequence[Any]]):
    import pyarrow as pa

    fields = [pa.field("variant", pa.int64()), pa.field("cycle", pa.string())]
    fields += [pa.field(k, param_column_type(v)) for k, v in zip(keys, values)]
    for c in summary_columns():
        t = pa.string() if c == "trace_miss_limit" else pa.int64() if c == "trace_miss_intervals" else pa.float64()
        fields.append(pa.field(c, t))
    fields.append(pa.field("error", pa.string()))
    return pa.schema(fields)


def units(keys: Sequence[str]) -> dict[str, str]:
    cols = ["variant", "cycle", *keys, *summary_columns(), "error"]
    out = {c: unit_of(c.rsplit(".", 1)[-1]) for c in cols}
    out.update(electric_wh_per_km="Wh/km", fuel_l_per_100km="L/100km", co2_g_per_km="g/km",
               fuel_cs_corrected_l_per_100km="L/100km", cs_factor="J/J",
               soc_start="fraction", soc_end="fraction", trace_miss_intervals="-", variant="-", cycle="-")
    return out


@dataclass
class Dataset:
    """A sweep's output folder."""

    path: Path
    manifest: dict[str, Any]

    def part_path(self, lo: int, hi: int) -> Path:
        return self.path / f"part-{lo:09d}-{hi:09d}.parquet"

    def done_blocks(self) -> set[tuple[int, int]]:
        out = set()
        for f in self.path.iterdir():
            m = PART_RE.match(f.name)
            if m and f.is_file():
                out.add((int(m.group(1)), int(m.group(2))))
        return out

    def blocks(self) -> list[tuple[int, int]]:
        n, size = self.manifest["n_variants"], self.manifest["part_size"]
        return [(lo, min(n, lo + size)) for lo in range(0, n, size)]

    def missing(self) -> list[tuple[int, int]]:
        done = self.done_blocks()
        return [b for b in self.blocks() if b not in done]


def read_manifest(path: Path) -> dict[str, Any]:
    label = str(path)
    mf = path / MANIFEST
    if not path.is_dir() or not mf.is_file():
        raise SweepError("not a qsim sweep dataset (no _sweep.json)", file=label,
                         fix="give a folder written by 'qsim sweep -o'")
    try:
        data = json.loads(mf.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise SweepError(f"unreadable sweep manifest ({type(exc).__name__})", file=str(mf)) from None
    if not isinstance(data, dict) or data.get("qsim_kind") != "sweep":
        raise SweepError("not a qsim sweep manifest", file=str(mf), fix="give a folder written by 'qsim sweep -o'")
    return data


def _differs(old: dict[str, Any], new: dict[str, Any]) -> str:
    names = {"vehicle_sha256": "the vehicle file", "cycles": "the cycles", "params": "the --set parameters",
             "mode": "the combination", "samples": "the number of samples", "seed": "the seed",
             "format_version": "the dataset format"}
    diff = [names.get(k, k) for k in names if old.get(k) != new.get(k)]
    return ", ".join(diff) or "its definition"


def open_dataset(path: str | Path, fp: dict[str, Any], resume: bool, manifest: dict[str, Any]) -> Dataset:
    """Create the output folder, or (``resume``) reopen one written by the same sweep."""
    path = Path(path)
    label = str(path)
    if path.exists():
        if not resume:
            raise SweepError("output already exists", file=label,
                             fix="give --resume to complete it, or choose another -o")
        old = read_manifest(path)
        if old.get("fingerprint") != manifest["fingerprint"]:
            what = _differs(old.get("sweep_fingerprint", {}), fp)
            raise SweepError(f"holds the results of another sweep ({what} differ)", file=label,
                             fix="resume with the same vehicle, cycles and --set specs, or choose another -o")
        for f in path.iterdir():  # temporary files of parts a killed run was writing
            if f.name.startswith(".part-") and f.name.endswith(".tmp"):
                try:
                    f.unlink()
                except OSError:
                    pass
        return Dataset(path, old)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise SweepError("output folder's parent does not exist", file=label, fix="create it first")
    try:
        path.mkdir()
    except OSError as exc:
        raise SweepError(f"cannot create the output folder ({exc.strerror})", file=label) from None
    atomic_write(path / MANIFEST, lambda fh: fh.write(json.dumps(manifest, indent=1, default=str)), mode="w")
    return Dataset(path, manifest)


# --------------------------------------------------------------------------------------------
# Running


@dataclass
class SweepContext:
    """Everything a worker needs to run blocks of variants (picklable, no file access needed for
    the table mode; the direct mode builds vehicles from the base vehicle's TOML dict)."""

    plan: Plan
    codes: np.ndarray
    cycles: list[Cycle]
    chunk: int | None = None
    intervals: list = field(default_factory=list)
    kernels: str = "numpy"  # the battery solver (qsim.kernels.choice.for_sweep), the same in every worker

    def __post_init__(self) -> None:
        if not self.intervals:
            self.intervals = [discretise(c) for c in self.cycles]


def run_block(ctx: SweepContext, lo: int, hi: int) -> dict[str, Any]:
    """Rows (variant-major, then cycle) for the variants ``lo:hi``, as columns (with the sweep's
    battery solver, :mod:`qsim.kernels.choice`)."""
    with kernels.using(ctx.kernels):
        return _run_block(ctx, lo, hi)


def _run_block(ctx: SweepContext, lo: int, hi: int) -> dict[str, Any]:
    plan = ctx.plan
    codes = ctx.codes[lo:hi]
    m = hi - lo
    nc = len(ctx.cycles)
    groups, build_errors = plan.build(codes)
    cols = summary_columns()
    out: dict[str, Any] = {c: np.full(m * nc, None, dtype=object) if c == "trace_miss_limit"
                           else np.zeros(m * nc, dtype=np.int64) if c == "trace_miss_intervals"
                           else np.full(m * nc, np.nan) for c in cols}
    errors = np.full(m * nc, None, dtype=object)
    for r, text in build_errors.items():
        errors[r * nc:(r + 1) * nc] = text
    for ci, (cyc, iv) in enumerate(zip(ctx.cycles, ctx.intervals)):
        for g in groups:
            res, errs = evaluate_group(g, cyc, iv, ctx.chunk)
            rows = np.asarray(g.index) * nc + ci
            for c in cols:
                out[c][rows] = res[c]
            for k, text in errs.items():
                errors[rows[k]] = text
                for c in cols:
                    out[c][rows[k]] = None if c == "trace_miss_limit" else 0 if c == "trace_miss_intervals" else np.nan
    out["variant"] = np.repeat(np.arange(lo, hi), nc)
    out["cycle"] = np.tile(np.array([c.name for c in ctx.cycles], dtype=object), m)
    for k, key in enumerate(plan.keys):
        vals = plan.values[k]
        out[key] = np.repeat(np.array([vals[int(c)] for c in codes[:, k]], dtype=object), nc)
    out["error"] = errors
    out["_failed_variants"] = len({int(r) // nc for r in np.flatnonzero(errors != None)})  # noqa: E711
    return out


def to_table(block: dict[str, Any], schema, meta: dict[str, str]):
    import pyarrow as pa

    arrays = []
    for f in schema:
        v = block[f.name]
        if f.name == "trace_miss_intervals":
            arrays.append(pa.array(v, type=f.type, mask=np.asarray(block["error"] != None)))  # noqa: E711
        elif pa.types.is_floating(f.type):  # NaN (a line the powertrain lacks, a failed variant) → null
            x = np.asarray(v, dtype=float)
            arrays.append(pa.array(x, type=f.type, mask=np.isnan(x)))
        elif pa.types.is_string(f.type):
            arrays.append(pa.array([None if x is None else str(x) for x in v], type=f.type))
        else:
            arrays.append(pa.array(list(v), type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema).replace_schema_metadata(
        {k.encode(): v.encode() for k, v in meta.items()})


def write_part(ds: Dataset, lo: int, hi: int, table) -> Path:
    import pyarrow.parquet as pq

    path = ds.part_path(lo, hi)
    atomic_write(path, lambda fh: pq.write_table(table, fh))
    return path


@dataclass
class SweepReport:
    path: Path
    n_variants: int
    n_cycles: int
    n_run: int  # variants run now (the others were already done)
    n_failed: int
    elapsed_s: float
    mode: str
    plan_reason: str
    executor: str
    vehicle_seconds_per_s: float = float("nan")  # variants run × cycle duration / wall time
    battery_solver: str = "numpy"  # qsim.kernels.choice: "numpy" (array passes) or "numba" (compiled)


def default_part_size(n: int, workers: int) -> int:
    """Variants per part file: a few blocks per worker, 64…4096 variants each."""
    return int(min(4096, max(64, math.ceil(n / (4 * max(1, workers))))))


def prepare(spec: SweepSpec, build_each: bool = False):
    """Load the inputs, check the keys and make the plan: (vehicle, cycles, values, codes, plan)."""
    base = load_vehicle(spec.vehicle)
    cycles = [load_cycle(c) for c in spec.cycles]
    names = [c.name for c in cycles]
    if len(set(names)) != len(names):
        raise SweepError(f"cycle {next(n for n in names if names.count(n) > 1)!r} given twice",
                         fix="give each cycle once")
    values, codes = variant_table(spec)
    check_keys(base, spec, values)
    plan = make_plan(base, spec.keys, values, codes, direct=build_each, seed=spec.seed)
    return base, cycles, values, codes, plan


def run_sweep(spec: SweepSpec, output: str | Path, *, resume: bool = False, workers: int | None = None,
              scheduler: str | None = None, executor=None, part_size: int | None = None,
              build_each: bool = False, chunk: int | None = None, connect_timeout_s: float = 10.0,
              progress: Callable[[int, int], None] | None = None) -> SweepReport:
    """Run ``spec`` and write its dataset to ``output`` (see the module docstring).

    ``workers``: local processes (default: the core count); ``scheduler``: a Dask scheduler
    address or ``"local"`` (a :class:`dask.distributed.LocalCluster`); ``executor``: an
    :class:`qsim.sweeps.executors.Executor` to use instead. ``progress(done, total)`` is called with the
    number of variants finished.
    """
    from qsim._version import __version__
    from qsim.sweeps.executors import make_executor

    t0 = time.perf_counter()
    base, cycles, values, codes, plan = prepare(spec, build_each)
    n = len(codes)
    fp = fingerprint(spec, base, cycles)
    nworkers = workers or os.cpu_count() or 1
    manifest = {
        "qsim_kind": "sweep", "format_version": FORMAT_VERSION, "qsim_version": __version__,
        "fingerprint": _digest(fp), "sweep_fingerprint": fp, "sweep": spec.describe(),
        "vehicle": {"name": base.name, "source": base.source, "sha256": base.sha256, "powertrain": base.powertrain},
        "cycles": [{"name": c.name, "sha256": c.sha256, "duration_s": c.duration_s, "distance_m": c.distance_m}
                   for c in cycles],
        "n_variants": n, "part_size": int(part_size or default_part_size(n, nworkers)),
        "keys": list(spec.keys), "units": units(spec.keys),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    # the executor is set up before the folder is created, so an unreachable scheduler leaves nothing
    own = executor is None
    blocks_all = [(lo, min(n, lo + manifest["part_size"])) for lo in range(0, n, manifest["part_size"])]
    if own:
        executor = make_executor(workers=workers, scheduler=scheduler, n_tasks=len(blocks_all),
                                 timeout_s=connect_timeout_s)
    try:
        ds = open_dataset(output, fp, resume, manifest)
        todo = ds.missing()
        schema = arrow_schema(spec.keys, values)
        meta = {"qsim_version": __version__, "qsim_kind": "sweep_part", "sweep_fingerprint": manifest["fingerprint"],
                "units_json": json.dumps(manifest["units"])}
        total = sum(hi - lo for lo, hi in todo)
        done = failed = 0
        solver = kernels.for_sweep(total * sum(c.time_s.size - 1 for c in cycles),
                                   series=base.powertrain == "series_hev")
        if progress:
            progress(0, total)
        if todo:
            ctx = SweepContext(plan=plan, codes=codes, cycles=cycles, chunk=chunk, kernels=solver)
            for (lo, hi), block in executor.run(run_block, ctx, todo):
                failed += block.pop("_failed_variants")
                write_part(ds, lo, hi, to_table(block, schema, meta))
                done += hi - lo
                if progress:
                    progress(done, total)
    finally:
        if own:
            executor.close()
    elapsed = time.perf_counter() - t0
    return SweepReport(path=Path(output), n_variants=n, n_cycles=len(cycles), n_run=done, n_failed=failed,
                       elapsed_s=elapsed, mode=plan.mode, plan_reason=plan.reason, executor=executor.name,
                       vehicle_seconds_per_s=done * sum(c.duration_s for c in cycles) / elapsed if elapsed > 0
                       else float("nan"), battery_solver=solver)


def read_results(path: str | Path):
    """The dataset as one pyarrow table and its manifest."""
    import pyarrow.parquet as pq

    p = Path(path)
    manifest = read_manifest(p)
    parts = sorted(f for f in p.iterdir() if PART_RE.match(f.name))
    if not parts:
        raise SweepError("the sweep dataset has no results yet", file=str(p), fix="run or --resume the sweep")
    return pq.read_table(p), manifest


# --------------------------------------------------------------------------------------------
# Reading a dataset back: best variants and simple sensitivities


def default_objective(df) -> str:
    """``fuel_cs_corrected_l_per_100km`` for hybrids (fuel and a battery), ``electric_wh_per_km``
    for battery-electric variants, else ``fuel_l_per_100km``."""
    import numpy as np

    def some(col: str) -> bool:
        c = df.get(col)
        return c is not None and bool(np.nanmax(np.abs(c.to_numpy(dtype=float)), initial=0.0) > 0)

    if some("fuel_cs_corrected_l_per_100km"):
        return "fuel_cs_corrected_l_per_100km"
    if some("battery_j") and not some("fuel_j"):
        return "electric_wh_per_km"
    return "fuel_l_per_100km"


def analyse(path: str | Path, objective: str | None = None, top: int = 10, maximize: bool = False,
            cycle: str | None = None) -> dict[str, Any]:
    """Best variants by ``objective`` (mean over the cycles) and per-parameter sensitivities.

    Sensitivities, per varied key, from the variants that ran on every cycle:

    * ``spearman``: rank correlation of the key's value with the objective (−1…1);
    * ``effect``: range of the objective's mean over the key's values (numeric keys with more than
      12 values are cut into 5 quantile bins) — "how much this key moves the objective";
    * ``elasticity``: ``b·x̄/ȳ`` of a least-squares fit ``y = b₀ + Σ bₖ·xₖ`` over the numeric keys
      (the relative change of the objective per relative change of the key, near the mean).
    """
    import pandas as pd

    table, manifest = read_results(path)
    df = table.to_pandas()
    keys = list(manifest.get("keys", []))
    n_variants = int(manifest.get("n_variants", df["variant"].nunique()))
    if cycle is not None:
        names = sorted(df["cycle"].unique())
        if cycle not in names:
            hint = did_you_mean(cycle, names)
            raise SweepError(f"no cycle {cycle!r} in the results", file=str(path),
                             fix=(hint + " " if hint else "") + f"cycles: {', '.join(names)}")
        df = df[df["cycle"] == cycle]
    objective = objective or default_objective(df)
    numeric_cols = [c for c in df.columns if c not in ("variant", "cycle", "error", *keys)
                    and pd.api.types.is_numeric_dtype(df[c])]
    if objective not in numeric_cols:
        hint = did_you_mean(objective, numeric_cols)
        raise SweepError(f"unknown objective {objective!r}", file=str(path),
                         fix=hint or f"choose one of {', '.join(numeric_cols[:12])}, …")
    failed = df[df["error"].notna()]
    ok = df[df["error"].isna()]
    cycles = sorted(df["cycle"].unique())
    wide = ok.pivot_table(index="variant", columns="cycle", values=objective, aggfunc="first")
    wide = wide.dropna()  # variants that ran on every cycle
    score = wide.mean(axis=1)
    miss = ok.groupby("variant")["trace_miss_s"].sum()
    params = ok.drop_duplicates("variant").set_index("variant")[keys] if keys else pd.DataFrame(index=score.index)
    order = score.sort_values(ascending=not maximize)
    best = []
    for v in order.index[:top]:
        row = {"variant": int(v), **{k: _py(params.at[v, k]) for k in keys}, objective: float(score[v])}
        if len(cycles) > 1:
            row.update({f"{objective}[{c}]": float(wide.at[v, c]) for c in wide.columns})
        row["trace_miss_s"] = float(miss.get(v, 0.0))
        best.append(row)
    sens = []
    joined = params.loc[score.index].assign(_y=score) if keys else None
    numeric_keys = [k for k in keys if joined is not None and pd.api.types.is_numeric_dtype(joined[k])
                    and not pd.api.types.is_bool_dtype(joined[k])]
    elasticity: dict[str, float] = {}
    if numeric_keys and len(joined) > len(numeric_keys) + 1:
        x = joined[numeric_keys].to_numpy(dtype=float)
        y = joined["_y"].to_numpy(dtype=float)
        a = np.column_stack([np.ones(len(x)), x])
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        ym = float(np.mean(y))
        for k, b, xm in zip(numeric_keys, coef[1:], x.mean(axis=0)):
            elasticity[k] = float(b * xm / ym) if ym != 0 else float("nan")
    for k in keys:
        if joined is None or joined[k].nunique() < 2:
            sens.append({"key": k, "values": int(joined[k].nunique()) if joined is not None else 0,
                         "spearman": None, "effect": 0.0, "elasticity": elasticity.get(k)})
            continue
        col = joined[k]
        if k in numeric_keys and col.nunique() > 12:
            bins = pd.qcut(col.astype(float), 5, duplicates="drop")
            means = joined.groupby(bins, observed=True)["_y"].mean()
        else:
            means = joined.groupby(col)["_y"].mean()
        rho = None
        if k in numeric_keys:
            rho = float(col.astype(float).rank().corr(joined["_y"].rank()))
        sens.append({"key": k, "values": int(col.nunique()), "spearman": rho,
                     "effect": float(means.max() - means.min()), "elasticity": elasticity.get(k)})
    sens.sort(key=lambda s: -abs(s["effect"]))
    return {"path": str(path), "objective": objective, "maximize": maximize, "cycles": cycles,
            "n_variants": n_variants, "n_rows": int(len(df)), "n_done": int(df["variant"].nunique()),
            "n_failed": int(failed["variant"].nunique()), "best": best, "sensitivity": sens,
            "errors": failed.drop_duplicates("error")["error"].head(5).tolist()}


def _py(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v
