"""Which stage parameters of design variants can share one array pass, and how they are stacked.

The chain keeps leading axes free (time is the last axis), so N variants that differ only in numeric
parameters are evaluated at once: each differing parameter becomes an array of shape ``(N, 1)`` in
the stage parameter dataclasses and every flow comes out ``(N, T)``.

Every stage parameter of a :class:`~qsim.io.vehicle.Vehicle` is a *leaf* (a dotted path such as
``road.mass_kg``, :func:`leaves`). Variants whose non-numeric leaves (map arrays, strategies, gear
counts, ``None`` versus a number, flags) are all equal share a pass; the numeric leaves that differ
are stacked. Which numeric leaves the chain cannot broadcast is declared here (:func:`unstackable`),
never found out by running it: such a leaf is structure, so its variants fall into separate groups.
``tests/sweeps/test_sweep_variants.py`` stacks every other numeric leaf of every bundled vehicle and
fails when the declaration is incomplete.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.io.vehicle import Vehicle
from qsim.powertrains import registry

F64 = NDArray[np.float64]

#: Vehicle fields that identify or describe the vehicle but are not stage parameters.
NOT_PARAMETERS = frozenset({"name", "spec", "raw", "source", "sha256", "derived"})

#: Numeric leaves no chain broadcasts over variants: the gearbox efficiency is reshaped onto the gear
#: candidate axis. Each powertrain declares its own besides (``unstackable``, ``unstackable_prefixes``
#: of :class:`qsim.powertrains.registry.Powertrain`).
UNSTACKABLE = frozenset({"gearbox.efficiency"})

#: The leaf that gives every flow from the wheel on one row per variant: the test mass enters the
#: inertial force of every interval. Only with it stacked may the operating points stay ``(1, T)``
#: (:func:`narrow`): the stages that shape a state or a mask after their inputs' rows (the battery,
#: the gear candidates, the trace-miss ratio) then see ``(N, T)`` inputs.
NARROW_NEEDS = "road.mass_kg"

#: Leaves the accessories stage broadcasts to the operating points' shape, which ``(1, T)``
#: operating points cannot hold.
NARROW_EXCLUDES = frozenset({"accessories.electrical_power_w", "accessories.mechanical_power_w"})


def unstackable(vehicle: Vehicle) -> frozenset[str]:
    """The numeric leaves of ``vehicle`` the chain cannot take as ``(N, 1)`` arrays (structure)."""
    pt = registry.of(vehicle)
    prefixes = pt.unstackable_prefixes
    return UNSTACKABLE | set(pt.unstackable) | {p for p in leaves(vehicle) if prefixes and p.startswith(prefixes)}


def narrow(vehicle: Vehicle, stacked_paths: Iterable[str]) -> bool:
    """Whether variants of ``vehicle`` that differ in ``stacked_paths`` may be evaluated on ``(1, T)``
    operating points, so that flows no stacked leaf reaches (the aerodynamic drag when the mass
    varies) are computed once (see :data:`NARROW_NEEDS`)."""
    paths = set(stacked_paths)
    return NARROW_NEEDS in paths and not paths & NARROW_EXCLUDES


_FIELD_NAMES: dict[type, tuple[str, ...] | None] = {}


def _field_names(cls: type) -> tuple[str, ...] | None:
    """The field names of a dataclass type (None for any other type), looked up once per type."""
    try:
        return _FIELD_NAMES[cls]
    except KeyError:
        # (fields without an __init__ argument are derived caches, not parameters)
        names = tuple(f.name for f in dataclasses.fields(cls) if f.init) if dataclasses.is_dataclass(cls) else None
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


def stackable(path: str, v: Any, declared: frozenset[str]) -> bool:
    """Whether a leaf can be stacked as an ``(N, 1)`` array, given the vehicle's
    :func:`unstackable` leaves ``declared`` (otherwise it is structure)."""
    return is_number(v) and path not in declared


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
                                          for f in dataclasses.fields(a) if f.init)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if is_number(a) and is_number(b):
        fa, fb = float(a), float(b)
        return fa == fb or (math.isnan(fa) and math.isnan(fb))
    try:
        return bool(a == b) and type(a) is type(b)
    except Exception:  # noqa: BLE001  # pragma: no cover - an exotic leaf's == may raise anything: not the same
        return False


_ABSENT = "<absent>"


def _canon(v: Any) -> Any:
    """A hashable, exact stand-in for a leaf value (arrays by bytes, dataclasses by fields)."""
    if isinstance(v, np.ndarray):
        return ("ndarray", v.dtype.str, v.shape, v.tobytes())
    if is_number(v):
        return ("number", float(v))
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return (type(v).__qualname__,) + tuple((f.name, _canon(getattr(v, f.name)))
                                              for f in dataclasses.fields(v) if f.init)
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
