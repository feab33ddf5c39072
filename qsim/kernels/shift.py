"""Compiled shift state machine of an automatic gearbox (optional: needs ``numba``, ``qsim-vehicle[fast]``).

The source is :func:`qsim.stages.shift_map.sequence`, the function the array path runs on Python
lists: compiled here as it is (numba's ``njit`` of the same function object's code), so the two
make the same decisions (``tests/stages/test_shift_map.py``). Its cache entry is keyed on that
module's source (:func:`qsim.kernels.compile.salt`).
"""

from __future__ import annotations

import types

from qsim.kernels.compile import kernel
from qsim.stages import shift_map

# a copy of the function (same code object), so that naming the kernel leaves the stage's own alone
_source = types.FunctionType(shift_map.sequence.__code__, shift_map.sequence.__globals__, "sequence")
_source.__module__ = shift_map.__name__
sequence = kernel("qsim.stages.shift_map")(_source)
