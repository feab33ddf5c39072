"""Design variants of one vehicle, evaluated in one array pass.

The chain keeps leading axes free (time is the last axis), so N variants that differ only in numeric
parameters are evaluated at once: each differing parameter becomes an array of shape ``(N, 1)`` in
the stage parameter dataclasses, the cycle's operating points are broadcast (zero-copy) to
``(N, T)``, and :func:`qsim.core.chain.evaluate` returns every flow as ``(N, T)``; the audit integrates
along the last axis. :func:`summaries` then turns the flows into one row of totals per variant (the
same quantities as :meth:`qsim.core.result.Result.summary`).

Which variants share one pass is decided from the *built* vehicles, not from the TOML keys: a TOML
key often changes derived quantities (``battery.cells_parallel`` changes the pack mass, hence the
test mass and the driven-axle load; ``motor.peak_power_w`` changes the map's torque scale). Every
stage parameter of a :class:`~qsim.io.vehicle.Vehicle` is a *leaf* (a dotted path such as
``road.mass_kg``). Variants whose non-numeric leaves (map arrays, strategies, gear counts, ``None``
versus a number, flags) are all equal form a *group*; within a group the numeric leaves that differ
are stacked. A leaf the chain does not broadcast (:data:`UNSTACKABLE`, or one found at run time to
break the array pass) is treated as structure, so its variants fall back to separate groups —
down to per-variant runs when every variant differs in it.

Building every variant's vehicle from its TOML dict costs about 0.5 ms, as much as evaluating it over
a whole cycle. :func:`make_plan` therefore builds, for a sweep whose keys take few distinct values
(a grid), one *probe* vehicle per distinct value of each key (the reference variant with that one
key changed) and composes each variant's leaves from the probes: a leaf changed by one key takes
that key's probe value (exact); a numeric leaf changed by several keys is composed additively,
``leaf = ref + Σ_k (probe_k - ref)`` (exact for sums such as the test mass). Every variant's TOML
dict is still checked against the schema (so invalid combinations are reported exactly as
``load_vehicle`` would; the checks factorise over the file's sections, :meth:`Plan.invalid`), and
a sample of the variants (1 %, at least 16) is built from the file and compared with the composed
leaves; any difference beyond round-off switches the sweep to building
every variant (``mode = "direct"``), which is also used for zipped and sampled sweeps, whose keys
take as many values as there are variants.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.kernels import choice as kernels
from qsim.core.audit import GROUPS, SINKS, SOURCES, Audit, audit, balance, integrate
from qsim.core.chain import evaluate
from qsim.core.flows import Flows
from qsim.core.cycle import Cycle, Intervals, discretise
from qsim.core.errors import QsimError
from qsim.io.vehicle import Vehicle, copy_tree, load_vehicle, set_dotted, validate_spec

F64 = NDArray[np.float64]

#: Vehicle fields that identify or describe the vehicle but are not stage parameters.
NOT_PARAMETERS = frozenset({"name", "spec", "raw", "source", "sha256", "derived"})

#: Numeric leaves the chain does not broadcast over variants (found by
#: ``tests/test_sweep_variants.py::test_every_numeric_leaf_broadcasts``): the gearbox efficiency is
#: reshaped onto the gear candidate axis, and the engine's idle and launch speeds enter a Python
#: ``max``. They are handled as structure (one group per value).
UNSTACKABLE = frozenset({"gearbox.efficiency", "engine.idle_speed_radps", "engine.launch_speed_radps"})

#: Subtrees the chain does not broadcast over variants: the 12 V power net's battery and set points
#: are stepped through time with a state shaped after the operating points (``qsim.powertrains.power_net``).
UNSTACKABLE_PREFIXES = ("power_net.battery.",)

#: Leaves found at run time to break the array pass (added by :func:`evaluate_group`).
_learned_unstackable: set[str] = set()

#: Powertrains whose chain takes design variants on leading axes; the series hybrid's does when its
#: strategy runs compiled (:func:`qsim.powertrains.series_hev.stacks`), else its variants are evaluated one at a time.
VECTORISED_POWERTRAINS = frozenset({"bev", "conventional"})

#: Elements (variants × intervals × gear candidates) per array pass: 400 kB per flow array, so
#: that the chain's temporaries stay near the core's caches (UDDS: 36 variants a pass; measured
#: with benchmarks/bench_sweep.py, where 8…32 variants ran 10–20 % faster than 96 or more; after
#: the chain's passes got fewer, 36 ran 3–8 % faster than 23 and 48, array and compiled battery
#: solvers alike). It also bounds the memory of a sweep of any size (about 22 MB of arrays per pass).
CHUNK_ELEMENTS = 50_000
#: Variants per call of the compiled totals (:mod:`qsim.kernels.bev`), which keeps only their totals
#: (N = 10 000 of UDDS: 36 per call ~10 % slower than 2 048, 8 192 no faster; memory a few MB).
COMPILED_CHUNK = 2048

#: Relative tolerance of the check that composed leaves equal built ones (round-off only).
COMPOSE_RTOL = 1e-12


# --------------------------------------------------------------------------------------------
# Leaves of a vehicle


_FIELD_NAMES: dict[type, tuple[str, ...] | None] = {}


def _field_names(cls: type) -> tuple[str, ...] | None:
    """The field names of a dataclass type (None for any other type), looked up once per type."""
    try:
        return _FIELD_NAMES[cls]
    except KeyError:
        names = tuple(f.name for f in dataclasses.fields(cls)) if dataclasses.is_dataclass(cls) else None
        _FIELD_NAMES[cls] = names
        return names


def leaves(vehicle: Vehicle) -> dict[str, Any]:
    """Every stage parameter of ``vehicle`` by dotted path (``road.mass_kg``, ``motor.loss_map.z`` …)."""
    out: dict[str, Any] = {}

    def walk(obj: Any, names: tuple[str, ...], prefix: str) -> None:
        for name in names:
            if not prefix and name in NOT_PARAMETERS:
                continue
            v = getattr(obj, name)
            inner = _field_names(type(v))
            if inner is not None:
                walk(v, inner, f"{prefix}{name}.")
            else:
                out[prefix + name] = v

    walk(vehicle, _field_names(type(vehicle)), "")
    return out


_NUMBER_TYPES = frozenset({float, int, np.float64, np.int64})


def is_number(v: Any) -> bool:
    """A real scalar (``bool`` is a flag, not a number)."""
    if type(v) in _NUMBER_TYPES:  # (the common leaves, without the checks below)
        return True
    if isinstance(v, (bool, np.bool_)):
        return False
    if isinstance(v, (int, float, np.integer, np.floating)):
        return True
    return isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iuf"


def stackable(path: str, v: Any) -> bool:
    """Whether a leaf can be stacked as an ``(N, 1)`` array (otherwise it is structure)."""
    return (is_number(v) and path not in UNSTACKABLE and not path.startswith(UNSTACKABLE_PREFIXES)
            and path not in _learned_unstackable)


def same(a: Any, b: Any) -> bool:
    """Equality of two leaf values (arrays by shape and content, NaN equal to NaN)."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype.kind == b.dtype.kind and bool(
            np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if dataclasses.is_dataclass(a) or dataclasses.is_dataclass(b):
        return type(a) is type(b) and all(same(getattr(a, f.name), getattr(b, f.name))
                                          for f in dataclasses.fields(a))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if is_number(a) and is_number(b):
        fa, fb = float(a), float(b)
        return fa == fb or (fa != fa and fb != fb)
    try:
        return bool(a == b) and type(a) is type(b)
    except Exception:  # pragma: no cover - exotic leaf types
        return False


