"""scripts/refactor_guard.py, the check that a refactor changed no number: it must flag a line that
moved by more than 1e-12 of the run's throughput (the README's figure) and pass one that moved less."""

from __future__ import annotations

import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "refactor_guard.py"
spec = importlib.util.spec_from_file_location("refactor_guard", SCRIPT)
guard = importlib.util.module_from_spec(spec)
spec.loader.exec_module(guard)


def _run(aero_j: float, stored_j: float = 5e6) -> dict:
    return {"lines_j": {"aero": aero_j, "battery_stored": stored_j}, "summary": {"distance_m": 11990.0},
            "soc_end": 0.88, "throughput_j": 1e7}


def test_the_guard_passes_round_off_and_flags_a_change():
    before = {"v|c": _run(1e6)}
    assert guard.compare(before, {"v|c": _run(1e6 + 0.5e-12 * 1e7)}) == []
    assert guard.compare(before, {"v|c": _run(1e6 + 2e-12 * 1e7)})  # 2e-12 of the throughput: flagged
    assert guard.compare(before, {}) == ["v|c: run missing"]


def test_battery_lines_get_ten_times_the_soc_solvers_tolerance():
    before = {"v|c": _run(1e6)}
    assert guard.compare(before, {"v|c": _run(1e6, 5e6 + 5 * guard.SOC_TOL * 1e7)}) == []
    assert guard.compare(before, {"v|c": _run(1e6, 5e6 + 20 * guard.SOC_TOL * 1e7)})
