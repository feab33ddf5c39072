"""The compiled Rint solver (:mod:`qsim.kernels.rint`) computes its current with the package's one
Rint current function, compiled from the same Python source (:mod:`qsim.kernels.compile`): the same
numbers, to the bit (one function of a few operations, compiled as it is: nothing to reorder).

The kernel's cache entry is keyed on the source of the formulas it compiles in
(:func:`qsim.kernels.compile.salt`): an edit of :mod:`qsim.battery.current` gets a new entry, never a
stale kernel (tests/kernels/test_compile.py edits a formula in a copy of the package and checks it).
"""

from __future__ import annotations

import numpy as np
import pytest

from qsim.battery.current import rint_current_a

numba = pytest.importorskip("numba")
krint = pytest.importorskip("qsim.kernels.rint")
from qsim.kernels.compile import compiled, salt, sources

compiled()  # (rint_current_a is then callable from compiled code)


@numba.njit(error_model="numpy")
def _compiled_current(e, r, p):
    return rint_current_a(e, r, p)


def test_the_compiled_function_is_the_array_function_to_the_bit():
    rng = np.random.default_rng(3)
    e = rng.uniform(1.0, 900.0, 400)
    r = 10.0 ** rng.uniform(-4.0, 0.0, 400)
    p = rng.uniform(-1.2, 1.2, 400) * e * e / (4.0 * r)  # a fifth of them beyond the maximum power
    p[::37] = 0.0
    p[1::41] = 1e-3
    cur, disc = rint_current_a(e, r, p)
    for i in range(e.size):
        c, d = _compiled_current(e[i], r[i], p[i])
        assert (c, d) == (cur[i], disc[i]), i


def test_the_solved_currents_are_the_function_at_the_solved_ocv_and_resistance():
    tab = krint.tables(np.array([0.0, 0.5, 1.0]), np.array([3.2, 3.7, 4.1]),
                       np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.002, 0.0015, 0.0021, 0.0018]))
    rows = krint.row_params(2.0 * 3600.0, 0.98, 96.0, 96.0 / 2.0)
    t = np.arange(600.0)
    power = 20e3 * np.sin(t / 17.0) + 5e3 * np.cos(t / 3.0)
    power[100:105] = 2e6  # beyond the pack's maximum power: the current of maximum power there
    ocv, r, cur, _, infeasible = krint.solve(power, np.ones_like(power), 0.6, rows, tab)
    assert infeasible[100:105].all() and infeasible.sum() == 5
    ok = ~infeasible
    assert np.array_equal(cur[ok], rint_current_a(ocv, r, power)[0][ok])
    assert np.array_equal(cur[infeasible], (ocv / (2.0 * r))[infeasible])



def test_the_kernels_cache_keys_cover_the_rint_current():
    """The Rint solver's cache entry and the BEV totals pass's (which links the solver in) are keyed
    on battery/current.py too: an edited current never meets a kernel compiled from the old one."""
    from pathlib import Path

    from qsim.battery import current
    from qsim.kernels import bev

    here = Path(current.__file__)
    assert here in sources(krint.soc_path.py_func)
    assert here in sources(bev.totals_pass.py_func, "qsim.kernels.rint")
    assert krint.soc_path.py_func.__qualname__.endswith(salt(krint.soc_path.py_func))