def close(a: float, b: float, rtol: float = COMPOSE_RTOL) -> bool:
    if a == b:
        return True
    return bool(np.isfinite(a) and np.isfinite(b) and abs(a - b) <= rtol * max(abs(a), abs(b)))


_ABSENT = "<absent>"


def _canon(v: Any) -> Any:
    """A hashable, exact stand-in for a leaf value (arrays by bytes, dataclasses by fields)."""
    if isinstance(v, np.ndarray):
        return ("ndarray", v.dtype.str, v.shape, v.tobytes())
    if is_number(v):
        return ("number", float(v))
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return (type(v).__qualname__,) + tuple((f.name, _canon(getattr(v, f.name))) for f in dataclasses.fields(v))
    if isinstance(v, (list, tuple)):
        return (type(v).__name__,) + tuple(_canon(x) for x in v)
    if isinstance(v, dict):
        return ("dict",) + tuple(sorted((str(k), _canon(x)) for k, x in v.items()))
    try:
        hash(v)
        return (type(v).__name__, v)
    except TypeError:  # pragma: no cover - exotic leaf types
        return (type(v).__name__, repr(v))


def structure_key(leaf_values: dict[str, Any], paths: Iterable[str]) -> tuple:
    """A hashable key of the non-stackable leaves (variants with equal keys share a pass)."""
    return tuple((p, _canon(leaf_values.get(p, _ABSENT))) for p in sorted(paths))


def with_leaves(vehicle: Vehicle, values: dict[str, Any]) -> Vehicle:
    """A copy of ``vehicle`` with the given leaves replaced (``dataclasses.replace`` along each path)."""
    def apply(obj: Any, tree: dict[str, Any]) -> Any:
        changes = {}
        for name, sub in tree.items():
            if isinstance(sub, dict) and dataclasses.is_dataclass(getattr(obj, name, None)):
                changes[name] = apply(getattr(obj, name), sub)
            else:
                changes[name] = sub
        return dataclasses.replace(obj, **changes)

    tree: dict[str, Any] = {}
    for path, v in values.items():
        parts = path.split(".")
        node = tree
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = v
    return apply(vehicle, tree)


def stacked(values: Sequence[float], path: str) -> F64:
    """Per-variant values of one numeric leaf in the shape the chain expects: ``(N, 1)``
    (``soc_init``, which the battery takes per variant, is ``(N,)``)."""
    arr = np.asarray(values, dtype=float)
    return arr if path == "soc_init" else arr[:, None]


# --------------------------------------------------------------------------------------------
# Evaluating a group of variants


def broadcast_intervals(iv: Intervals, n: int) -> Intervals:
    """The operating points as read-only ``(n, T)`` views (no copy)."""
    def b(x):
        return None if x is None else np.broadcast_to(x, (n, x.shape[-1]))

    return dataclasses.replace(iv, time_s=b(iv.time_s), dt_s=b(iv.dt_s), speed_mps=b(iv.speed_mps),
                               accel_mps2=b(iv.accel_mps2), grade_rad=b(iv.grade_rad), wind_mps=b(iv.wind_mps),
                               gear=iv.gear)


