"""A resumed sweep gives exactly the rows of an uninterrupted one (issue 20): the battery solver is
chosen once, for all the sweep's variants, and kept in the manifest. Before, a resume whose
remaining part was small enough fell below ``auto`` mode's threshold and switched solver, and its
rows differed from the uninterrupted run's in the last bits (up to 7e-13)."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest

from qsim.kernels import choice as kernels
from qsim.sweeps.spec import SweepSpec, parse_set
from qsim.sweeps.sweep import run_sweep


class Stop(Exception):
    pass


def test_a_resume_keeps_the_solver_the_sweep_chose_and_its_rows(tmp_path, monkeypatch):
    pytest.importorskip("numba")
    monkeypatch.delenv("QSIM_KERNELS", raising=False)
    spec = SweepSpec("compact_bev", ("nycc",), (parse_set("chassis.mass_kg=1000:1500:100"),))  # 6 variants
    n_intervals = 598  # nycc: 599 samples
    # auto mode: the whole sweep (6 variants) takes the compiled solver, the 2 variants a resume
    # has left would not
    monkeypatch.setattr(kernels, "AUTO_MIN_INTERVALS", 5 * n_intervals)
    calls = []

    def stop_after_four(done, total):
        calls.append(done)
        if done >= 4:
            raise Stop

    with pytest.raises(Stop):
        run_sweep(spec, tmp_path / "a", workers=1, part_size=1, progress=stop_after_four)
    manifest = json.loads((tmp_path / "a" / "_sweep.json").read_text())
    assert manifest["battery_solver"] == "numba"
    assert kernels.for_sweep(2 * n_intervals) == "numpy"  # (what the resume would have chosen alone)
    rep = run_sweep(spec, tmp_path / "a", workers=1, resume=True)
    assert rep.n_run == 2 and rep.battery_solver == "numba"
    whole = run_sweep(spec, tmp_path / "b", workers=1, part_size=1)
    assert whole.battery_solver == "numba"
    a = pq.read_table(tmp_path / "a").sort_by("variant").to_pylist()
    b = pq.read_table(tmp_path / "b").sort_by("variant").to_pylist()
    assert a == b  # exactly, every column
