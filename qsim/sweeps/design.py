"""A sweep's variants by block, without the variant table.

A :class:`Design` says which variants a sweep has and gives any block ``lo:hi`` of them as value
indices (``codes``, one column per key) and, for a key drawn from a distribution, the block's own
values. A worker makes its block from the design itself wherever the design allows:

* ``grid`` — variant ``i``'s codes are the mixed-radix digits of ``i`` (the first key slowest);
* ``zip`` — the value positions given, sliced;
* ``sobol`` / ``halton`` — scrambled, seeded low-discrepancy sequences (``scipy.stats.qmc``),
  fast-forwarded to ``lo``: a block is the points ``lo…hi-1`` of the one sequence;
* ``lhs`` — a Latin hypercube is a joint design (each stratum used once over all ``N`` variants):
  it is made once, on the client, and each block's rows travel with the block (:meth:`task_rows`).

A sweep's blocks are therefore a list of ``(lo, hi)`` pairs and its size is only limited by what
the output storage holds; nothing of size ``N`` exists except a zip's given lists and a Latin
hypercube's rows.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Design:
    """The variants of a sweep (see the module docstring)."""

    kind: str  # "grid" | "zip" | "lhs" | "sobol" | "halton"
    n: int
    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]  # distinct values per key; () for a distribution key
    dists: tuple[tuple[str, tuple[float, ...]] | None, ...]  # per key: (kind, args) of a distribution
    seed: int = 0
    columns: np.ndarray | None = None  # zip: (N, K) value positions; lhs: (N, K) probabilities (client only)

    # ---------------------------------------------------------------- sizes and blocks
    def __len__(self) -> int:
        return self.n

    @property
    def sizes(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.values)

    @property
    def per_variant(self) -> bool:
        """Whether some key takes its own value in every variant (a distribution)."""
        return any(d is not None for d in self.dists)

    def blocks(self, size: int) -> list[tuple[int, int]]:
        return [(lo, min(self.n, lo + size)) for lo in range(0, self.n, size)]

    def task_rows(self, lo: int, hi: int) -> np.ndarray | None:
        """What a block's task carries besides ``(lo, hi)``: a Latin hypercube's rows; else nothing."""
        if self.kind == "lhs":
            assert self.columns is not None
            return self.columns[lo:hi]
        return None

    def shipped(self) -> Design:
        """The design as sent to the workers: without a Latin hypercube's rows (they go per block)."""
        return replace(self, columns=None) if self.kind == "lhs" else self

    def block(self, lo: int, hi: int, rows: np.ndarray | None = None) -> tuple[list[list[Any]], np.ndarray]:
        """The values per key and the codes ``(hi - lo, K)`` of the variants ``lo:hi``; a key drawn
        from a distribution has the block's own values (its codes are ``0…m-1``)."""
        m = hi - lo
        k = len(self.keys)
        if k == 0:
            return [], np.zeros((m, 0), dtype=np.int64)
        if self.kind == "grid":
            idx = np.arange(lo, hi, dtype=np.int64)
            codes = np.stack(np.unravel_index(idx, self.sizes), axis=1) if m else np.zeros((0, k), dtype=np.int64)
            return [list(v) for v in self.values], codes.astype(np.int64)
        if self.kind == "zip":
            assert self.columns is not None
            return [list(v) for v in self.values], np.asarray(self.columns[lo:hi], dtype=np.int64)
        if self.kind == "lhs":
            u = rows if rows is not None else self.task_rows(lo, hi)
        else:
            u = self._qmc(lo, m)
        return self._from_probabilities(np.asarray(u, dtype=float).reshape(m, k))

    def rows(self, index: Any) -> np.ndarray:
        """The codes of the variants ``index`` (for a plan's reference and verification variants;
        not for a design with distribution keys, whose codes are block positions)."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        if self.kind == "grid":
            return np.stack(np.unravel_index(index, self.sizes), axis=1).astype(np.int64)
        if self.kind == "zip":
            assert self.columns is not None
            return np.asarray(self.columns[index], dtype=np.int64)
        out = [self.block(int(i), int(i) + 1, self.columns[[i]] if self.kind == "lhs" else None)[1][0]
               for i in index.tolist()]
        return np.array(out, dtype=np.int64).reshape(len(index), len(self.keys))

    # ---------------------------------------------------------------- probabilities → values
    def _qmc(self, lo: int, m: int) -> np.ndarray:
        from scipy.stats import qmc

        d = len(self.keys)
        eng = (qmc.Sobol(d, scramble=True, rng=self.seed) if self.kind == "sobol"
               else qmc.Halton(d, scramble=True, rng=self.seed))
        with warnings.catch_warnings():  # (Sobol's balance note on n not a power of 2: a block is part of one sequence)
            warnings.simplefilter("ignore")
            if lo:
                eng.fast_forward(lo)
            return eng.random(m)

    def _from_probabilities(self, u: np.ndarray) -> tuple[list[list[Any]], np.ndarray]:
        m = len(u)
        values: list[list[Any]] = []
        cols = []
        for j, (vals, dist) in enumerate(zip(self.values, self.dists)):
            if dist is None:  # the distinct values, each as likely
                values.append(list(vals))
                cols.append(np.minimum((u[:, j] * len(vals)).astype(np.int64), len(vals) - 1))
                continue
            name, (a, b) = dist
            if name == "normal":
                from scipy.special import ndtri

                x = a + b * ndtri(u[:, j])
            else:
                x = a + (b - a) * u[:, j]
            values.append([float(v) for v in x])
            cols.append(np.arange(m, dtype=np.int64))
        return values, np.stack(cols, axis=1).astype(np.int64) if cols else np.zeros((m, 0), dtype=np.int64)


def grid_size(sizes: tuple[int, ...]) -> int:
    return math.prod(sizes)