def evaluate_stacked(batch: Vehicle, n: int, iv: Intervals, narrow: bool = False) -> tuple[Flows, Audit]:
    """Run the chain for ``n`` variants stacked in ``batch`` (leaves ``(n, 1)``).

    The operating points are broadcast to ``(n, T)``, so that every flow has the variants' shape.
    ``narrow=True`` passes them as ``(1, T)`` instead: flows that do not depend on a stacked
    leaf (the aerodynamic drag when only the mass varies) are then computed once — about 20 %
    faster — but a stage that shapes its output after the operating points (rather than
    broadcasting with its parameters) raises; :func:`evaluate_group` then retries broadcast.
    """
    if narrow:
        biv = dataclasses.replace(iv, **{k: getattr(iv, k)[None, :] for k in
                                         ("time_s", "dt_s", "speed_mps", "accel_mps2", "grade_rad", "wind_mps")})
    else:
        biv = broadcast_intervals(iv, n)
    flows = evaluate(batch, biv, None)
    return flows, audit(flows.power_w, biv.dt_s)


def _col(x: Any, n: int, dtype=float) -> np.ndarray:
    """A per-variant column of length ``n`` from a scalar or an ``(n,)``, ``(n, 1)`` or ``(1,)`` value."""
    a = np.asarray(x, dtype=dtype)
    if a.size == n:
        return a.reshape(n).copy()
    if a.size == 1:
        return np.full(n, a.reshape(()), dtype=dtype)
    raise ValueError(f"expected {n} values per variant, got shape {a.shape}")


#: Scalar totals of :meth:`Result.summary` computed per variant by :func:`summaries`.
TOTALS = ("duration_s", "distance_m", "test_mass_kg", "fuel_j", "fuel_g", "fuel_l", "fuel_l_per_100km",
          "co2_g_per_km", "battery_j", "battery_terminal_j", "electric_wh_per_km", "soc_start", "soc_end",
          "regen_j", "traction_j", "balance_residual_j", "throughput_j", "trace_miss_s", "trace_miss_intervals",
          "trace_miss_worst_shortfall_w", "trace_miss_worst_time_s")


#: Hybrid columns (NaN for the other powertrains): the charge-sustaining-corrected fuel of
#: :mod:`qsim.strategies.cs_correction`, as in a single run's summary, so that variants ending at different
#: SOCs compare fairly.
HYBRID = ("cs_factor", "fuel_cs_corrected_j", "fuel_cs_corrected_l_per_100km")


def _hybrid_columns(flows: Flows, batch: Vehicle, fuel_j: np.ndarray, km: float, n: int) -> dict[str, np.ndarray]:
    if batch.powertrain != "series_hev":
        return {c: np.full(n, np.nan) for c in HYBRID}
    single = flows.hybrid.summary if flows.hybrid is not None else None
    if single is not None:  # one variant: exactly the single run's figures
        return {c: _col(single[c], n) for c in HYBRID}
    from qsim.strategies.cs_correction import cs_factors

    ctl, b = batch.control, batch.battery
    target = ctl.soc_target if ctl.soc_target is not None else batch.soc_init
    k = cs_factors(b, batch.genset.line, target, b.max_charge_power_w, n)
    fuel_cs_j = fuel_j + k * _col(integrate(flows.battery.stored_power_w, flows.intervals.dt_s), n)
    litres = fuel_cs_j / _col(batch.engine.lhv_jpkg, n) / _col(batch.engine.density_kgpl, n)
    return {"cs_factor": k, "fuel_cs_corrected_j": fuel_cs_j,
            "fuel_cs_corrected_l_per_100km": litres / km * 100.0 if km > 0 else np.zeros(n)}


def summaries(flows: Flows, au: Audit, batch: Vehicle, cycle: Cycle, n: int) -> dict[str, np.ndarray]:
    """Per-variant totals of a stacked run, with the keys of :meth:`qsim.core.result.Result.summary`.

    Scalar totals keep their names; ``losses_j[line]`` becomes ``loss_<line>_j``,
    ``loss_groups_j[g]`` ``loss_group_<g>_j`` and ``sources_j[k]`` ``source_<k>_j`` (lines the
    powertrain does not have are NaN); ``trace_miss_limit`` is the most frequent limiting
    component of the missed intervals (``None`` where the trace is met). Every column has length
    ``n``.
    """
    iv = flows.intervals
    dt = iv.dt_s
    km = cycle.distance_m / 1000.0
    zero = np.zeros(n)

    def tot(power) -> np.ndarray:
        return _col(integrate(power, dt), n)

    part: dict[str, Any] = {"fuel_g": tot(flows.engine.fuel_rate_gps) if flows.engine is not None else None}
    fuel_j = _col(au.energy_j["fuel"], n) if "fuel" in au.energy_j else zero
    part["hybrid"] = _hybrid_columns(flows, batch, fuel_j, km, n)
    if flows.battery is not None:
        b = flows.battery
        part.update(battery_j=tot(b.chemical_power_w), battery_terminal_j=tot(b.terminal_power_w),
                    soc_start=_col(b.soc_start, n), soc_end=_col(np.asarray(b.soc)[..., -1], n))
    part["regen_j"] = tot(np.maximum(-flows.motor.mech_power_w, 0.0)) if flows.motor is not None else zero
    part["traction_j"] = tot(np.maximum(flows.wheel.power_w, 0.0))
    part["trace_miss"] = _trace_miss(flows, n)
    return _assemble(part, au, batch, cycle, n)


