"""Groups of design variants, each evaluated in one array pass per chunk.

A :class:`Group` is a template vehicle and the per-variant values of its stacked leaves
(:mod:`qsim.sweeps.stack`). :func:`evaluate_group` runs the chain for all of them at once: the
stacked leaves become ``(N, 1)`` arrays, the cycle's operating points are broadcast (zero-copy) to
``(N, T)``, :func:`qsim.core.chain.evaluate` returns every flow as ``(N, T)``, and
:func:`qsim.sweeps.summaries.summaries` turns them into one row of totals per variant.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qsim.core.audit import Audit, audit
from qsim.core.chain import evaluate
from qsim.core.cycle import Cycle, Intervals, discretise
from qsim.core.errors import QsimError
from qsim.core.flows import Flows
from qsim.io.vehicle import Vehicle
from qsim.kernels import choice as kernels
from qsim.powertrains import registry
from qsim.sweeps.stack import leaves, narrow, same, stackable, stacked, structure_key, unstackable, with_leaves
from qsim.sweeps.summaries import compiled_summaries, empty_column, summaries, summary_columns

#: Powertrains whose chain takes design variants on leading axes; the series hybrid's does when its
#: strategy runs compiled (:func:`qsim.powertrains.series_hev.stacks`), else its variants are evaluated one at a time.

#: Elements (variants × intervals × gear candidates) per array pass: 400 kB per flow array, so
#: that the chain's temporaries stay near the core's caches (36 variants of UDDS a pass). It also
#: bounds the memory of a sweep of any size (about 22 MB of arrays per pass).
CHUNK_ELEMENTS = 50_000
#: Variants per call of the compiled totals (:mod:`qsim.kernels.bev`): it keeps no flow arrays, so
#: a larger chunk costs a few MB and spares calls.
COMPILED_CHUNK = 2048

#: A piece of a group's results: the position of its first variant and its columns.
Piece = tuple[int, dict[str, np.ndarray]]


@dataclass
class Group:
    """Variants that share one array pass: a template vehicle and the stacked leaves."""

    template: Vehicle
    index: list[int]  # positions of the variants (caller's numbering)
    leaves: dict[str, list[Any]] = field(default_factory=dict)  # stacked path → value per variant

    def vehicle(self, lo: int = 0, hi: int | None = None) -> tuple[Vehicle, int]:
        """The vehicle of variants ``lo:hi`` with the stacked leaves as arrays, and their count."""
        hi = len(self.index) if hi is None else hi
        n = hi - lo
        if n == 1:  # one variant: plain scalars, exactly what a single run sees
            return with_leaves(self.template, {p: v[lo] for p, v in self.leaves.items()}), 1
        return with_leaves(self.template, {p: stacked(v[lo:hi], p) for p, v in self.leaves.items()}), n

    def take(self, rows: Sequence[int]) -> Group:
        """The variants at positions ``rows`` as a group of their own."""
        return Group(template=self.template, index=[self.index[r] for r in rows],
                     leaves={p: [v[r] for r in rows] for p, v in self.leaves.items()})


def group_vehicles(vehicles: Sequence[Vehicle], index: Sequence[int]) -> list[Group]:
    """Sort built vehicles into groups of equal structure, stacking the differing numeric leaves."""
    if not vehicles:
        return []
    all_leaves = [leaves(v) for v in vehicles]
    ref = all_leaves[0]
    # (one vehicle per powertrain: what cannot be stacked is declared per vehicle)
    declared = frozenset().union(*(unstackable(v) for v in {v.powertrain: v for v in vehicles}.values()))
    differing = {p for lv in all_leaves[1:] for p in ref if not same(lv.get(p), ref[p])}
    differing |= {p for lv in all_leaves for p in lv.keys() - ref.keys()}
    numeric = {p for p in differing if all(stackable(p, lv.get(p), declared) for lv in all_leaves)}
    structural = differing - numeric
    groups: dict[tuple, Group] = {}
    for veh, lv, i in zip(vehicles, all_leaves, index):
        key = structure_key(lv, structural)
        g = groups.get(key)
        if g is None:
            g = groups[key] = Group(template=veh, index=[], leaves={p: [] for p in sorted(numeric)})
        g.index.append(i)
        for p in numeric:
            g.leaves[p].append(lv[p])
    return list(groups.values())


def chunk_size(vehicle: Vehicle, n_intervals: int, elements: int = CHUNK_ELEMENTS) -> int:
    """Variants per array pass so that one flow array holds about ``elements`` values."""
    gears = 1 if vehicle.shift == "schedule" else int(np.size(vehicle.gear_ratios))  # (a schedule: one gear evaluated)
    per_variant = max(1, n_intervals * gears)
    return max(1, elements // per_variant)


def broadcast_intervals(iv: Intervals, n: int) -> Intervals:
    """The operating points as read-only ``(n, T)`` views (no copy)."""
    def b(x):
        return None if x is None else np.broadcast_to(x, (n, x.shape[-1]))

    return dataclasses.replace(iv, time_s=b(iv.time_s), dt_s=b(iv.dt_s), speed_mps=b(iv.speed_mps),
                               accel_mps2=b(iv.accel_mps2), grade_rad=b(iv.grade_rad), wind_mps=b(iv.wind_mps),
                               gear=iv.gear)


def evaluate_stacked(batch: Vehicle, n: int, iv: Intervals, narrow: bool = False) -> tuple[Flows, Audit]:
    """Run the chain for ``n`` variants stacked in ``batch`` (leaves ``(n, 1)``).

    The operating points are broadcast to ``(n, T)``, so that every flow has the variants' shape.
    ``narrow=True`` passes them as ``(1, T)`` instead, so that flows that do not depend on a stacked
    leaf are computed once; only for the stacked leaves :func:`qsim.sweeps.stack.narrow` allows.
    """
    if narrow:
        biv = dataclasses.replace(iv, **{k: getattr(iv, k)[None, :] for k in
                                         ("time_s", "dt_s", "speed_mps", "accel_mps2", "grade_rad", "wind_mps")})
    else:
        biv = broadcast_intervals(iv, n)
    flows = evaluate(batch, biv, None)
    return flows, audit(flows.power_w, biv.dt_s)


def evaluate_group(group: Group, cycle: Cycle, iv: Intervals | None = None, chunk: int | None = None,
                   compiled: bool = True) -> tuple[dict[str, np.ndarray], dict[int, str]]:
    """Totals of every variant of ``group`` over ``cycle`` (columns in ``group.index`` order) and
    the errors of variants whose evaluation failed (by position in ``group.index``).

    Battery-electric variants get their totals from the compiled pass of :mod:`qsim.kernels.bev`
    where the compiled solvers are on (:mod:`qsim.kernels.choice`; ``compiled=False`` never) and it
    applies (:func:`_compiled_passes`); every other group is evaluated by the array chain in chunks
    of ``chunk`` variants (default :func:`chunk_size`; :func:`_array_passes`). A variant that is
    invalid (a :class:`QsimError`) records its error and the others go on; any other exception is a
    bug and propagates.
    """
    iv = discretise(cycle) if iv is None else iv
    n = len(group.index)
    chunk = chunk or chunk_size(group.template, iv.n)
    fast = _compiled_totals(group, iv) if compiled and n > 1 else None
    if fast is not None:
        pieces, errors = _compiled_passes(group, cycle, iv, fast, chunk)
    else:
        pieces, errors = _array_passes(group, cycle, iv, chunk)
    out = {c: empty_column(c, n) for c in summary_columns()}
    for lo, piece in pieces:
        m = len(next(iter(piece.values())))
        for c, column in out.items():
            column[lo:lo + m] = piece[c]
    return out, errors


def _array_passes(group: Group, cycle: Cycle, iv: Intervals, chunk: int) -> tuple[list[Piece], dict[int, str]]:
    """The array chain over ``group`` in chunks; a chunk with an invalid variant is re-run one by
    one, so that one failing variant does not take the others with it."""
    n = len(group.index)
    if not registry.of(group.template).stacks(group.template):
        chunk = 1
    on_points = narrow(group.template, group.leaves)
    pieces: list[Piece] = []
    errors: dict[int, str] = {}
    for lo in range(0, n, chunk):
        hi = min(n, lo + chunk)
        if hi - lo == 1:
            _one_by_one(group, lo, hi, cycle, iv, pieces, errors)
            continue
        veh, m = group.vehicle(lo, hi)
        try:
            flows, au = evaluate_stacked(veh, m, iv, narrow=on_points)
        except QsimError:
            _one_by_one(group, lo, hi, cycle, iv, pieces, errors)
            continue
        pieces.append((lo, summaries(flows, au, veh, cycle, m)))
        del flows, au  # release this chunk's arrays before the next one is evaluated
    return pieces, errors


def _one_by_one(group: Group, lo: int, hi: int, cycle: Cycle, iv: Intervals, pieces: list[Piece],
                errors: dict[int, str]) -> None:
    """Variants ``lo:hi`` of ``group`` run alone, exactly as a single run: the invalid ones record
    their error."""
    for k in range(lo, hi):
        veh, _ = group.vehicle(k, k + 1)
        try:
            flows = evaluate(veh, iv, None)
        except QsimError as exc:
            errors[k] = exc.message
            continue
        pieces.append((k, summaries(flows, audit(flows.power_w, iv.dt_s), veh, cycle, 1)))


def _compiled_totals(group: Group, iv: Intervals):
    """The compiled totals pass of battery-electric variants (:mod:`qsim.kernels.bev`) when the
    compiled solvers are on and it applies to ``group``, else None."""
    fast = kernels.bev_totals() if registry.of(group.template).compiled_totals else None
    if fast is None or fast.arguments(group.vehicle(0, 2)[0], iv, 2) is None:
        return None
    return fast


def _compiled_passes(group: Group, cycle: Cycle, iv: Intervals, fast, chunk: int
                     ) -> tuple[list[Piece], dict[int, str]]:
    """The compiled totals of ``group`` in chunks of at least :data:`COMPILED_CHUNK`; the variants
    that miss the trace are evaluated again by the array chain (in chunks of ``chunk``), which gives
    their shortfall, its worst interval and the limiting component."""
    n = len(group.index)
    pieces: list[Piece] = []
    errors: dict[int, str] = {}
    step = max(chunk, COMPILED_CHUNK)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        if hi - lo == 1:
            _one_by_one(group, lo, hi, cycle, iv, pieces, errors)
            continue
        veh, m = group.vehicle(lo, hi)
        try:
            got = fast.totals(veh, iv, m)
        except QsimError:
            _one_by_one(group, lo, hi, cycle, iv, pieces, errors)
            continue
        rows = list(range(lo, hi))  # (not expected: the pass applied to the group's first variants)
        if got is not None:
            tot, missed, _ = got
            pieces.append((lo, compiled_summaries(tot, veh, cycle, m)))
            rows = (lo + np.flatnonzero(missed)).tolist()
        if rows:
            sub_pieces, sub_errors = _array_passes(group.take(rows), cycle, iv, chunk)
            for k, cols in sub_pieces:
                for j in range(len(next(iter(cols.values())))):
                    pieces.append((rows[k + j], {c: v[j:j + 1] for c, v in cols.items()}))
            errors.update({rows[k]: text for k, text in sub_errors.items()})
    return pieces, errors


