"""A sweep's design: blocks made where they run, without the variant table.

Grids and zips are cut into blocks directly, Sobol and Halton sequences are fast-forwarded to a
block's first point, a Latin hypercube is made once and its rows travel per block; in every case
the blocks put together are the whole table, and a 10⁸-variant plan is split in well under a
second without the table (which would be 3.2 GB of codes).
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from qsim.sweeps.design import Design
from qsim.sweeps.spec import SweepError, SweepSpec, make_design, parse_set, variant_table
from qsim.sweeps.sweep import default_part_size, run_sweep

BEV = "compact_bev"


def _spec(*sets: str, mode="grid", **kw) -> SweepSpec:
    return SweepSpec(vehicle=BEV, cycles=("udds",), params=tuple(parse_set(s) for s in sets), mode=mode, **kw)


def _joined(design: Design, size: int) -> tuple[list[list], np.ndarray]:
    """The blocks of ``design`` put together (values by block for distribution keys)."""
    parts = [design.block(lo, hi, design.task_rows(lo, hi)) for lo, hi in design.blocks(size)]
    values = [[v for vals, _ in parts for v in vals[k]] if design.dists[k] else parts[0][0][k]
              for k in range(len(design.keys))]
    offsets = np.cumsum([0] + [len(c) for _, c in parts[:-1]])
    codes = np.concatenate([np.where([d is not None for d in design.dists], c + off, c)
                            for (_, c), off in zip(parts, offsets)])
    return values, codes


def test_a_1e8_variant_grid_is_planned_and_split_in_under_a_second_without_its_table():
    sets = ("chassis.mass_kg=1200:1695:5", "motor.peak_power_w=50000:149000:1000",
            "road_load.drag_coefficient=0.2:0.299:0.001", "battery.cells_parallel=1:100:1")
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        spec = _spec(*sets)
        design = make_design(spec)
        blocks = design.blocks(default_part_size(design.n, 2))
        _, last = design.block(*blocks[-1])
        elapsed = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert design.n == 10**8 and len(blocks) == -(-10**8 // 4096) and blocks[-1] == (99_999_744, 10**8)
    assert elapsed < 1.0, f"{elapsed:.2f} s"
    assert peak < 50e6, f"{peak / 1e6:.0f} MB"  # (the table: 10⁸ × 4 × 8 bytes = 3.2 GB)
    # variant i's codes are its mixed-radix digits, the first key slowest: the last is (99, 99, 99, 99)
    assert last[-1].tolist() == [99, 99, 99, 99] and last[0].tolist() == [99, 99, 97, 44]  # 99 999 744
    i = 12_345_678
    assert design.rows([i])[0].tolist() == [12, 34, 56, 78]


def test_blocks_of_a_grid_and_a_zip_make_the_whole_table():
    for spec in (_spec("a.b=1,2,3", "c.d=10,20", "e.f=5:9:1"),
                 _spec("a.b=1,1,2,3,1", "c.d=10,20,20,30,10", mode="zip")):
        design = make_design(spec)
        values, codes = _joined(design, 4)
        want_values, want = variant_table(spec)
        assert values == want_values and codes.tolist() == want.tolist()
    assert make_design(_spec("a.b=1,2,3", "c.d=10,20")).rows([0, 3, 5]).tolist() == [[0, 0], [1, 1], [2, 1]]


@pytest.mark.parametrize("sampler", ["lhs", "sobol", "halton"])
def test_blocks_of_a_sample_make_the_whole_sample(sampler):
    spec = _spec("a.b=uniform(0,10)", "c.d=normal(5,1)", "e.f=1,2,3", mode="sample", samples=50, sampler=sampler,
                 seed=3)
    design = make_design(spec)
    values, codes = _joined(design, 7)  # blocks of 7: 7 + … + 1
    whole_values, whole = design.block(0, 50, design.task_rows(0, 50))
    assert values[0] == whole_values[0] and values[1] == whole_values[1] and codes.tolist() == whole.tolist()
    assert design.shipped().columns is None  # a Latin hypercube's rows go per block, not with the plan
    assert make_design(spec).block(10, 20, design.task_rows(10, 20))[0][0] == design.block(10, 20)[0][0]  # seeded
    x = np.asarray(values[0])
    assert ((x >= 0) & (x < 10)).all() and 4 < np.mean(values[1]) < 6
    if sampler == "lhs":  # the variant table of the sample is the same design
        vt_values, vt_codes = variant_table(spec)
        assert vt_values[0] == values[0] and vt_codes.tolist() == codes.tolist()


def test_sobol_and_latin_hypercube_points_fill_every_stratum():
    """A Latin hypercube of N points has one point in each of the N strata of every key (McKay
    1979); so do the first 2^m points of a scrambled Sobol' sequence (a (0, m, 1)-net in each
    dimension), here 256 points in blocks of 100 — the balance that a block boundary must not break."""
    for sampler in ("lhs", "sobol"):
        spec = _spec("a.b=uniform(0,1)", "c.d=uniform(0,1)", "e.f=uniform(0,1)", mode="sample", samples=256,
                     sampler=sampler)
        values, _ = _joined(make_design(spec), 100)
        for v in values:
            assert sorted(np.floor(np.asarray(v) * 256).astype(int).tolist()) == list(range(256)), sampler


def test_a_sobol_sweep_runs_and_its_values_are_the_sequence(tmp_path):
    from scipy.special import ndtri
    from scipy.stats import qmc

    from qsim.sweeps.dataset import read_results

    spec = _spec("road_load.drag_coefficient=normal(0.28,0.01)", "chassis.mass_kg=1300,1500", mode="sample",
                 samples=8, sampler="sobol", seed=2)
    rep = run_sweep(spec, tmp_path / "s", workers=2, part_size=3)
    assert rep.n_run == 8 and rep.n_failed == 0
    t = read_results(tmp_path / "s")[0].to_pandas()
    u = qmc.Sobol(2, scramble=True, rng=2).random(8)
    np.testing.assert_allclose(t["road_load.drag_coefficient"], 0.28 + 0.01 * ndtri(u[:, 0]), rtol=1e-15)
    assert t["chassis.mass_kg"].tolist() == [1300 if x < 0.5 else 1500 for x in u[:, 1]]


def test_sampler_needs_a_sample_and_a_known_name():
    with pytest.raises(SweepError, match="needs --sample"):
        _spec("a.b=1,2", sampler="sobol")
    with pytest.raises(SweepError, match="unknown sampling design 'sobel'.*did you mean 'sobol'"):
        _spec("a.b=1,2", mode="sample", samples=4, sampler="sobel")
