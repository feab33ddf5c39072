"""Per-variant totals of a stacked run: the columns of a sweep's result rows.

The columns are :func:`qsim.core.summary.columns`' (the builder of a single run's summary too),
computed for every variant row of an array pass (:func:`summaries`) or taken from the compiled
totals of battery-electric variants (:func:`compiled_summaries`).
"""

from __future__ import annotations

import numpy as np

from qsim.core.audit import balance
from qsim.core.cycle import Cycle
from qsim.core.summary import TOTALS, assemble, col, empty_column, trace_met
from qsim.core.summary import column_names as summary_columns
from qsim.core.summary import columns as summaries
from qsim.core.vehicle import Vehicle

__all__ = ["TOTALS", "compiled_summaries", "empty_column", "summaries", "summary_columns"]


def compiled_summaries(tot: dict[str, np.ndarray], batch: Vehicle, cycle: Cycle, n: int) -> dict[str, np.ndarray]:
    """The columns of :func:`summaries` from the compiled totals of battery-electric variants that
    meet the trace (:func:`qsim.kernels.bev.totals`)."""
    from qsim.kernels.bev import LINES

    energy = {k: tot[f"{k}_j"] for k in LINES[:13]}  # the audit lines of qsim.powertrains.bev.evaluate, in its order
    au = balance(energy, tot["stored_magnitude_j"])
    part = {"fuel_g": None, "extra": {},
            "battery_j": tot["chemical_j"], "battery_terminal_j": tot["terminal_j"],
            "soc_start": col(batch.soc_init, n), "soc_end": tot["soc_end"], "regen_j": tot["regen_j"],
            "traction_j": tot["traction_j"], "trace_miss": trace_met(n)}
    return assemble(part, au, batch, cycle, n)