def _trace_miss(flows: Flows, n: int) -> dict[str, np.ndarray]:
    """The trace-miss columns of :func:`summaries` (see there)."""
    iv = flows.intervals
    lim = flows.limits
    missed = np.broadcast_to(lim.missed, (n, iv.n))
    any_miss = missed.any(axis=-1)
    if not any_miss.any():
        return _trace_met(n)
    out: dict[str, np.ndarray] = {"trace_miss_s": integrate(missed, iv.dt_s),
                                  "trace_miss_intervals": np.count_nonzero(missed, axis=-1).astype(np.int64)}
    shortfall = np.broadcast_to(lim.shortfall_w, (n, iv.n))
    worst = np.argmax(shortfall, axis=-1)
    rows = np.arange(n)
    out["trace_miss_worst_shortfall_w"] = np.where(any_miss, shortfall[rows, worst], 0.0)
    out["trace_miss_worst_time_s"] = np.where(any_miss, np.broadcast_to(iv.time_s, (n, iv.n))[rows, worst], np.nan)
    limiting = np.broadcast_to(lim.limiting, (n, iv.n))
    counts = np.stack([np.count_nonzero(limiting == i, axis=-1) for i in range(len(lim.names))], axis=-1)
    names = np.array(lim.names, dtype=object)
    out["trace_miss_limit"] = np.where(any_miss, names[np.argmax(counts, axis=-1)], None)
    return out


def _trace_met(n: int) -> dict[str, np.ndarray]:
    """The trace-miss columns of ``n`` variants that meet the trace."""
    return {"trace_miss_s": np.zeros(n), "trace_miss_intervals": np.zeros(n, dtype=np.int64),
            "trace_miss_worst_shortfall_w": np.zeros(n), "trace_miss_worst_time_s": np.full(n, np.nan),
            "trace_miss_limit": np.full(n, None, dtype=object)}


def _assemble(part: dict[str, Any], au: Audit, batch: Vehicle, cycle: Cycle, n: int) -> dict[str, np.ndarray]:
    """The columns of :func:`summaries` from the audit and the flows' totals ``part`` (fuel mass or
    None, hybrid columns, battery totals where there is a battery, regeneration, traction, trace miss)."""
    e = au.energy_j
    km = cycle.distance_m / 1000.0
    nan = np.full(n, np.nan)
    zero = np.zeros(n)
    out: dict[str, np.ndarray] = {
        "duration_s": np.full(n, cycle.duration_s),
        "distance_m": np.full(n, cycle.distance_m),
        "test_mass_kg": _col(batch.road.mass_kg, n),
    }
    fuel_j = _col(e["fuel"], n) if "fuel" in e else zero
    fuel_g = fuel_l = co2_g = zero
    if part["fuel_g"] is not None:
        fuel_g = part["fuel_g"]
        fuel_l = fuel_g / 1000.0 / _col(batch.engine.density_kgpl, n)
        co2_g = fuel_g * _col(batch.engine.co2_gpg, n)
    out.update(fuel_j=fuel_j, fuel_g=fuel_g, fuel_l=fuel_l,
               fuel_l_per_100km=fuel_l / km * 100.0 if km > 0 else zero,
               co2_g_per_km=co2_g / km if km > 0 else zero)
    out.update(part["hybrid"])
    battery_j = part.get("battery_j", zero)
    out.update(battery_j=battery_j, battery_terminal_j=part.get("battery_terminal_j", zero),
               electric_wh_per_km=battery_j / 3600.0 / km if km > 0 else zero,
               soc_start=part.get("soc_start", nan), soc_end=part.get("soc_end", nan))
    out["regen_j"] = part["regen_j"]
    out["traction_j"] = part["traction_j"]
    out["balance_residual_j"] = _col(au.residual_j, n)
    out["throughput_j"] = _col(au.throughput_j, n)
    out.update(part["trace_miss"])
    losses = {k: _col(e[k], n) for k in SINKS if k in e}
    for k in SINKS:
        out[f"loss_{k}_j"] = losses.get(k, nan)
    for g, ks in GROUPS.items():
        out[f"loss_group_{g}_j"] = sum((losses[k] for k in ks if k in losses), zero)
    for k in SOURCES:
        out[f"source_{k}_j"] = _col(e[k], n) if k in e else nan
    return out


def compiled_summaries(tot: dict[str, np.ndarray], batch: Vehicle, cycle: Cycle, n: int) -> dict[str, np.ndarray]:
    """The columns of :func:`summaries` from the compiled totals of battery-electric variants that
    meet the trace (:func:`qsim.kernels.bev.totals`)."""
    from qsim.kernels.bev import LINES

    energy = {k: tot[f"{k}_j"] for k in LINES[:13]}  # the audit lines of qsim.powertrains.bev.evaluate, in its order
    au = balance(energy, tot["stored_magnitude_j"])
    part = {"fuel_g": None, "hybrid": {c: np.full(n, np.nan) for c in HYBRID},
            "battery_j": tot["chemical_j"], "battery_terminal_j": tot["terminal_j"],
            "soc_start": _col(batch.soc_init, n), "soc_end": tot["soc_end"], "regen_j": tot["regen_j"],
            "traction_j": tot["traction_j"], "trace_miss": _trace_met(n)}
    return _assemble(part, au, batch, cycle, n)


def summary_columns() -> list[str]:
    """Names of the columns :func:`summaries` returns, in order."""
    return ([*TOTALS, "trace_miss_limit", *HYBRID] + [f"loss_{k}_j" for k in SINKS]
            + [f"loss_group_{g}_j" for g in GROUPS] + [f"source_{k}_j" for k in SOURCES])


