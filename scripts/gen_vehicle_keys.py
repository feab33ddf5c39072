"""Write docs/vehicle-keys.md from the vehicle file's JSON Schema (qsim.io.keys.markdown).

Run after changing qsim/io/schema*.py: ``python scripts/gen_vehicle_keys.py``.
tests/io/test_keys.py fails while the file is stale or a key has no description.
"""

from pathlib import Path

from qsim.io.keys import markdown

OUT = Path(__file__).resolve().parent.parent / "docs" / "vehicle-keys.md"

if __name__ == "__main__":
    OUT.write_text(markdown() + "\n", encoding="utf-8")
    print(f"wrote {OUT}")
