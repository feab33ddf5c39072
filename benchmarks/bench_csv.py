"""Reading a large cycle CSV: pyarrow (files from qsim.io.csv_table.FAST_BYTES on) against the per-cell pass.

Run: ``python -m benchmarks.bench_csv [ROWS]`` (default 200 000 rows of time_s,speed_mps,grade).
Prints the median of 5 reads of each path and their ratio. The per-cell pass is what every file went
through before (a Python ``float()`` per cell); it still reads files below the threshold and gives
the line/column message of a bad file.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from qsim.core.cycle import read_cycle_csv
from qsim.io import csv_table


def write_cycle(path: Path, rows: int) -> None:
    t = np.arange(rows, dtype=float) * 0.1
    v = 15.0 + 10.0 * np.sin(t / 30.0)
    g = 0.02 * np.sin(t / 200.0)
    np.savetxt(path, np.column_stack([t, v, g]), fmt=["%.1f", "%.6f", "%.6f"], delimiter=",",
               header="time_s,speed_mps,grade", comments="")


def median_s(path: Path, n: int = 5) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        read_cycle_csv(path)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(rows: int = 200_000) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "big.csv"
        write_cycle(path, rows)
        read_cycle_csv(path)  # imports pyarrow once, as the first large file of a process does
        fast = median_s(path)
        saved = csv_table.FAST_BYTES
        csv_table.FAST_BYTES = 1 << 62  # every file through the per-cell pass
        try:
            slow = median_s(path)
        finally:
            csv_table.FAST_BYTES = saved
        size_mb = path.stat().st_size / 1e6
    print(f"{rows} rows ({size_mb:.1f} MB): pyarrow {fast * 1e3:.1f} ms, per-cell {slow * 1e3:.1f} ms, "
          f"{slow / fast:.1f}x")
    return {"fast_s": fast, "slow_s": slow}


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
