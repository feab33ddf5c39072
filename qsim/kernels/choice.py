"""Which solvers the sequential and the searching parts use: vectorised array passes, or compiled loops.

Two solvers of the Rint pack's SOC path give the same numbers (within their 1e-10 tolerance): the
array fixed point of :func:`qsim.battery.rint.rint` (numpy only) and the compiled loop of
:mod:`qsim.kernels.rint` (``numba``, the ``qsim-vehicle[fast]`` extra), faster per interval. A
conventional car's ``min_fuel`` gear choice likewise has two: the array pass over every gear
(:func:`qsim.powertrains.conventional.driveline`) and the compiled choice of :mod:`qsim.kernels.gear`, whose costs
are the array pass's to round-off and which breaks ties by the same rule (:func:`qsim.stages.gearbox.tie`: among
gears whose cost lies within ``TIE·(1 + |least|)`` of the cheapest the lowest wins), so it picks the same gears
but where costs tie, and the run agrees within the tolerances ``tests/kernels/test_gear_kernel.py`` states.
The compiled ones have a start-up cost, though: importing numba and loading the machine code takes
about as long as the array solver needs for some thousands of UDDS runs (the measurements:
docs/internals.md, "Measured speeds"). Hence:

``QSIM_KERNELS`` (environment)
    ``auto`` (default): the array passes, except in a sweep (``qsim sweep``, :func:`qsim.sweeps.sweep.run_sweep`)
    of at least :data:`AUTO_MIN_INTERVALS` variant-intervals (a series hybrid's:
    :data:`AUTO_MIN_INTERVALS_SERIES`) when numba is installed;
    ``numba``: always the compiled solvers (an error if numba is missing) — for your own loops of
    in-process runs, and what ``benchmarks/`` measures as "compiled";
    ``numpy``: always the array passes.

A sweep decides once (:func:`for_sweep`) and hands its choice to its workers in the sweep context,
so worker processes need no environment of their own.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import importlib.util
import os
from collections.abc import Iterator

from qsim.core.errors import OptionError

MODES = ("auto", "numpy", "numba")
AUTO_MIN_INTERVALS = 4_000_000  # ≈ 3 000 UDDS variants: where the compiled solver's start-up pays
# a series hybrid's rule strategy gains more per interval compiled (its event loop's SOC look-aheads
# become one pass), so there it pays sooner, from ≈ 400 UDDS variants
AUTO_MIN_INTERVALS_SERIES = 500_000
# the compiled solver is in use for the sweep block being run (auto mode); a context variable, so
# that the threads of a Dask worker running blocks side by side do not see each other's setting
_active: contextvars.ContextVar[bool] = contextvars.ContextVar("qsim_kernels_active", default=False)


def mode() -> str:
    """The choice in ``QSIM_KERNELS`` (``auto`` when unset)."""
    m = os.environ.get("QSIM_KERNELS", "").strip().lower() or "auto"
    if m not in MODES:
        raise OptionError(f"QSIM_KERNELS={m!r} is not a solver choice", fix=f"set it to one of {', '.join(MODES)}")
    return m


@functools.cache
def _compiled(name: str = "rint"):
    """(the compiled module ``qsim.<name>`` or None, why not) — tried once per process."""
    try:
        mod = importlib.import_module(f"{__package__}.{name}")
    except Exception as exc:  # noqa: BLE001 — numba missing, or it cannot compile or cache here (read-only install)
        return None, f"{type(exc).__name__}: {exc}"
    return mod, ""


def available() -> bool:
    """Whether the compiled solver can be used: numba is installed (found, not imported — the
    parent of a process-pool sweep need not pay its start-up; a sweep whose workers then fail to
    load the solver falls back to the array one)."""
    return importlib.util.find_spec("numba") is not None


def _module(name: str = "rint"):
    """``qsim.<name>`` (:mod:`qsim.kernels.rint`, :mod:`qsim.kernels.gear`) when the compiled solvers
    are to be used now, else ``None``."""
    m = mode()
    if m == "numpy" or (m == "auto" and not _active.get()):
        return None
    mod, why = _compiled(name)
    if mod is None and m == "numba":
        raise OptionError(f"QSIM_KERNELS=numba but the compiled solver cannot be loaded ({why})",
                          fix="pip install 'qsim-vehicle[fast]' or unset QSIM_KERNELS; with numba installed, set "
                              "NUMBA_CACHE_DIR to a writable folder")
    return mod


def rint_solver():
    """The compiled Rint SOC solver (:func:`qsim.kernels.rint.solve`), or ``None`` for the array passes."""
    mod = _module()
    return None if mod is None else mod.solve


def rule_solver():
    """The compiled rule strategies of a series hybrid with the pack's SOC in the same pass
    (:func:`qsim.kernels.rint.hysteresis`), or ``None`` for the event loop of
    :mod:`qsim.strategies.rules`. Chosen with the battery solver: the same switch."""
    mod = _module()
    return None if mod is None else mod.hysteresis


def gear_chooser():
    """The compiled ``min_fuel`` gear choice of a conventional car (:func:`qsim.kernels.gear.choose`),
    or ``None`` for the array pass over every gear. Chosen with the battery solver: the same switch."""
    mod = _module("gear")
    return None if mod is None else mod.choose


def shift_sequencer():
    """The compiled shift state machine of an automatic gearbox's shift map
    (:func:`qsim.kernels.shift.sequence`, the source of :func:`qsim.stages.shift_map.sequence`), or
    ``None`` for that function on Python lists. Chosen with the battery solver: the same switch."""
    mod = _module("shift")
    return None if mod is None else mod.sequence


def bev_totals():
    """The compiled totals of stacked battery-electric variants (:mod:`qsim.kernels.bev`, for
    :func:`qsim.sweeps.groups.evaluate_group`), or ``None`` for the array passes. The same switch."""
    return _module("bev")


def for_sweep(n_intervals: int, least: int | None = None) -> str:
    """The solver a sweep of ``n_intervals`` variant-intervals (variants × cycle intervals) uses:
    ``"numba"`` or ``"numpy"`` (see the module docstring); ``least``: the powertrain's own threshold
    in ``auto`` mode (its declaration's ``sweep_auto_min_intervals``; None: :data:`AUTO_MIN_INTERVALS`)."""
    m = mode()
    if m == "auto":
        least = AUTO_MIN_INTERVALS if least is None else least
        return "numba" if n_intervals >= least and available() else "numpy"
    return m


@contextlib.contextmanager
def using(choice: str) -> Iterator[None]:
    """Within the block, ``auto`` mode uses the solver ``choice`` (``"numba"`` or ``"numpy"``); an
    explicit ``QSIM_KERNELS`` still wins."""
    token = _active.set(choice == "numba")
    try:
        yield
    finally:
        _active.reset(token)
