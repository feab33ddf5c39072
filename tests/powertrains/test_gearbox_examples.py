"""The gearbox examples (examples/gearboxes/: 6- and 10-speed automatics, a CVT; the bundled
camry_2018_at8 is the 8-speed one) load, follow UDDS and HWFET, and close their audit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import qsim
from qsim.core.audit import SINKS, SOURCES

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples" / "gearboxes").glob("*.toml"))


def test_there_are_the_three_examples():
    assert [p.stem for p in EXAMPLES] == ["sedan_10speed_automatic", "sedan_6speed_automatic", "sedan_cvt"]


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_an_example_follows_udds_and_hwfet_and_closes_its_audit(path):
    veh = qsim.load_vehicle(path)
    for cyc in ("udds", "hwfet"):
        r = qsim.simulate(veh, cyc)
        s = r.summary()
        assert s["trace_miss_s"] == 0, (path.stem, cyc)
        p = r.flows.power_w
        assert "torque_converter" in p and "transmission_pump" in p
        per_interval = sum(p[k] for k in p if k in SOURCES) - sum(p[k] for k in p if k in SINKS)
        assert np.all(np.abs(per_interval) <= 1e-9 * sum(np.abs(p[k]) for k in p) + 1e-9)
        assert 3.0 < s["fuel_l_per_100km"] < 12.0
