"""Sweep definitions: parameter specs, their combination into variants, and sweep files.

A sweep is one vehicle, one or more cycles and a set of TOML keys, each with a SPEC:

* a list ``a,b,c`` (numbers, ``true``/``false`` or names such as a map file),
* a range ``start:stop:step`` (``stop`` included when the steps land on it; integers stay integers),
* a distribution for sampling: ``normal(mu,sigma)`` (σ > 0) or ``uniform(a,b)`` (a < b).

Combination: ``grid`` (Cartesian product, the first key varying slowest), ``zip`` (the i-th value of
every key) or ``sample`` (``N`` variants of a seeded design from ``scipy.stats.qmc`` on the unit cube,
mapped through each key's distribution). Designs (``--design``): ``lhs`` (Latin hypercube, the
default: each key's range of probability cut into ``N`` equal strata, each used once; McKay, Beckman
& Conover 1979), ``sobol`` (scrambled Sobol' sequence; its balance holds for ``N`` a power of 2, and
other ``N`` take the sequence's first ``N`` points), ``halton`` (scrambled Halton sequence), and
SALib's plans for global sensitivity (:mod:`qsim.sweeps.salib`): ``saltelli`` and ``morris``. Lists
and ranges are sampled as discrete uniform distributions over their values.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qsim.core.errors import QsimError, did_you_mean, read_text_file
from qsim.sweeps.design import Design

MODES = ("grid", "zip", "sample")
#: The most values one key's list or range may hold (the values are a list in memory; the number of
#: variants, a product or a sample size, has no limit: blocks are made from the design).
MAX_VALUES = 10_000_000
#: a sample's size: variant indices stay exact integers in the float64 columns (no other cap)
MAX_SAMPLES = 2 ** 53
#: designs of mode "sample": lhs, sobol, halton (scipy.stats.qmc; sobol and halton made block by block), and
#: SALib's plans for Sobol' indices and Morris screening (qsim.sweeps.salib), joint designs like lhs
DESIGNS = ("lhs", "sobol", "halton", "saltelli", "morris")
GLOBAL_DESIGNS = ("saltelli", "morris")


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
    span = (stop - start) / step  # (inf for -1e308:1e308:1: more values than any sweep, not an overflow)
    if not math.isfinite(span) or span > MAX_VALUES:
        raise SweepError(f"--set {key}: range {start:g}:{stop:g}:{step:g} has more than {MAX_VALUES:,} values",
                         fix="use a larger step or a narrower range")
    count = math.floor(span * (1 + 1e-12) + 1e-9) + 1
    if count < 1:
        raise SweepError(f"--set {key}: empty range {start:g}:{stop:g}:{step:g}",
                         fix="stop must lie beyond start in the direction of step")
    if count > MAX_VALUES:
        raise SweepError(f"--set {key}: range has {count:,} values (more than {MAX_VALUES:,})", fix="use a larger step")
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
    sampler: str = "lhs"  # with mode "sample": one of DESIGNS (the CLI's --design, also --sampler)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SweepError(f"unknown combination {self.mode!r}", fix=f"use one of {', '.join(MODES)}")
        if self.sampler not in DESIGNS:
            hint = did_you_mean(self.sampler, DESIGNS)
            raise SweepError(f"unknown sampling design {self.sampler!r}",
                             fix=(hint + " " if hint else "") + f"use one of {', '.join(DESIGNS)}")
        if self.sampler != "lhs" and self.mode != "sample":
            raise SweepError(f"--design {self.sampler} needs --sample N", fix="add --sample 1024")
        keys = [p.key for p in self.params]
        dup = next((k for k in keys if keys.count(k) > 1), None)
        if dup:
            raise SweepError(f"--set {dup} given twice", fix="give each key once")
        if not self.cycles:
            raise SweepError("no cycle given", fix="e.g. qsim sweep compact_bev udds --set …")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2 ** 63:
            raise SweepError(f"seed must be an integer in 0 … 2^63 - 1 (got {self.seed!r})", fix="e.g. --seed 42")
        if self.samples is not None and (isinstance(self.samples, bool) or not isinstance(self.samples, int)
                                         or self.samples > MAX_SAMPLES):
            raise SweepError(f"the number of samples must be an integer in 1 … 2^53 (got {self.samples!r})",
                             fix="e.g. --sample 1000")
        if self.mode == "sample":
            if self.samples is None or self.samples < 1:
                raise SweepError("--sample needs a number of variants >= 1")
            if self.sampler == "saltelli" and self.samples & (self.samples - 1):
                raise SweepError(f"--design saltelli needs --sample N a power of 2 (got {self.samples})",
                                 fix="e.g. --sample 256: N·(keys + 2) variants are run")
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
        k = len(self.params)
        per = {"saltelli": k + 2, "morris": k + 1}.get(self.sampler, 1)  # SALib: N base samples, N trajectories
        return int(self.samples) * per

    def describe(self) -> dict[str, Any]:
        return {"vehicle": self.vehicle, "cycles": list(self.cycles), "mode": self.mode,
                "samples": self.samples, "seed": self.seed, "sampler": self.sampler if self.mode == "sample" else None,
                "set": {p.key: (p.text or p.canonical()[2]) for p in self.params}}


def make_design(spec: SweepSpec) -> Design:
    """The sweep's variants as a :class:`~qsim.sweeps.design.Design` (blocks made on demand)."""
    n = spec.n_variants()
    keys = spec.keys
    if spec.mode == "grid":  # (a value given twice is one value)
        levels = [p.levels()[0] for p in spec.params]
        return Design("grid", n, keys, tuple(tuple(v) for v in levels), (None,) * len(keys))
    if spec.mode == "zip":  # the i-th value of every key, repeated values included
        levels = [p.levels() for p in spec.params]
        cols = np.array([i for _, i in levels], dtype=np.int64).T if levels else np.zeros((n, 0), dtype=np.int64)
        return Design("zip", n, keys, tuple(tuple(v) for v, _ in levels), (None,) * len(keys), columns=cols)
    values = tuple(() if p.is_distribution else tuple(p.levels()[0]) for p in spec.params)
    dists = tuple((p.kind, p.args) if p.is_distribution else None for p in spec.params)
    if spec.sampler in ("lhs", *GLOBAL_DESIGNS):  # joint designs: made once here, their rows travel per block
        cube = sample_unit_cube(spec.sampler, int(spec.samples or 0), len(keys), spec.seed)
        if spec.sampler == "morris":  # the grid levels 0, 1/3, 2/3, 1 → the middles of 4 equal strata
            from qsim.sweeps.salib import MORRIS_LEVELS

            cube = (cube * (MORRIS_LEVELS - 1) + 0.5) / MORRIS_LEVELS
        return Design("lhs", cube.shape[0], keys, values, dists, seed=spec.seed, columns=cube)
    return Design(spec.sampler, n, keys, values, dists, seed=spec.seed)


