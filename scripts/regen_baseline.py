"""Regenerate tests/baseline/bundled.json: the energy totals of every bundled vehicle on the
standard cycles, which tests/studies/test_baseline.py checks with `qsim check`.

Run it (and commit the diff) only after an intended change to the physics or the bundled data:

    python scripts/regen_baseline.py            # from the repository root
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qsim.io.resources import bundled_names
from qsim.studies import baseline

CYCLES = ["udds", "hwfet", "us06", "wltc_class3b"]
OUTPUT = ROOT / "tests" / "baseline" / "bundled.json"


def main() -> int:
    vehicles = bundled_names("vehicles")
    doc = baseline.record(vehicles, CYCLES, OUTPUT)
    doc["generated_by"] = "python scripts/regen_baseline.py"
    baseline.write(doc, OUTPUT)
    print(f"wrote {OUTPUT.relative_to(ROOT)}: {len(vehicles)} vehicles × {len(CYCLES)} cycles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
