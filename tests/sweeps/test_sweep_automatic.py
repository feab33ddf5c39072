"""A sweep over an automatic gearbox's converter and shift-map parameters runs stacked: one array
pass for every variant, each variant's totals those of its own run (``qsim.simulate`` on
``load_vehicle(name, overrides)``; tolerance 1e-12 relative, the same operations per element)."""

from __future__ import annotations

import numpy as np
import pytest

import qsim
from qsim.core.cycle import load_cycle
from qsim.sweeps.groups import evaluate_group
from qsim.sweeps.plan import make_plan

RTOL = 1e-12


@pytest.mark.parametrize("solver", ["numpy", "numba"])
def test_converter_and_shift_map_parameters_stack(solver):
    if solver == "numba":
        pytest.importorskip("numba")
    from qsim.kernels import choice as kernels

    udds = load_cycle("udds")
    base = qsim.load_vehicle("camry_2018_at8")
    keys = ("torque_converter.k_factor_scale", "gearbox.shift_map.speed_scale",
            "torque_converter.lockup_min_speed_mps", "gearbox.pump_loss_w")
    values = [[0.9, 1.1], [0.9, 1.0, 1.15], [6.0, 11.0], [30.0, 80.0]]
    codes = np.array([(i, j, k, m) for i in range(2) for j in range(3) for k in range(2) for m in range(2)])
    with kernels.using(solver):
        plan = make_plan(base, keys, values, codes)
        groups, errors = plan.build(codes)
        assert len(groups) == 1 and not errors  # one stacked pass for all 24 variants
        cols, errs = evaluate_group(groups[0], udds)
    assert not errs
    fuel = []
    for pos, r in enumerate(groups[0].index):
        s = qsim.simulate(qsim.load_vehicle(base, plan.overrides(codes[r])), udds).summary()
        assert cols["fuel_g"][pos] == pytest.approx(s["fuel_g"], rel=RTOL), plan.overrides(codes[r])
        for line in ("torque_converter", "transmission_pump", "engine"):
            assert cols[f"loss_{line}_j"][pos] == pytest.approx(s["losses_j"][line], rel=RTOL, abs=1e-6)
        fuel.append(s["fuel_g"])
    assert len(set(fuel)) == len(fuel)  # every parameter moves the fuel: the variants really differ
