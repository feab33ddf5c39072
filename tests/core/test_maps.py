"""qsim.core.maps: bilinear maps, curves, out-of-range policies, CSV reading, efficiency → loss.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from qsim.core.errors import MapError
from qsim.core.maps import Curve, Map2D, check_increasing, efficiency_to_loss, grid_from_long, read_table


def bilinear(x, y):
    """A function in the span of {1, x, y, x·y}: bilinear interpolation must reproduce it exactly."""
    return 3.0 - 0.5 * x + 2.0 * y + 0.25 * x * y


AXES = {
    "uniform": (np.linspace(0.0, 10.0, 6), np.linspace(-4.0, 4.0, 5)),
    "uneven": (np.array([0.0, 0.5, 3.0, 3.5, 10.0]), np.array([-4.0, -1.0, 0.0, 0.1, 4.0])),
}


@pytest.mark.parametrize("axes", AXES.values(), ids=AXES.keys())
def test_bilinear_reproduces_a_bilinear_function(axes):
    x, y = axes
    m = Map2D(x, y, bilinear(x[:, None], y[None, :]))
    rng = np.random.default_rng(1)
    xq, yq = rng.uniform(0, 10, 500), rng.uniform(-4, 4, 500)
    np.testing.assert_allclose(m(xq, yq), bilinear(xq, yq), rtol=1e-12, atol=1e-12)
    # grid points themselves, and a scalar query
    np.testing.assert_allclose(m(x[:, None], y[None, :]), bilinear(x[:, None], y[None, :]), atol=1e-12)
    assert float(m(2.0, 1.0)) == pytest.approx(bilinear(2.0, 1.0), rel=1e-12)


def test_bilinear_is_linear_along_each_axis_between_grid_points():
    # z = x² on the grid: the map interpolates the chord, not the parabola
    x = np.array([0.0, 1.0, 2.0])
    y = np.array([0.0, 1.0])
    m = Map2D(x, y, np.repeat((x**2)[:, None], 2, axis=1))
    assert float(m(1.5, 0.3)) == pytest.approx(0.5 * (1.0 + 4.0))


@pytest.mark.parametrize("axes", AXES.values(), ids=AXES.keys())
def test_out_of_range_policies(axes):
    x, y = axes
    z = bilinear(x[:, None], y[None, :])
    xq = np.array([-2.0, 12.0, 5.0])
    yq = np.array([1.0, -1.0, 7.0])
    # clip: the value at the nearest edge of the grid
    clipped = Map2D(x, y, z, policy="clip")(xq, yq)
    np.testing.assert_allclose(clipped, bilinear(np.clip(xq, 0, 10), np.clip(yq, -4, 4)), rtol=1e-12)
    # extrapolate: the edge cell's bilinear function continued, exact for a bilinear function
    extra = Map2D(x, y, z, policy="extrapolate")(xq, yq)
    np.testing.assert_allclose(extra, bilinear(xq, yq), rtol=1e-12)
    with pytest.raises(MapError, match="outside the map's range"):
        Map2D(x, y, z, policy="raise")(xq, yq)
    # inside the grid "raise" is silent
    Map2D(x, y, z, policy="raise")(np.array([1.0]), np.array([0.0]))


def test_map_rejects_a_wrong_grid_or_policy():
    with pytest.raises(MapError, match="grid shape"):
        Map2D(np.arange(3.0), np.arange(2.0), np.zeros((2, 3)))
    with pytest.raises(MapError, match="policy"):
        Map2D(np.arange(3.0), np.arange(2.0), np.zeros((3, 2)), policy="wrap")


def test_curve_is_linear_and_held_beyond_its_ends():
    c = Curve(np.array([0.0, 10.0, 20.0]), np.array([5.0, 15.0, 5.0]))
    np.testing.assert_allclose(c(np.array([-5.0, 5.0, 15.0, 30.0])), [5.0, 10.0, 10.0, 5.0])


# ------------------------------------------------------------------------------------ reading


def test_read_table_and_long_grid(tmp_path):
    p = tmp_path / "m.csv"
    # rows in any order make the same grid
    p.write_text("speed_radps,torque_nm,efficiency\n10,1,0.8\n0,0,0.5\n0,1,0.6\n10,0,0.7\n")
    cols = read_table(p, ("speed_radps", "torque_nm", "efficiency"))
    x, y, z = grid_from_long(cols["speed_radps"], cols["torque_nm"], cols["efficiency"], ("w", "t", "eta"), str(p))
    np.testing.assert_array_equal(x, [0, 10])
    np.testing.assert_array_equal(y, [0, 1])
    np.testing.assert_array_equal(z, [[0.5, 0.6], [0.7, 0.8]])


@pytest.mark.parametrize("text, message", [
    ("speed_radps,torque_nm,efficiency\n0,0,nan\n0,1,0.5\n", "value is nan"),
    ("speed_radps,torque_nm,efficiency\n0,0,abc\n", "is not a number"),
    ("speed_radps,torque_nm\n0,0\n", "missing column(s) efficiency"),
    ("speed_radps,torque_nm,efficiency\n", "empty map file"),
])
def test_read_table_errors(tmp_path, text, message):
    p = tmp_path / "m.csv"
    p.write_text(text)
    with pytest.raises(MapError) as exc:
        read_table(p, ("speed_radps", "torque_nm", "efficiency"))
    assert message in exc.value.message and exc.value.file == str(p)


def test_incomplete_or_duplicate_grid_is_an_error():
    with pytest.raises(MapError, match="incomplete grid"):
        grid_from_long(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), np.ones(3), ("w", "t", "z"), "m")
    with pytest.raises(MapError, match="duplicate grid point"):
        grid_from_long(np.array([0.0, 0.0, 1.0, 1.0, 1.0]), np.array([0.0, 1.0, 0.0, 1.0, 1.0]), np.ones(5),
                       ("w", "t", "z"), "m")


def test_check_increasing():
    check_increasing(np.array([0.0, 1.0, 3.0]), "speed_radps", "m")
    for bad in ([0.0, 2.0, 1.0], [0.0, 1.0, 1.0]):
        with pytest.raises(MapError, match="strictly increasing"):
            check_increasing(np.array(bad), "speed_radps", "m")


# ------------------------------------------------------------------------------------ efficiency → loss


def test_efficiency_to_loss_by_hand():
    w = np.array([0.0, 100.0, 200.0])
    t = np.array([-50.0, 0.0, 50.0])
    eta = np.full((3, 3), 0.8)
    loss = efficiency_to_loss(w, t, eta)
    # motoring: P_in = P_out/η, loss = T·ω·(1/η - 1); generating: loss = |T·ω|·(1 - η)
    assert loss[1, 2] == pytest.approx(50 * 100 * 0.25)
    assert loss[2, 0] == pytest.approx(50 * 200 * 0.2)
    # zero torque: mean of the neighbouring rows (no loss invented or lost at T = 0)
    assert loss[2, 1] == pytest.approx(0.5 * (50 * 200 * 0.25 + 50 * 200 * 0.2))
    # zero speed: the first non-zero speed column (copper loss barely depends on speed)
    np.testing.assert_allclose(loss[0], loss[1])


@settings(max_examples=80, deadline=None)
@given(hnp.arrays(np.float64, (4, 5), elements=st.floats(0.05, 1.0)), st.floats(0.0, 2000.0), st.floats(-400, 400))
def test_efficiency_at_most_one_means_loss_never_negative(eta, wq, tq):
    # a machine with η ≤ 1 everywhere cannot produce energy: every grid loss is ≥ 0, and so is every
    # interpolated loss (a convex combination of grid values inside, the edge value when clipped)
    w = np.array([0.0, 300.0, 900.0, 2000.0])
    t = np.array([-400.0, -100.0, 0.0, 100.0, 400.0])
    loss = efficiency_to_loss(w, t, eta)
    assert np.all(loss >= 0.0)
    assert float(Map2D(w, t, loss)(np.array([wq]), np.array([tq]))[0]) >= 0.0


def test_flat_efficiency_map_gives_electric_power_exactly():
    # T·ω·(1/η - 1) is bilinear, so inside cells of one torque sign the map is exact
    w = np.array([0.0, 1.0, 600.0, 1200.0])
    t = np.array([-400.0, -1.0, 0.0, 1.0, 400.0])
    eta = 0.9
    m = Map2D(w, t, efficiency_to_loss(w, t, np.full((4, 5), eta)))
    wq, tq = np.array([50.0, 700.0, 1100.0]), np.array([30.0, 250.0, -120.0])
    expected = np.where(tq > 0, tq * wq * (1 / eta - 1), -tq * wq * (1 - eta))
    np.testing.assert_allclose(m(wq, tq), expected, rtol=1e-12)


def test_located_lookups_equal_the_direct_ones():
    # Map2D.locate_x/at_x and Curve.at (the engine stage locates its speeds once for the fuel map and
    # both envelope curves) against Map2D.__call__ and numpy.interp, inside and beyond the axes
    x, y = np.linspace(50.0, 650.0, 13), np.linspace(-20.0, 180.0, 11)
    m = Map2D(x, y, bilinear(x[:, None], y[None, :]) + np.sin(x)[:, None])
    c = Curve(x, np.cos(x / 90.0) * 100.0)
    rng = np.random.default_rng(7)
    xq, yq = rng.uniform(0.0, 700.0, (5, 400)), rng.uniform(-40.0, 200.0, (5, 400))
    cells = m.locate_x(xq)
    np.testing.assert_allclose(m.at_x(cells, yq), m(xq, yq), rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(c.at(cells), np.interp(xq, x, c.y), rtol=1e-13, atol=1e-11)
    assert c.at(cells).shape == xq.shape
    # an extrapolating map's cells too: the curve is still held constant beyond its ends
    cells = m.with_policy("extrapolate").locate_x(xq)
    assert np.any(cells[1] > 1.0) and np.any(cells[1] < 0.0)
    np.testing.assert_allclose(c.at(cells), np.interp(xq, x, c.y), rtol=1e-13, atol=1e-11)
    # only a map on the same axis may lend its cells to a curve
    assert c.shares_axis(m) and c.shares_axis(m.with_policy("extrapolate"))
    assert not Curve(x + 1.0, c.y).shares_axis(m)
    assert not Curve(x[:-1], c.y[:-1]).shares_axis(m)


@pytest.mark.parametrize("policy", ["clip", "extrapolate"])
@pytest.mark.parametrize("y0", [0.0, 37.3, -35.0, 250.0])  # on the axis, inside a cell, beyond both ends
@pytest.mark.parametrize("axes", AXES.values(), ids=AXES.keys())
def test_lookup_along_one_y_is_the_bilinear_lookup_bit_for_bit(axes, y0, policy):
    # Map2D.at_x_along (the engine's fuel at zero torque in the overrun band) precomputes the map at
    # one torque over the speed axis; it must give what at_x gives at that torque, to the bit
    x, y = axes
    x, y = x * 60.0 + 50.0, y * 40.0
    m = Map2D(x, y, bilinear(x[:, None], y[None, :]) + np.sin(x)[:, None] * np.cos(y)[None, :], policy=policy)
    xq = np.random.default_rng(3).uniform(0.0, 800.0, (5, 300))
    cells = m.locate_x(xq)
    np.testing.assert_array_equal(m.at_x_along(cells, y0), m.at_x(cells, np.full(xq.shape, y0)))
    np.testing.assert_array_equal(m.at_x_along(cells, y0), m(xq, y0))  # (cached: a second call)


def test_distinct_values_are_numpys_unique():
    # maps.distinct stands in for np.unique on the start-up path (which would import numpy.ma)
    from qsim.core.maps import distinct

    rng = np.random.default_rng(5)
    x = np.round(rng.normal(size=500), 1)
    for v in (x, x[:1], x[:0], np.array([0.0, -0.0, 3.0, 3.0, -2.5]), np.arange(6.0).reshape(2, 3)):
        np.testing.assert_array_equal(distinct(v), np.unique(v))