def variant_table(spec: SweepSpec) -> tuple[list[list[Any]], np.ndarray]:
    """Distinct values per key and the variants as value indices, shape ``(N, K)``: the whole
    table at once (small sweeps and tests; a sweep runs by blocks of :func:`make_design`)."""
    design = make_design(spec)
    if not spec.params:
        return [], np.zeros((1, 0), dtype=np.int64)
    return design.block(0, design.n)


def sample_unit_cube(design: str, n: int, d: int, seed: int) -> np.ndarray:
    """``n`` points of ``design`` (:data:`DESIGNS`) in ``[0, 1)^d``, seeded (scipy.stats.qmc); for
    SALib's plans ``n`` is the base sample (saltelli: ``n·(d + 2)`` points, Sobol' indices of first
    and total order) or the number of trajectories (morris: ``n·(d + 1)`` points on a 4-level grid)."""
    from scipy.stats import qmc

    if design in GLOBAL_DESIGNS:
        from qsim.sweeps.salib import plan

        return plan(design, n, d, seed)

    if design == "lhs":
        return np.asarray(qmc.LatinHypercube(d=d, rng=seed).random(n))
    if design == "halton":
        return np.asarray(qmc.Halton(d=d, rng=seed).random(n))
    m = max(0, math.ceil(math.log2(n)))  # Sobol': 2^m points, the first n of them
    return np.asarray(qmc.Sobol(d=d, rng=seed).random_base2(m))[:n]


def load_sweep_file(path: str | Path) -> dict[str, Any]:
    """Read a sweep TOML file (see docs/sweeps.md) into keyword arguments of :class:`SweepSpec`
    (``set`` as a list of :class:`Param`)."""
    p = Path(path)
    label = str(p)
    if not p.exists():
        raise SweepError("no such sweep file", file=label, fix="check the path")
    text, _ = read_text_file(p, SweepError, "TOML", "a sweep .toml file (docs/sweeps.md)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"invalid TOML: {exc}", file=label, fix="fix the syntax") from None
    except RecursionError:
        raise SweepError("values nested too deeply", file=label, fix="see docs/sweeps.md for the format") from None
    for k, kinds, what in (("vehicle", (str,), "a string"), ("combine", (str,), "a string"),
                           ("cycles", (str, list), "a list of cycle names"), ("samples", (int,), "an integer"),
                           ("seed", (int,), "an integer"), ("sampler", (str,), "a string"), ("design", (str,), "a string"),
                           ("set", (dict,), "a table")):
        v = data.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, kinds)):
            raise SweepError(f"{k} must be {what} (got {v!r})"[:300], file=label, fix="see docs/sweeps.md")
    if isinstance(data.get("cycles"), list) and not all(isinstance(c, str) for c in data["cycles"]):
        raise SweepError("cycles must be a list of cycle names", file=label, fix="e.g. cycles = [\"udds\", \"hwfet\"]")
    known = ("vehicle", "cycles", "combine", "samples", "seed", "sampler", "design", "set")
    for k in data:
        if k not in known:
            hint = did_you_mean(k, known)
            raise SweepError(f"unknown key {k}", file=label, fix=hint or f"known keys: {', '.join(known)}")
    cycles = data.get("cycles", [])
    if isinstance(cycles, str):
        cycles = [c.strip() for c in cycles.split(",") if c.strip()]
    out: dict[str, Any] = {"vehicle": data.get("vehicle"), "cycles": tuple(cycles),
                           "mode": data.get("combine", "grid"), "samples": data.get("samples"),
                           "seed": int(data.get("seed", 0)),
                           "sampler": str(data.get("sampler", data.get("design", "lhs")))}  # ("design": issue 24's name)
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