@dataclass
class Group:
    """Variants that share one array pass: a template vehicle and the stacked leaves."""

    template: Vehicle
    index: list[int]  # positions of the variants (caller's numbering)
    leaves: dict[str, list[Any]] = field(default_factory=dict)  # stacked path → value per variant
    narrow: bool = True  # try (1, T) operating points first (see evaluate_stacked)

    def vehicle(self, lo: int = 0, hi: int | None = None) -> tuple[Vehicle, int]:
        """The vehicle of variants ``lo:hi`` with the stacked leaves as arrays, and their count."""
        hi = len(self.index) if hi is None else hi
        n = hi - lo
        if n == 1:  # one variant: plain scalars, exactly what a single run sees
            return with_leaves(self.template, {p: v[lo] for p, v in self.leaves.items()}), 1
        return with_leaves(self.template, {p: stacked(v[lo:hi], p) for p, v in self.leaves.items()}), n


def group_vehicles(vehicles: Sequence[Vehicle], index: Sequence[int]) -> list[Group]:
    """Sort built vehicles into groups of equal structure, stacking the differing numeric leaves."""
    if not vehicles:
        return []
    all_leaves = [leaves(v) for v in vehicles]
    ref = all_leaves[0]
    differing = {p for lv in all_leaves[1:] for p in ref if not same(lv.get(p), ref[p])}
    differing |= {p for lv in all_leaves for p in lv.keys() - ref.keys()}
    numeric = {p for p in differing if all(stackable(p, lv.get(p)) for lv in all_leaves)}
    structural = differing - numeric
    groups: dict[tuple, Group] = {}
    for veh, lv, i in zip(vehicles, all_leaves, index):
        key = structure_key(lv, structural)
        g = groups.get(key)
        if g is None:
            g = groups[key] = Group(template=veh, index=[], leaves={p: [] for p in sorted(numeric)})
        g.index.append(i)
        for p in numeric:
            g.leaves[p].append(lv[p])
    return list(groups.values())


def chunk_size(vehicle: Vehicle, n_intervals: int, elements: int = CHUNK_ELEMENTS) -> int:
    """Variants per array pass so that one flow array holds about ``elements`` values."""
    gears = 1 if vehicle.shift == "schedule" else int(np.size(vehicle.gear_ratios))  # (a schedule: one gear evaluated)
    per_variant = max(1, n_intervals * gears)
    return max(1, elements // per_variant)


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, QsimError):
        return exc.message
    return f"{type(exc).__name__}: {exc}"


def evaluate_group(group: Group, cycle: Cycle, iv: Intervals | None = None, chunk: int | None = None,
                   compiled: bool = True) -> tuple[dict[str, np.ndarray], dict[int, str]]:
    """Totals of every variant of ``group`` over ``cycle`` (columns in ``group.index`` order) and
    the errors of variants whose evaluation failed (by position in ``group.index``).

    Evaluates in chunks of ``chunk`` variants (default :func:`chunk_size`). A chunk that raises
    is re-run variant by variant, so one failing variant does not take the others with it. If the
    array pass itself breaks on a stacked leaf (a parameter a changed chain no longer broadcasts),
    the offending leaves are found, remembered as structure and the group is split.

    Battery-electric variants get their totals from the compiled pass of :mod:`qsim.kernels.bev`
    where the compiled solvers are on (:mod:`qsim.kernels.choice`; ``compiled=False`` never) and it applies,
    in chunks of :data:`COMPILED_CHUNK`; the variants that miss the trace are then evaluated by the
    array chain.
    """
    iv = discretise(cycle) if iv is None else iv
    n = len(group.index)
    chunk = chunk or chunk_size(group.template, iv.n)
    if group.template.powertrain not in VECTORISED_POWERTRAINS and not _stacks(group.template):
        chunk = 1
    # battery-electric variants: their totals in one compiled pass when it is on and applies
    # (qsim.kernels.bev); it keeps no flow arrays, so its chunks are larger
    fast = kernels.bev_totals() if compiled and n > 1 and group.template.powertrain == "bev" else None
    if fast is not None:
        if fast.arguments(group.vehicle(0, 2)[0], iv, 2) is None:
            fast = None
        else:
            array_chunk, chunk = chunk, max(chunk, COMPILED_CHUNK)
    cols = {c: [] for c in summary_columns()}
    errors: dict[int, str] = {}
    pieces: list[tuple[int, dict[str, np.ndarray]]] = []
    for lo in range(0, n, chunk):
        hi = min(n, lo + chunk)
        veh, m = group.vehicle(lo, hi)
        try:
            if m > 1 and fast is not None:
                got = fast.totals(veh, iv, m)
                rows = list(range(lo, hi))  # (not expected: the pass applied to the group's first variants)
                if got is not None:
                    tot, missed, _ = got
                    pieces.append((lo, compiled_summaries(tot, veh, cycle, m)))
                    rows = (lo + np.flatnonzero(missed)).tolist()  # those that miss the trace
                if rows:  # by the array chain (the shortfall, its worst interval, the limiting component)
                    sub = Group(template=group.template, index=[group.index[r] for r in rows],
                                leaves={p: [v[r] for r in rows] for p, v in group.leaves.items()}, narrow=group.narrow)
                    sub_cols, sub_err = evaluate_group(sub, cycle, iv, array_chunk, compiled=False)
                    for k, r in enumerate(rows):
                        pieces.append((r, {c: v[k:k + 1] for c, v in sub_cols.items()}))
                    errors.update({rows[k]: t for k, t in sub_err.items()})
                continue
            if m == 1:
                flows = evaluate(veh, iv, None)
                au = audit(flows.power_w, iv.dt_s)
            elif group.narrow:
                try:
                    flows, au = evaluate_stacked(veh, m, iv, narrow=True)
                except (ValueError, TypeError, IndexError):
                    group.narrow = False
                    flows, au = evaluate_stacked(veh, m, iv)
            else:
                flows, au = evaluate_stacked(veh, m, iv)
            pieces.append((lo, summaries(flows, au, veh, cycle, m)))
            del flows, au  # release this chunk's arrays before the next one is evaluated
            continue
        except QsimError:
            pass
        except (ValueError, TypeError, IndexError) as exc:
            if m > 1 and _find_unstackable(group, lo, hi, iv, exc):
                for sub in _split(group, lo, hi):
                    sub_cols, sub_err = evaluate_group(sub, cycle, iv, chunk)
                    pos = {i: k for k, i in enumerate(group.index)}
                    for k, i in enumerate(sub.index):
                        pieces.append((pos[i], {c: v[k:k + 1] for c, v in sub_cols.items()}))
                    errors.update({pos[sub.index[k]]: t for k, t in sub_err.items()})
                continue
        # one by one: the failing variants record their error
        for k in range(lo, hi):
            v1, _ = group.vehicle(k, k + 1)
            try:
                flows = evaluate(v1, iv, None)
                pieces.append((k, summaries(flows, audit(flows.power_w, iv.dt_s), v1, cycle, 1)))
            except Exception as exc:  # noqa: BLE001 - recorded per variant, the sweep goes on
                errors[k] = _error_text(exc)
    out = {c: _empty_column(c, n) for c in cols}
    for lo, piece in pieces:
        m = len(next(iter(piece.values())))
        for c in out:
            out[c][lo:lo + m] = piece[c]
    return out, errors


