"""``np.ndim``, ``np.shape`` and ``np.size`` without their cost on a Python number.

numpy's versions try the argument's attribute first and, for a ``float`` or ``int``, build an
exception and an array to answer 0 (about 2 µs each, ten times an array's answer). The stages ask
them of parameters, mostly plain numbers, a few dozen times a run; these answer the same.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_NUMBER = (float, int, bool)


def ndim_of(x: Any) -> int:
    """``np.ndim(x)``."""
    t = type(x)
    if t is np.ndarray:
        n: int = x.ndim
        return n
    return 0 if t in _NUMBER else int(np.ndim(x))


def shape_of(x: Any) -> tuple[int, ...]:
    """``np.shape(x)``."""
    t = type(x)
    if t is np.ndarray:
        s: tuple[int, ...] = x.shape
        return s
    return () if t in _NUMBER else tuple(np.shape(x))


def size_of(x: Any) -> int:
    """``np.size(x)``."""
    t = type(x)
    if t is np.ndarray:
        n: int = x.size
        return n
    return 1 if t in _NUMBER else int(np.size(x))
