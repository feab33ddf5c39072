"""Heap settings for whole-cycle array passes (glibc only), applied by an explicit :func:`tune`.

A run allocates a few hundred short-lived arrays of 10–60 kB per cycle (a conventional car's gear
candidates are 5 × 1369 doubles each). With glibc's defaults the heap is trimmed back to the
operating system whenever more than 128 kB lie free at its top, so every run faults the same pages
in again (README, Speed). :func:`tune` therefore sets the values glibc's own dynamic tuning reaches
after the first large free:

* ``M_MMAP_THRESHOLD`` 32 MiB: arrays below it come from the heap, not a fresh ``mmap`` each time;
* ``M_TRIM_THRESHOLD`` 64 MiB and ``M_TOP_PAD`` 16 MiB: up to that much freed heap is kept for reuse.

The cost is at most that much resident memory kept after a burst of work; no result changes.
Nothing is changed when ``QSIM_MALLOC=system`` is set, when any ``MALLOC_*_`` tuning variable is
already set (the user's own glibc settings win), or off glibc (macOS, Windows, musl).

The settings are the whole process's, so ``import qsim`` leaves them alone: the ``qsim`` command
(:func:`qsim.cli.app.main`) and the benchmarks call :func:`tune` at their start, and a program
that embeds qsim may do the same.
"""

from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD = -1
M_TOP_PAD = -2
M_MMAP_THRESHOLD = -3
SETTINGS = ((M_MMAP_THRESHOLD, 32 << 20), (M_TRIM_THRESHOLD, 64 << 20), (M_TOP_PAD, 16 << 20))
USER_VARIABLES = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_")

applied = False  # whether :func:`tune` changed the settings in this process


def wanted(environ=os.environ, platform: str = sys.platform) -> bool:
    """Whether qsim should set the heap parameters here."""
    if environ.get("QSIM_MALLOC", "").strip().lower() == "system":
        return False
    if any(v in environ for v in USER_VARIABLES):
        return False
    return platform.startswith("linux")


def tune() -> bool:
    """Apply :data:`SETTINGS` through glibc's ``mallopt`` (once); True if they are in effect."""
    global applied
    if applied or not wanted():
        return applied
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library the interpreter runs on
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    applied = all(mallopt(param, value) == 1 for param, value in SETTINGS)
    return applied
