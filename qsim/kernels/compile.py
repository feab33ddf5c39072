"""One source for a stage's per-element physics: the array passes and the compiled loops.

A stage's formula is a plain Python function of element-wise operations only (arithmetic,
comparisons, ``abs``, ``np.sqrt``, ``np.maximum``/``np.minimum``, indexing a table) with branches
written :func:`select` (``np.where`` on arrays) and structure flags (a Python ``if`` on a
parameter that is the same for every element). Marked :func:`formula`, it is what the array stage
calls with whole arrays, and what a compiled kernel (:mod:`qsim.kernels.bev`, :mod:`qsim.kernels.gear`)
calls with scalars: :func:`compiled` registers every formula with numba (an ``overload`` whose
implementation is the function itself), so a kernel — and a formula calling another — compiles the
same source. Edit a formula and both paths follow.

numba's on-disk cache keys a kernel on its own file only, not on the functions it compiles in.
:func:`salt` hashes the source files of the formulas a kernel reaches (and the other modules it
names), and :func:`kernel` puts that hash in the kernel's name, so the cache never serves a kernel
compiled from older formulas: an edit compiles once into a new cache entry (the old one is left, unused).

Besides :func:`select`, formulas use :func:`maximum`, :func:`minimum` (``np.maximum``/``np.minimum``;
compiled, a scalar comparison, cheaper than numba's scalar ufunc) and :func:`to_index`; ``~`` on a
mask is written ``np.logical_not`` (on a compiled ``bool``, ``~`` is Python's integer complement).
Formulas are inlined into the kernel by numba (``inline="always"``): that keeps the kernels as fast as
hand-written loops.

This module imports numba only inside :func:`compiled` and :func:`kernel`: the array path never does.
"""

from __future__ import annotations

import hashlib
import inspect
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

#: what a formula takes and gives: scalars (the compiled loops) or arrays (the array passes)
FloatOrArray = float | NDArray[np.float64]
BoolOrArray = bool | NDArray[np.bool_]
#: one of them, not a union: mypy checks a formula's body for each (``abs`` of a union is untypable)
FloatOrArrayT = TypeVar("FloatOrArrayT", float, NDArray[np.float64])
#: any numbers, float or integer (an index), scalar or array
Numbers = float | NDArray[Any]
_Fn = TypeVar("_Fn", bound=Callable[..., Any])
F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: the formulas, in the order they were defined
FORMULAS: list = []
_registered: set = set()


def formula(fn: _Fn) -> _Fn:
    """Mark ``fn`` a stage formula (returned unchanged: the array path calls it as it is)."""
    FORMULAS.append(fn)
    return fn


def arrays(x: FloatOrArray) -> F64:
    """``x`` as it is, typed an array: what a formula gives an array stage. A formula is typed for
    both callers (scalars in the compiled loops, arrays in the array passes); an array stage passes
    arrays in, so gets arrays out. Typing only: the identity (its cost one function call)."""
    return cast(F64, x)


def masks(x: BoolOrArray) -> Mask:
    """:func:`arrays` of a formula's mask: ``x`` as it is, typed a boolean array (typing only)."""
    return cast(Mask, x)


def select(cond: BoolOrArray, a: Numbers, b: Numbers) -> Numbers:
    """``a`` where ``cond``, else ``b``, element-wise (``np.where``); compiled, the scalar conditional."""
    return np.where(cond, a, b)


def maximum(a: Numbers, b: Numbers) -> Numbers:
    """``np.maximum`` (NaN-propagating); compiled, the scalar comparison."""
    return np.maximum(a, b)


def minimum(a: Numbers, b: Numbers) -> Numbers:
    """``np.minimum`` (NaN-propagating); compiled, the scalar comparison."""
    return np.minimum(a, b)


def to_index(x: Numbers) -> int | NDArray[np.intp]:
    """``x`` (≥ 0) truncated to an index: ``astype(np.intp)`` of an array; compiled, ``int(x)``."""
    return np.asarray(x).astype(np.intp)


def _scalar_select(cond: BoolOrArray, a: Numbers, b: Numbers) -> Numbers:  # (numba: the same signature)
    return a if cond else b


def _scalar_maximum(a: Numbers, b: Numbers) -> Numbers:
    return a if (a >= b or a != a) else b  # noqa: PLR0124 - the NaN test (compiled for scalars only)


def _scalar_minimum(a: Numbers, b: Numbers) -> Numbers:
    return a if (a <= b or a != a) else b  # noqa: PLR0124 - the NaN test (compiled for scalars only)


def _scalar_index(x: Numbers) -> int | NDArray[np.intp]:
    return int(x)


def compiled():
    """Register every formula (and :func:`select`, :func:`to_index`) with numba, so that compiled code
    calling them compiles their source; returns the ``numba`` module. Idempotent."""
    import numba
    from numba.core.errors import NumbaIRAssumptionWarning
    from numba.extending import overload

    # (a pedantic internal check of numba's that inlining a formula's branches trips; the code is sound)
    warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

    def own(fn, impl):
        if fn not in _registered:
            _registered.add(fn)

            def typer(*args):
                return impl

            typer.__signature__ = inspect.signature(fn)  # (numba matches it against the implementation's)
            overload(fn, inline="always", jit_options={"error_model": "numpy"})(typer)

    own(select, _scalar_select)
    own(to_index, _scalar_index)
    own(maximum, _scalar_maximum)
    own(minimum, _scalar_minimum)
    for fn in FORMULAS:
        own(fn, fn)
    return numba


def _reached(fn, seen: set) -> set:
    """The formulas ``fn`` calls by a global name, and the compiled kernels it calls (their Python
    source, ``py_func``: numba links their code into ``fn``'s), and those they call, into ``seen``."""
    known = set(FORMULAS)
    for name in fn.__code__.co_names:
        obj = fn.__globals__.get(name)
        try:
            target = obj if obj in known else getattr(obj, "py_func", None)
        except TypeError:  # (an unhashable global, e.g. an array: neither)
            target = None
        if target is not None and target not in seen:
            seen.add(target)
            _reached(target, seen)
    return seen


def sources(fn, *extra_modules: str) -> set[Path]:
    """The source files compiled into the kernel ``fn``: those of the formulas and kernels it reaches,
    of ``extra_modules`` and of this module."""
    files = {Path(sys.modules[f.__module__].__file__) for f in _reached(fn, set())}
    files |= {Path(sys.modules[name].__file__) for name in extra_modules}
    files.add(Path(__file__))
    return files


def salt(fn, *extra_modules: str) -> str:
    """A short hash of the source files of every formula the kernel ``fn`` reaches (whole files: the
    module constants a formula reads are compiled in too) and of ``extra_modules`` (dotted names of
    other modules compiled into it, e.g. ``qsim.kernels.rint``)."""
    h = hashlib.sha1()
    for f in sorted(sources(fn, *extra_modules)):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def kernel(*extra_modules: str, **options):
    """Decorator: ``numba.njit(cache=True, **options)`` of the kernel, named with :func:`salt` (the
    cache entry is the name's: a changed formula gets a new one)."""
    numba = compiled()

    def wrap(fn):
        fn.__qualname__ = f"{fn.__qualname__}_{salt(fn, *extra_modules)}"
        return numba.njit(cache=True, **options)(fn)

    return wrap