def _stacks(veh: Vehicle) -> bool:
    if veh.powertrain != "series_hev":
        return False
    from qsim.powertrains.series_hev import stacks

    return stacks(veh)


def _empty_column(name: str, n: int) -> np.ndarray:
    if name == "trace_miss_limit":
        return np.full(n, None, dtype=object)
    if name == "trace_miss_intervals":
        return np.zeros(n, dtype=np.int64)
    return np.full(n, np.nan)


def _find_unstackable(group: Group, lo: int, hi: int, iv: Intervals, exc: BaseException) -> bool:
    """Find the stacked leaves that break the array pass (two variants, one leaf at a time)."""
    found = False
    for path, vals in group.leaves.items():
        sub = vals[lo:hi]
        j = next((k for k in range(1, len(sub)) if sub[k] != sub[0]), None)
        if j is None:
            continue
        veh = with_leaves(group.template, {path: stacked([sub[0], sub[j]], path)})
        try:
            evaluate_stacked(veh, 2, iv)
        except QsimError:
            continue
        except Exception:  # noqa: BLE001
            _learned_unstackable.add(path)
            found = True
    return found


def _split(group: Group, lo: int, hi: int) -> list[Group]:
    """Regroup variants ``lo:hi`` of ``group`` now that some leaves are structure."""
    bad = [p for p in group.leaves if p in _learned_unstackable]
    keep = [p for p in group.leaves if p not in _learned_unstackable]
    subs: dict[tuple, Group] = {}
    for k in range(lo, hi):
        key = tuple(group.leaves[p][k] for p in bad)
        g = subs.get(key)
        if g is None:
            g = subs[key] = Group(template=with_leaves(group.template, {p: group.leaves[p][k] for p in bad}),
                                  index=[], leaves={p: [] for p in keep})
        g.index.append(group.index[k])
        for p in keep:
            g.leaves[p].append(group.leaves[p][k])
    return list(subs.values())


# --------------------------------------------------------------------------------------------
# Building variants: probes and composition (see the module docstring)


