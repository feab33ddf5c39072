"""Every bundled vehicle on every bundled cycle, with and without ``--trace-miss follow``, in table
and JSON (issue 20): a finite result — the audit closed to 1e-9 of the throughput, the SOC inside
the battery's window, every number of the JSON finite, the table rendered — or a clear error (a
:class:`QsimError`, which the CLI prints as one ``Error:`` line). In-process, and each run rendered
both ways (what ``qsim run`` does with ``--format json`` and ``table``), to keep CI time down.
"""

from __future__ import annotations

import io
import json
import math

import pytest
from rich.console import Console

import qsim
from qsim.cli.common import to_json
from qsim.core.errors import QsimError
from qsim.io.resources import bundled_names
from qsim.reports.render import print_tables, summary_table

VEHICLES = bundled_names("vehicles")
CYCLES = bundled_names("cycles")


def _finite(node) -> bool:
    if isinstance(node, dict):
        return all(_finite(v) for v in node.values())
    if isinstance(node, list):
        return all(_finite(v) for v in node)
    return not isinstance(node, float) or math.isfinite(node)


@pytest.mark.parametrize("mode", ["flag", "follow"])
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_every_bundled_vehicle_on_every_bundled_cycle(vehicle, mode):
    veh = qsim.load_vehicle(vehicle)
    lo, hi = ((float(veh.battery.soc_min), float(veh.battery.soc_max)) if veh.battery is not None else (0.0, 1.0))
    for cycle in CYCLES:
        where = f"{vehicle} × {cycle} ({mode})"
        try:
            r = qsim.simulate(veh, cycle, trace_miss=mode)
        except QsimError as exc:  # a clear refusal: one Error line in the CLI
            assert exc.message and "\n" not in exc.message, where
            continue
        s = r.summary()
        doc = json.loads(to_json(s))  # --format json
        assert _finite(s) and _finite(doc), where
        assert None not in (doc["throughput_j"], doc["balance_residual_j"]), where
        assert abs(s["balance_residual_j"]) <= 1e-9 * s["throughput_j"] + 1e-6, where
        for key in ("soc_start", "soc_end"):
            if doc.get(key) is not None:
                assert lo - 1e-12 <= doc[key] <= hi + 1e-12, (where, key, doc[key])
        if veh.battery is not None:
            soc = r.flows.battery.soc
            assert lo - 1e-12 <= soc.min() and soc.max() <= hi + 1e-12, where
        if mode == "follow":
            assert s["distance_lost_m"] >= -1e-6 and s["time_lost_s"] >= 0, where
        out = io.StringIO()  # --format table
        print_tables(summary_table(s), Console(file=out, width=120))
        assert "balance residual" in out.getvalue(), where
