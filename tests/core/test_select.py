"""qsim.core.select.take: one candidate per interval out of flows evaluated for all candidates at once.

The reference is numpy's own gather (``take_along_axis``) on each field; every comparison is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsim.core.select import take


@dataclass(frozen=True)
class Plain:
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray | float
    d: np.ndarray


@dataclass(frozen=True)
class Checked:
    a: np.ndarray
    n: int = 0

    def __post_init__(self):
        object.__setattr__(self, "n", self.n + 1)  # counts its constructions


def reference(v, idx, shape):
    return np.take_along_axis(np.broadcast_to(v, shape), idx[None], 0)[0]


def test_take_gathers_the_chosen_candidate_of_every_field():
    rng = np.random.default_rng(0)
    shape = (4, 3, 50)  # candidates, variants, time
    idx = rng.integers(0, 4, shape[1:])
    shared = rng.random(shape)  # one array held by two fields (and by two flows)
    first = Plain(a=shared, b=rng.random(shape), c=2.5, d=rng.random((1, 3, 50)))
    second = Plain(a=rng.random((3, 50)), b=shared, c=rng.random((4, 1, 50)), d=rng.random(shape) > 0.5)
    p, none, q = take((first, None, second), idx, shape)
    assert none is None and type(p) is Plain and type(q) is Plain
    np.testing.assert_array_equal(p.a, reference(shared, idx, shape))
    np.testing.assert_array_equal(p.b, reference(first.b, idx, shape))
    assert p.c == 2.5  # not an array: kept
    np.testing.assert_array_equal(p.d, first.d[0])  # the same for every candidate: kept without that axis
    assert q.a is second.a  # no candidate axis: kept as it is
    assert q.b is p.a  # the same array is gathered once and shared again
    np.testing.assert_array_equal(q.c, reference(second.c, idx, shape))  # broadcast along the variants
    assert q.d.dtype == bool and np.array_equal(q.d, reference(second.d, idx, shape))
    # the inputs are unchanged and the outputs are new instances
    assert first.a is shared and p is not first


def test_take_builds_classes_with_post_init_through_their_constructor():
    shape = (2, 5)
    f = Checked(a=np.arange(10.0).reshape(shape))
    (g,) = take((f,), np.array([1, 0, 1, 0, 1]), shape)
    np.testing.assert_array_equal(g.a, [5.0, 1.0, 7.0, 3.0, 9.0])
    assert g.n == 2  # __post_init__ ran for the copy (from the field value 1 it was given)