def overrides_raw(raw: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``raw`` with dotted-key overrides set; only the tables along the keys' paths are copied."""
    out = dict(raw)
    for key in overrides:
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                break
            nxt = dict(nxt)
            node[part] = nxt
            node = nxt
    for key, value in overrides.items():
        set_dotted(out, key, copy_tree(value))
    return out


def validate(base: Vehicle, overrides: dict[str, Any]) -> None:
    """Check ``overrides`` against the vehicle schema (raises :class:`VehicleError` like ``load_vehicle``)."""
    try:
        raw = overrides_raw(base.raw, overrides)
        validate_spec(raw, base.source)
    except QsimError as exc:
        raise exc.with_file(base.source) from None


@dataclass
class Plan:
    """How the vehicles of a sweep's variants are built (see the module docstring).

    ``values[k]`` are the distinct values of key ``k``; a variant is a row of ``codes`` (one value
    index per key). In ``"table"`` mode ``probes[k][j]`` holds the leaves that change when key
    ``k`` takes value ``j`` in the reference variant ``ref`` (or the error text of that build).
    """

    base: Vehicle
    keys: tuple[str, ...]
    values: list[list[Any]]
    mode: str  # "table" | "direct"
    reason: str = ""
    ref: tuple[int, ...] = ()
    ref_vehicle: Vehicle | None = None
    ref_leaves: dict[str, Any] = field(default_factory=dict)
    probes: list[dict[int, dict[str, Any] | str]] = field(default_factory=list)
    touched_by: dict[str, tuple[int, ...]] = field(default_factory=dict)  # leaf → keys that change it
    verified: int = 0  # variants built from the file to check the composition
    # per leaf, its value (one key touches it) or its deltas (several keys) by value index of each
    # key: built once (the verification composes one variant at a time)
    _tables: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def overrides(self, code: Sequence[int]) -> dict[str, Any]:
        return {k: self.values[i][int(c)] for i, (k, c) in enumerate(zip(self.keys, code))}

    # ---------------------------------------------------------------- building
    def build(self, codes: NDArray[np.integer]) -> tuple[list[Group], dict[int, str]]:
        """Groups for the variants ``codes`` (rows) and the errors of those that cannot be built,
        both by row position."""
        codes = np.asarray(codes)
        if self.mode == "direct" or not self.keys:
            return self._build_direct(codes, range(len(codes)))
        return self._build_table(codes)

    def _build_direct(self, codes, rows) -> tuple[list[Group], dict[int, str]]:
        built, index, errors = [], [], {}
        for r in rows:
            try:
                built.append(load_vehicle(self.base, self.overrides(codes[r])))
                index.append(r)
            except QsimError as exc:
                errors[r] = exc.message
        return group_vehicles(built, index), errors

    def _build_table(self, codes) -> tuple[list[Group], dict[int, str]]:
        errors = self.invalid(codes)
        direct: list[int] = []
        ok: list[int] = []
        # a variant with a value whose probe failed in the reference context is built from the file
        failed = np.zeros(len(codes), dtype=bool)
        for k, table in enumerate(self.probes):
            bad = [j for j, p in table.items() if isinstance(p, str) and j != self.ref[k]]
            if bad:
                failed |= np.isin(codes[:, k], bad)
        for r in range(len(codes)):
            if r not in errors:
                (direct if failed[r] else ok).append(r)
        groups: list[Group] = []
        if ok:
            groups.extend(self._compose(codes[ok], ok))
        if direct:
            more, errs = self._build_direct(codes, direct)
            groups.extend(more)
            errors.update(errs)
        return groups, errors

    def invalid(self, codes: NDArray[np.integer]) -> dict[int, str]:
        """The schema errors of the variants ``codes`` (by row), exactly as validating each one's TOML
        would give them, with one validation per distinct combination of each *section's* values.

        Validation factorises over the vehicle file's sections: every schema check reads one section,
        except the file-level ones (``schema.VehicleSpec._components``), which couple only the
        sections in :data:`COUPLED_SECTIONS`; those are validated together. A variant is valid if
        the reference variant (which built) with each section group's values of the variant put in is;
        any other variant is validated whole, for its exact error. Keys outside a section
        (``powertrain`` …) are validated per variant.
        """
        groups = section_groups(self.keys)
        if groups is None:
            rows = range(len(codes))
        else:
            bad = np.zeros(len(codes), dtype=bool)
            for cols in groups:
                sub = codes[:, cols]
                combos, where = np.unique(sub, axis=0, return_inverse=True)
                fails = np.zeros(len(combos), dtype=bool)
                for m, combo in enumerate(combos):
                    code = list(self.ref)
                    for c, v in zip(cols, combo):
                        code[c] = int(v)
                    try:
                        validate(self.base, self.overrides(code))
                    except QsimError:
                        fails[m] = True
                bad |= fails[np.ravel(where)]
            rows = np.flatnonzero(bad).tolist()
        errors: dict[int, str] = {}
        for r in rows:
            try:
                validate(self.base, self.overrides(codes[r]))
            except QsimError as exc:
                errors[r] = exc.message
        return errors

    def _leaf_values(self, path: str, codes: NDArray[np.integer]) -> list[Any]:
        """Composed values of one leaf for the variants ``codes``."""
        keys = self.touched_by.get(path, ())
        ref = self.ref_leaves[path]
        if not keys:
            return [ref] * len(codes)
        tables = self._tables.get(path)
        if tables is None:
            tables = self._tables[path] = self._leaf_tables(path, keys, ref)
        if len(keys) == 1:
            table = tables[0]
            return [table[int(c)] for c in codes[:, keys[0]]]
        total = np.full(len(codes), float(ref))
        for k, deltas in zip(keys, tables):
            total += np.array([deltas[int(c)] for c in codes[:, k]])
        return list(total)

    def _leaf_tables(self, path: str, keys: tuple[int, ...], ref: Any) -> list[dict[int, Any]]:
        """For :meth:`_leaf_values`: the leaf's value by value index of its one key, or its change
        from the reference by value index of each of its keys."""
        if len(keys) == 1:
            k = keys[0]
            table = {j: (p.get(path, ref) if isinstance(p, dict) else ref) for j, p in self.probes[k].items()}
            table[self.ref[k]] = ref
            return [table]
        out = []
        for k in keys:
            deltas = {j: float(p.get(path, ref)) - float(ref) for j, p in self.probes[k].items() if isinstance(p, dict)}
            deltas[self.ref[k]] = 0.0
            out.append(deltas)
        return out

    def _compose(self, codes: NDArray[np.integer], index: list[int]) -> list[Group]:
        varying = list(self.touched_by)
        values = {p: self._leaf_values(p, codes) for p in varying}
        numeric = [p for p in varying if stackable(p, 0.0) and all(is_number(x) for x in values[p])]
        structural = [p for p in varying if p not in numeric]
        if not structural:  # (every varying leaf stacks: one group, the lists as they are)
            return [Group(template=self.ref_vehicle, index=list(index), leaves={p: list(values[p]) for p in numeric})]
        groups: dict[tuple, Group] = {}
        for r in range(len(codes)):
            lv = {p: values[p][r] for p in structural}
            key = structure_key(lv, structural)
            g = groups.get(key)
            if g is None:
                g = groups[key] = Group(template=with_leaves(self.ref_vehicle, lv) if lv else self.ref_vehicle,
                                        index=[], leaves={p: [] for p in numeric})
            g.index.append(index[r])
            for p in numeric:
                g.leaves[p].append(values[p][r])
        return list(groups.values())

    def composed_leaves(self, code: Sequence[int]) -> dict[str, Any]:
        """The leaves :meth:`build` would give variant ``code`` (for the verification)."""
        codes = np.asarray([code])
        out = dict(self.ref_leaves)
        for p in self.touched_by:
            out[p] = self._leaf_values(p, codes)[0]
        return out


#: Sections of the vehicle file that a file-level schema check reads together
#: (``schema.VehicleSpec._components``: the series hybrid's SOC thresholds lie inside the battery's
#: window; ``chassis.mass_kg`` may be left out for a coast-down ``road_load.test_mass_kg``). Every
#: other check reads one section (``tests/test_sweep_variants.py`` keeps this list honest).
COUPLED_SECTIONS = (frozenset({"battery", "control"}), frozenset({"chassis", "road_load"}))


def section_groups(keys: Sequence[str]) -> list[list[int]] | None:
    """Key indices grouped by the vehicle-file section they lie in (coupled sections together), or
    None when a key lies outside every section (a file-level key such as ``powertrain``)."""
    by_section: dict[str, list[int]] = {}
    for i, key in enumerate(keys):
        head, dot, _ = key.partition(".")
        if not dot:
            return None
        section = next((min(c) for c in COUPLED_SECTIONS if head in c), head)
        by_section.setdefault(section, []).append(i)
    return list(by_section.values())


def _diff(ref: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    return {p: v for p, v in other.items() if p not in ref or not same(ref[p], v)}


def make_plan(base: Vehicle, keys: Sequence[str], values: Sequence[Sequence[Any]], codes: NDArray[np.integer],
              direct: bool = False, seed: int = 0) -> Plan:
    """Decide how the variants ``codes`` of ``base`` are built (see the module docstring)."""
    keys = tuple(keys)
    values = [list(v) for v in values]
    codes = np.asarray(codes)
    n = len(codes)
    plan = Plan(base=base, keys=keys, values=values, mode="direct")
    if not keys or n == 0:
        plan.reason = "no parameters varied"
        return plan
    if direct:
        plan.reason = "requested"
        return plan
    n_probes = sum(len(v) - 1 for v in values)
    n_check = min(n, max(16, n // 100))
    if n_probes + n_check > n // 2:
        plan.reason = f"{n_probes} probes and {n_check} checks for {n} variants: building each is cheaper"
        return plan
    # reference: the first variant that builds
    ref = None
    for r in range(min(n, 16)):
        try:
            ref_vehicle = load_vehicle(base, plan.overrides(codes[r]))
            ref = tuple(int(c) for c in codes[r])
            break
        except QsimError:
            continue
    if ref is None:
        plan.reason = "none of the first variants builds"
        return plan
    plan.ref, plan.ref_vehicle, plan.ref_leaves = ref, ref_vehicle, leaves(ref_vehicle)
    probes: list[dict[int, dict[str, Any] | str]] = []
    touched: dict[str, list[int]] = {}
    for k, key in enumerate(keys):
        table: dict[int, dict[str, Any] | str] = {}
        for j in range(len(values[k])):
            if j == ref[k]:
                continue
            code = list(ref)
            code[k] = j
            try:
                d = _diff(plan.ref_leaves, leaves(load_vehicle(base, plan.overrides(code))))
            except QsimError as exc:
                table[j] = exc.message
                continue
            table[j] = d
            for p in d:
                if k not in touched.setdefault(p, []):
                    touched[p].append(k)
        probes.append(table)
    plan.probes = probes
    plan.touched_by = {p: tuple(ks) for p, ks in touched.items()}
    for p, ks in plan.touched_by.items():
        if p not in plan.ref_leaves:
            plan.mode, plan.reason = "direct", f"leaf {p} appears only in some variants"
            return plan
        numeric = is_number(plan.ref_leaves[p]) and all(
            is_number(t[p]) for k in ks for t in probes[k].values() if isinstance(t, dict) and p in t)
        if len(ks) > 1 and not numeric:
            plan.mode, plan.reason = "direct", f"{p} depends on {', '.join(keys[k] for k in ks)} together"
            return plan
    # verification: the last variant and a seeded sample, built from the file
    rng = np.random.default_rng(seed)
    rows = sorted({n - 1, *rng.choice(n, size=min(n, n_check), replace=False).tolist()})
    for r in rows:
        code = codes[r]
        try:
            validate(base, plan.overrides(code))
        except QsimError:
            continue
        if any(isinstance(probes[k].get(int(c)), str) for k, c in enumerate(code) if int(c) != ref[k]):
            continue  # built from the file anyway
        try:
            built = leaves(load_vehicle(base, plan.overrides(code)))
        except QsimError:
            plan.mode, plan.reason = "direct", f"variant {r} fails to build but composes"
            return plan
        composed = plan.composed_leaves(code)
        for p, v in built.items():
            c = composed.get(p)
            ok = close(float(v), float(c)) if is_number(v) and is_number(c) else same(v, c)
            if not ok:
                plan.mode, plan.reason = "direct", f"composed {p} differs from the built one (variant {r})"
                return plan
        plan.verified += 1
    plan.mode = "table"
    plan.reason = f"{n_probes} probes, {plan.verified} variants verified"
    return plan
