"""qsim.kernels.choice: which battery solver runs where, and that a sweep's results do not depend on it.

The two solvers themselves are compared interval by interval in tests/battery/test_battery_rint.py and
tests/test_properties.py; here the choice is checked end to end.
"""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import cli
from qsim.core.errors import OptionError
from qsim.kernels import choice as kernels
from qsim.sweeps.dataset import read_results
from qsim.sweeps.spec import SweepSpec, parse_set
from qsim.sweeps.sweep import run_sweep


def _spec(*sets, cycles=("udds",), vehicle="compact_bev"):
    return SweepSpec(vehicle, cycles, tuple(parse_set(s) for s in sets))


def test_auto_uses_the_array_solver_for_single_runs_and_small_sweeps(monkeypatch):
    monkeypatch.delenv("QSIM_KERNELS", raising=False)
    assert kernels.mode() == "auto" and kernels.rint_solver() is None
    assert kernels.for_sweep(kernels.AUTO_MIN_INTERVALS - 1) == "numpy"
    with kernels.using("numba"):  # inside a large sweep
        assert (kernels.rint_solver() is not None) == kernels.available()
    assert kernels.rint_solver() is None  # restored after it


def test_an_explicit_choice_wins(monkeypatch):
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    assert kernels.for_sweep(10**9) == "numpy"
    with kernels.using("numba"):
        assert kernels.rint_solver() is None
    pytest.importorskip("numba")
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    assert kernels.for_sweep(1) == "numba" and kernels.rint_solver() is not None


def test_large_sweeps_take_the_compiled_solver_when_numba_is_installed(monkeypatch):
    monkeypatch.delenv("QSIM_KERNELS", raising=False)
    assert kernels.for_sweep(kernels.AUTO_MIN_INTERVALS) == ("numba" if kernels.available() else "numpy")


def test_numba_required_but_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    monkeypatch.setattr(kernels, "_compiled", lambda name="rint": (None, "No module named 'numba'"))
    with pytest.raises(OptionError, match=r"qsim-vehicle\[fast\]"):
        kernels.rint_solver()
    with pytest.raises(OptionError, match=r"qsim-vehicle\[fast\]"):  # (the compiled gear choice: the same switch)
        kernels.gear_chooser()


def test_a_bad_choice_is_one_error_line():
    res = CliRunner().invoke(cli, ["run", "compact_bev", "udds"], env={"QSIM_KERNELS": "gpu"})
    assert res.exit_code == 1
    assert res.output.strip() == ("Error: QSIM_KERNELS='gpu' is not a solver choice "
                                  "(set it to one of auto, numpy, numba)")


def test_a_sweep_gives_the_same_rows_with_either_solver(tmp_path, monkeypatch):
    pytest.importorskip("numba")
    spec = _spec("chassis.mass_kg=1300:1700:200", "battery.cells_parallel=1,2", cycles=("udds", "us06"))
    rows = {}
    for m in ("numpy", "numba"):
        monkeypatch.setenv("QSIM_KERNELS", m)
        rep = run_sweep(spec, tmp_path / m, workers=1)
        assert rep.battery_solver == m
        rows[m] = read_results(tmp_path / m)[0].to_pandas()  # (by variant, then cycle)
    a, b = rows["numpy"], rows["numba"]
    for col in ("battery_j", "battery_terminal_j", "loss_battery_internal_j", "soc_end", "electric_wh_per_km"):
        np.testing.assert_allclose(b[col], a[col], rtol=1e-9, err_msg=col)
    # and a single run agrees with the sweep's row for the same variant
    veh = qsim.load_vehicle("compact_bev", {"chassis.mass_kg": 1300.0, "battery.cells_parallel": 2})
    one = qsim.simulate(veh, "udds").summary()
    row = b[(b["chassis.mass_kg"] == 1300.0) & (b["battery.cells_parallel"] == 2) & (b["cycle"] == "udds")]
    assert float(row["battery_j"].iloc[0]) == pytest.approx(one["battery_j"], rel=1e-9)


def test_auto_hands_the_compiled_solver_to_pool_workers(tmp_path, monkeypatch):
    # a sweep above the threshold (lowered here) takes the compiled solver in auto mode, and its
    # process-pool workers use it too (they follow the sweep context, not their environment): their
    # rows are bit for bit those of an in-process sweep forced to the compiled solver (same blocks),
    # and not those of the array solver (which agree only to ~1e-12)
    pytest.importorskip("numba")
    spec = _spec("chassis.mass_kg=1300:1700:100", "motor.peak_power_w=60000,90000")
    cols = ("battery_j", "loss_battery_internal_j", "soc_end")

    def rows(name, **kw):
        rep = run_sweep(spec, tmp_path / name, part_size=4, **kw)
        t = read_results(tmp_path / name)[0].to_pandas()
        return rep, np.array([t[c].to_numpy() for c in cols])

    monkeypatch.setenv("QSIM_KERNELS", "numba")
    _, compiled = rows("compiled", workers=1)
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    _, array = rows("array", workers=1)
    monkeypatch.delenv("QSIM_KERNELS")
    monkeypatch.setattr(kernels, "AUTO_MIN_INTERVALS", 1)
    rep, pool = rows("pool", workers=2)
    assert rep.battery_solver == "numba" and rep.executor.startswith("process pool")
    assert np.array_equal(pool, compiled)
    assert not np.array_equal(pool, array)
    np.testing.assert_allclose(pool, array, rtol=1e-9)
