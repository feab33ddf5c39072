"""The compiled Rint solver (:mod:`qsim.kernels.rint`) computes its current with the package's one
Rint current function, compiled from the same Python source: the same numbers, to the bit.

The second test also catches a stale numba cache: the kernel's cache is keyed on its own file only,
so an edit of :mod:`qsim.battery.current` that leaves a cached kernel with the old formula fails here
(clear ``qsim/kernels/__pycache__/rint.*.nb*`` then).
"""

from __future__ import annotations

import numpy as np
import pytest

from qsim.battery.current import rint_current_a

numba = pytest.importorskip("numba")
krint = pytest.importorskip("qsim.kernels.rint")


def test_the_compiled_function_is_the_array_function_to_the_bit():
    rng = np.random.default_rng(3)
    e = rng.uniform(1.0, 900.0, 400)
    r = 10.0 ** rng.uniform(-4.0, 0.0, 400)
    p = rng.uniform(-1.2, 1.2, 400) * e * e / (4.0 * r)  # a fifth of them beyond the maximum power
    p[::37] = 0.0
    p[1::41] = 1e-3
    cur, disc = rint_current_a(e, r, p)
    for i in range(e.size):
        c, d = krint._rint_current_a(e[i], r[i], p[i])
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
