"""qsim.core.shapes answers what numpy's ndim, shape and size answer, for every kind of argument
the stages pass (numbers, numpy scalars, arrays of any rank, read-only broadcast views, lists)."""

import numpy as np
import pytest

from qsim.core.shapes import ndim_of, shape_of, size_of

CASES = [0, 1, 2.5, -0.0, float("inf"), True, np.float64(3.0), np.int64(2), np.bool_(False),
         np.array(1.0), np.zeros(0), np.ones(5), np.ones((3, 1)), np.broadcast_to(0.0, (2, 4)),
         [1.0, 2.0], [[1, 2, 3]], (4.0,)]


@pytest.mark.parametrize("x", CASES, ids=lambda x: f"{type(x).__name__}{np.shape(x)}")
def test_same_as_numpy(x):
    assert ndim_of(x) == np.ndim(x) and type(ndim_of(x)) is int
    assert shape_of(x) == np.shape(x) and type(shape_of(x)) is tuple
    assert size_of(x) == np.size(x) and type(size_of(x)) is int
