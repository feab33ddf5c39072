"""The compile mechanism (:mod:`qsim.kernels.compile`): a stage's formula is written once, and the
compiled kernels follow an edit of it by themselves — numba's on-disk cache included."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import qsim

ROOT = Path(qsim.__file__).resolve().parent

# the aerodynamic line of compact_bev over UDDS from the BEV totals pass and from the array chain
PROBE = """
import json, os
os.environ["QSIM_KERNELS"] = "numba"
import qsim
from qsim.core.cycle import discretise
from qsim.kernels import bev
veh = qsim.load_vehicle("compact_bev")
tot, _, _ = bev.totals(veh, discretise(qsim.load_cycle("udds")), 1)
os.environ["QSIM_KERNELS"] = "numpy"
s = qsim.simulate(veh, "udds").summary()
print(json.dumps({"kernel": float(tot["aero_j"][0]), "array": s["losses_j"]["aero"], "file": qsim.__file__}))
"""


def _probe(package_parent: Path, cache: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(package_parent), "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, cwd=package_parent,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_an_edited_stage_formula_reaches_the_compiled_pass_without_any_other_edit(tmp_path):
    """Copy the package, compile the BEV totals pass (filling numba's cache), then change one road-load
    formula — the aerodynamic drag, ×1.5 — and nothing else: the compiled pass and the array chain both
    follow, and the cache does not serve the pass compiled from the old formula."""
    pytest.importorskip("numba")
    shutil.copytree(ROOT, tmp_path / "qsim", ignore=shutil.ignore_patterns("__pycache__"))
    for kind in ("vehicles", "cycles", "maps"):  # (the bundled data beside the package, as in the source tree)
        (tmp_path / kind).symlink_to(ROOT.parent / kind)
    cache = tmp_path / "numba_cache"
    before = _probe(tmp_path, cache)
    assert Path(before["file"]).resolve() == (tmp_path / "qsim" / "__init__.py").resolve()
    assert before["kernel"] == pytest.approx(before["array"], rel=1e-12)
    src = tmp_path / "qsim" / "stages" / "roadload.py"
    text = src.read_text(encoding="utf-8")
    old = "    return k_aero * v_air * abs(v_air)\n"
    assert text.count(old) == 1
    src.write_text(text.replace(old, "    return 1.5 * k_aero * v_air * abs(v_air)\n"), encoding="utf-8")
    after = _probe(tmp_path, cache)
    assert after["array"] == pytest.approx(1.5 * before["array"], rel=1e-12)
    assert after["kernel"] == pytest.approx(after["array"], rel=1e-12)


def test_the_array_path_does_not_import_numba():
    code = ("import os, sys; os.environ['QSIM_KERNELS'] = 'numpy'; import qsim; "
            "qsim.simulate(qsim.load_vehicle('compact_bev'), 'udds').summary(); "
            "qsim.simulate(qsim.load_vehicle('midsize_conventional'), 'udds').summary(); "
            "print(int('numba' in sys.modules))")
    env = {**os.environ, "PYTHONPATH": str(ROOT.parent)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0"


def test_select_and_the_helpers_on_arrays_and_compiled():
    numba = pytest.importorskip("numba")
    from qsim.kernels.compile import compiled, maximum, minimum, select, to_index

    compiled()

    @numba.njit
    def scalar(c, a, b):
        return select(c, a, b), maximum(a, b), minimum(a, b), to_index(abs(a) * 3.0)

    a = np.array([-1.5, 0.0, 2.0, np.nan, 3.0])
    b = np.array([1.0, -0.0, 2.5, 1.0, np.nan])
    c = a < b
    arrays = (select(c, a, b), maximum(a, b), minimum(a, b), to_index(np.abs(np.nan_to_num(a)) * 3.0))
    for k in range(a.size):
        got = scalar(bool(c[k]), a[k], b[k]) if not np.isnan(a[k]) else scalar(bool(c[k]), a[k], b[k])[:3]
        for x, y in zip(got, arrays):
            np.testing.assert_array_equal(x, y[k])
