"""Component maps: 2-D speed × torque tables and 1-D curves, evaluated vectorised.

A :class:`Map2D` holds its axes, values, units, source and an explicit out-of-range policy:

* ``"clip"``: queries outside the grid take the value at the nearest edge,
* ``"extrapolate"``: the edge cell's bilinear function is continued linearly,
* ``"raise"``: a query outside the grid is an error.

Feasibility (is the operating point inside the machine's envelope?) is judged separately by the
envelope curves, never by the map, so a clipped or extrapolated value is only ever used for points
the chain already flags as infeasible, or inside the envelope where the grid covers it.

Bilinear interpolation is written out directly (index arithmetic and four gathers) rather than with
``scipy.interpolate``: it is several times faster for whole-cycle arrays and keeps scipy off the
start-up path.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qsim.core.errors import MapError, read_text_file
from qsim.kernels.compile import FloatOrArray, Numbers, formula, maximum, minimum, to_index

F64 = NDArray[np.float64]
#: an index or indices into an axis (the compiled loops: one ``int``)
Index = int | NDArray[np.intp]
Cells = NDArray[np.intp]  # (an alias: ``NDArray[np.intp]`` written in a call builds a new generic each time, ~7 µs)
#: points located on a map's first axis (:meth:`Map2D.locate_x`): cells, fractions, fractions within [0, 1]
XCells = tuple[NDArray[np.intp], F64, bool]
POLICIES = ("clip", "extrapolate", "raise")


def _uniform_step(axis: F64) -> float | None:
    """The axis step if the axis is uniform (to 1e-9 relative), else None."""
    d = np.diff(axis)
    # (written out: np.allclose costs ~50 µs, and a map is made for every vehicle built)
    return float(d[0]) if bool(np.all(np.abs(d - d[0]) <= 1e-9 * np.abs(d[0]))) else None


def _locate(axis: F64, q: F64, policy: str, name: str, source: str,
            step: float | None = None) -> tuple[NDArray[np.intp], F64]:
    """Cell index and fractional position of queries ``q`` on a strictly increasing ``axis``.

    Uniform axes are located by arithmetic instead of a binary search.
    """
    if policy == "raise":
        bad = (q < axis[0] - 1e-9 * max(1.0, abs(axis[0]))) | (q > axis[-1] + 1e-9 * max(1.0, abs(axis[-1])))
        if np.any(bad):
            v = float(np.asarray(q)[bad].flat[0])
            raise MapError(f"{name} {v:g} outside the map's range [{axis[0]:g}, {axis[-1]:g}]", file=source,
                           fix="extend the map or choose the 'clip' out-of-range policy")
    i, f = locate_cell(axis, step or 0.0, policy == "clip" or policy == "raise", q)
    # (``q`` is an array, so its cells and fractions are: the formula is element-wise)
    return cast(Cells, i), cast(F64, f)


@formula
def locate_cell(axis: F64, step: float, clipped: bool, q: FloatOrArray) -> tuple[Index, FloatOrArray]:
    """Cell index and fractional position of ``q`` on a strictly increasing ``axis`` (``step``: the
    axis's if uniform, located by arithmetic, else 0: a binary search); ``clipped``: ``q`` held
    within the axis first (else the edge cells extrapolate)."""
    n = axis.shape[0]
    if clipped:  # (np.minimum/np.maximum: np.clip has a large fixed overhead on small arrays)
        q = minimum(maximum(q, axis[0]), axis[n - 1])
    if step > 0.0:
        pos = (q - axis[0]) * (1.0 / step)
        # truncation of pos clamped to [0, n − 2] (pos ≥ 0 already when clipped)
        i = to_index(minimum(pos, n - 2) if clipped else minimum(maximum(pos, 0.0), n - 2))
        return i, pos - i
    # (the bounds of an index are an index: minimum's and maximum's signatures say only "numbers")
    i = minimum(maximum(np.searchsorted(axis, q, side="right") - 1, 0), n - 2)  # type: ignore[assignment]
    x0 = axis[i]
    return i, (q - x0) / (axis[i + 1] - x0)


@formula
def bilinear(flat: F64, dflat: F64, ny: int, i: Index, fx: FloatOrArray, j: Index, fy: FloatOrArray) -> FloatOrArray:
    """The bilinear interpolation of a grid (flat values ``flat`` and second-axis steps ``dflat``,
    ``ny`` columns) in cell ``(i, j)`` at fractions ``(fx, fy)``: ``z00 + (z01 − z00)·fy`` with the
    step gathered (the same number, one pass fewer), then along the first axis."""
    base = i * ny + j
    up = base + ny
    a: FloatOrArray = flat[base] + dflat[base] * fy
    b: FloatOrArray = flat[up] + dflat[up] * fy
    return a + (b - a) * fx


@formula
def along(col: F64, i: Index, f: FloatOrArray) -> FloatOrArray:
    """A column of values over the first axis (``col``) interpolated in cell ``i`` at fraction ``f``."""
    a = col[i]
    return a + (col[i + 1] - a) * f


@formula
def held(f: FloatOrArray) -> Numbers:
    """A fraction held within [0, 1] (a curve constant beyond its ends)."""
    return minimum(maximum(f, 0.0), 1.0)


@formula
def curve_at(y: F64, dy: F64, i: Index, f: Numbers) -> FloatOrArray:
    """A piecewise-linear curve (values ``y``, steps ``dy``) in cell ``i`` at fraction ``f``."""
    return y[i] + dy[i] * f


@dataclass(frozen=True)
class Map2D:
    """Values ``z[i, j]`` over ``x[i]`` (usually speed) × ``y[j]`` (usually torque)."""

    x: F64
    y: F64
    z: F64
    x_name: str = "speed_radps"
    y_name: str = "torque_nm"
    z_name: str = "value"
    source: str = ""
    policy: str = "clip"
    # derived from the grid (no __init__ argument, so dataclasses.replace derives them afresh): the axes'
    # steps where uniform, the values flat and their steps along the second axis; the values at a
    # fixed second-axis value over the first (:meth:`at_x_along`), a cache
    _x_step: float | None = field(init=False, repr=False, compare=False)
    _y_step: float | None = field(init=False, repr=False, compare=False)
    _flat: F64 = field(init=False, repr=False, compare=False)
    _dflat: F64 = field(init=False, repr=False, compare=False)
    _along: dict[float, F64] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.z.shape != (self.x.size, self.y.size):
            raise MapError(f"grid shape {self.z.shape} does not match the axes ({self.x.size} × {self.y.size})",
                           file=self.source, fix="give a complete rectangular grid")
        if self.policy not in POLICIES:
            raise MapError(f"unknown out-of-range policy {self.policy!r}", file=self.source,
                           fix=f"use one of {', '.join(POLICIES)}")
        object.__setattr__(self, "_x_step", _uniform_step(self.x))
        object.__setattr__(self, "_y_step", _uniform_step(self.y))
        object.__setattr__(self, "_flat", np.ascontiguousarray(self.z).ravel())
        # the steps along the second axis, z[i, j+1] − z[i, j], in the same flat layout (the last
        # column, never a cell's left edge, is 0): the lookup gathers them instead of subtracting
        dz = np.zeros_like(self.z, dtype=float)
        dz[:, :-1] = self.z[:, 1:] - self.z[:, :-1]
        object.__setattr__(self, "_dflat", dz.ravel())

    def __call__(self, xq: ArrayLike, yq: ArrayLike) -> F64:
        """Bilinear interpolation at the query points (broadcast together)."""
        xq = np.asarray(xq, dtype=float)
        i, fx = _locate(self.x, xq, self.policy, self.x_name, self.source, self._x_step)
        return self.at_x((i, fx, self.policy != "extrapolate"), yq)

    def locate_x(self, xq: ArrayLike) -> tuple[NDArray[np.intp], F64, bool]:
        """The cells and fractions of ``xq`` on the first axis, and whether the fractions are within
        [0, 1] (not an extrapolating map), for :meth:`at_x` (and for :meth:`Curve.at` of curves on
        the same axis: located once, looked up several times)."""
        i, f = _locate(self.x, np.asarray(xq, dtype=float), self.policy, self.x_name, self.source, self._x_step)
        return i, f, self.policy != "extrapolate"

    def at_x(self, x_cells: XCells, yq: ArrayLike) -> F64:
        """Bilinear interpolation with the first axis already located (:meth:`locate_x`)."""
        i, fx, _ = x_cells
        yq = np.asarray(yq, dtype=float)
        j, fy = _locate(self.y, yq, self.policy, self.y_name, self.source, self._y_step)
        ny = self.y.size
        flat, dflat = self._flat, self._dflat
        base = i * ny + j
        up = base + ny
        # z00 + (z01 − z00)·fy with the step z01 − z00 gathered (the same number, one pass fewer)
        a: F64 = flat[base] + dflat[base] * fy
        b: F64 = flat[up] + dflat[up] * fy
        return a + (b - a) * fx

    def at_x_along(self, x_cells: XCells, y: float) -> F64:
        """:meth:`at_x` at one value ``y`` of the second axis for every point: the map's values at
        ``y`` over its first axis are computed once (as :meth:`at_x` computes them: the same
        operations, so the same bits) and interpolated along it — two gathers instead of four."""
        cols = self._along  # (immutable map: a cache, not state)
        col = cols.get(y)
        if col is None:
            j, fy = _locate(self.y, np.array([y], dtype=float), self.policy, self.y_name, self.source, self._y_step)
            base = np.arange(self.x.size) * self.y.size + j
            col = cols[y] = self._flat[base] + self._dflat[base] * fy
        i, fx, _ = x_cells
        # (cells and fractions of arrays: an array, the formula is element-wise)
        return cast(F64, along(col, i, fx))

    def with_policy(self, policy: str) -> Map2D:
        return replace(self, policy=policy)


@dataclass(frozen=True)
class Curve:
    """A 1-D curve ``y(x)`` with linear interpolation, held constant beyond its ends."""

    x: F64
    y: F64
    x_name: str = "speed_radps"
    y_name: str = "value"
    source: str = ""
    _dy: F64 = field(init=False, repr=False, compare=False)  # derived: see __post_init__

    def __post_init__(self) -> None:
        # the steps y[k+1] − y[k] (for :meth:`at`; a last 0 where a one-point curve has none)
        object.__setattr__(self, "_dy", np.append(np.diff(np.asarray(self.y, dtype=float)), 0.0))

    def __call__(self, xq: F64) -> F64:
        return np.interp(xq, self.x, self.y)

    def at(self, x_cells: XCells) -> F64:
        """The curve at points already located on its axis (cells and fractions from
        :meth:`Map2D.locate_x` of a map on the same axis, see :meth:`shares_axis`). Fractions outside
        [0, 1] (a map that extrapolates) are clipped: the curve is held constant beyond its ends."""
        i, f, inside = x_cells
        # (cells and fractions of arrays: an array, the formula is element-wise)
        return cast(F64, curve_at(self.y, self._dy, i, f if inside else held(f)))

    def shares_axis(self, m: Map2D) -> bool:
        """Whether :meth:`at` may take ``m``'s located points: the same axis."""
        return self.x.shape == m.x.shape and bool(np.array_equal(self.x, m.x))


# --------------------------------------------------------------------------------------------
# Reading


def read_table(path: Path, required: tuple[str, ...]) -> dict[str, F64]:
    """Read a numeric CSV with the ``required`` columns (unit-suffixed headers)."""
    label = str(path)
    text, _ = read_text_file(path, MapError, "CSV", f"a CSV map file with the columns {','.join(required)}")
    rows = [r for r in csv.reader(ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#"))]
    if len(rows) < 2:
        raise MapError("empty map file", file=label, fix=f"give a header ({','.join(required)}) and data rows")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise MapError(f"missing column(s) {', '.join(missing)} (header is {','.join(header)})", file=label,
                       fix=f"the map needs the columns {','.join(required)}")
    out: dict[str, F64] = {}
    for name in required:
        j = header.index(name)
        vals = np.empty(len(rows) - 1)
        for k, r in enumerate(rows[1:]):
            try:
                vals[k] = float(r[j])
            except (ValueError, IndexError):
                cell = r[j] if j < len(r) else ""
                raise MapError(f"line {k + 2}, column {name}: {cell!r} is not a number", file=label,
                               fix="give plain decimal numbers") from None
            if not math.isfinite(vals[k]):
                raise MapError(f"line {k + 2}, column {name}: value is {r[j].strip()}", file=label,
                               fix="give finite numbers (no NaN or inf)")
        out[name] = vals
    return out


def distinct(x: ArrayLike) -> F64:
    """The distinct values of finite ``x``, ascending: ``np.unique``, which imports ``numpy.ma``
    (some 10 ms of every ``qsim run``'s start-up)."""
    s = np.sort(np.asarray(x, dtype=float).ravel())
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s


def grid_from_long(x: F64, y: F64, z: F64, names: tuple[str, str, str], source: str) -> tuple[F64, F64, F64]:
    """Turn long-format rows (x, y, z) into strictly increasing axes and a full grid."""
    xs = distinct(x)
    ys = distinct(y)
    if xs.size < 2 or ys.size < 2:
        raise MapError(f"a map needs at least two distinct values of {names[0]} and {names[1]}", file=source,
                       fix="give a rectangular grid")
    grid = np.full((xs.size, ys.size), np.nan)
    ix = np.searchsorted(xs, x)
    iy = np.searchsorted(ys, y)
    counts = np.zeros_like(grid)
    np.add.at(counts, (ix, iy), 1)
    if np.any(counts > 1):
        a, b = np.argwhere(counts > 1)[0]
        raise MapError(f"duplicate grid point {names[0]}={xs[a]:g}, {names[1]}={ys[b]:g}", file=source,
                       fix="give each grid point once")
    grid[ix, iy] = z
    if np.isnan(grid).any():
        a, b = np.argwhere(np.isnan(grid))[0]
        raise MapError(f"incomplete grid: no value at {names[0]}={xs[a]:g}, {names[1]}={ys[b]:g}", file=source,
                       fix="give a value for every combination of the axis values")
    return xs, ys, grid


def check_increasing(values: F64, name: str, source: str) -> None:
    if values.size < 2 or np.any(np.diff(values) <= 0):
        raise MapError(f"column {name} must be strictly increasing", file=source,
                       fix="sort the rows by this column and remove duplicates")


# --------------------------------------------------------------------------------------------
# Efficiency → loss conversion


def efficiency_to_loss(speed_radps: F64, torque_nm: F64, efficiency: F64) -> F64:
    """Loss power grid ``P_loss(ω, T)`` from an efficiency grid (ADVISOR/QSS convention).

    Motoring (T·ω > 0): ``P_loss = T·ω·(1/η - 1)``; generating (T·ω < 0): ``P_loss = |T·ω|·(1 - η)``.
    Where ``T·ω = 0`` the efficiency says nothing about the loss, so those grid points take the loss
    interpolated from their neighbours: on the zero-torque row, the mean of the adjacent positive- and
    negative-torque rows at the same speed (so no-load losses are neither lost nor invented); on the
    zero-speed column, the value of the first non-zero speed column (copper loss ∝ T² barely depends
    on speed).
    """
    w = speed_radps[:, None]
    t = torque_nm[None, :]
    p = w * t
    eta = efficiency
    loss = np.where(p > 0, p * (1.0 / eta - 1.0), np.abs(p) * (1.0 - eta))
    zero_t = np.flatnonzero(torque_nm == 0.0)
    for j in zero_t:
        nb = [k for k in (j - 1, j + 1) if 0 <= k < torque_nm.size]
        loss[:, j] = np.mean(loss[:, nb], axis=1)
    zero_w = np.flatnonzero(speed_radps == 0.0)
    for i in zero_w:
        k = i + 1 if i + 1 < speed_radps.size else i - 1
        loss[i, :] = loss[k, :]
    return loss
