"""``simulate(vehicle, cycle, **options) -> Result``: discretise, run the chain, audit, build the result."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from qsim.core.audit import audit
from qsim.core.chain import evaluate
from qsim.core.cycle import Cycle, discretise, load_cycle
from qsim.core.errors import CycleError, OptionError
from qsim.core.result import Result
from qsim.core.vehicle import Vehicle
from qsim.io.vehicle import load_vehicle
from qsim.powertrains import registry

TRACE_MISS_MODES = ("flag", "follow")


def simulate(vehicle: Vehicle | str | Path, cycle: Cycle | str | Path, *, soc_init: float | None = None,
             trace_miss: str = "flag", strategy: str | None = None, vs_optimum: bool = False) -> Result:
    """Evaluate ``vehicle`` over ``cycle``.

    ``soc_init`` overrides the vehicle's initial SOC. ``trace_miss="flag"`` evaluates the prescribed
    trace and reports where it is infeasible; ``"follow"`` evaluates the trace the vehicle can
    actually achieve (see :mod:`qsim.core.follow`). Series hybrids: ``strategy`` overrides the vehicle's
    ``[control] strategy``; ``vs_optimum`` adds the gap to the dynamic-programming optimum on the same
    vehicle, cycle and initial SOC (see :mod:`qsim.powertrains.series_hev`).
    """
    veh = load_vehicle(vehicle)
    pt = registry.of(veh)
    if strategy is not None:
        if pt.with_strategy is None:
            raise OptionError(f"--strategy applies to a series hybrid; {veh.name} is a '{veh.powertrain}'",
                              fix="leave --strategy out")
        veh = pt.with_strategy(veh, strategy)
    if vs_optimum and pt.vs_optimum is None:
        raise OptionError(f"--vs-optimum applies to a series hybrid; {veh.name} is a '{veh.powertrain}'",
                          fix="leave --vs-optimum out")
    cyc = load_cycle(cycle)
    if trace_miss not in TRACE_MISS_MODES:
        raise OptionError(f"unknown trace-miss mode {trace_miss!r}", fix=f"use one of {', '.join(TRACE_MISS_MODES)}")
    if soc_init is not None:
        if veh.battery is None:
            raise OptionError("--soc-init given for a vehicle without a battery", fix="leave it out")
        if not 0.0 <= soc_init <= 1.0:
            raise OptionError(f"soc_init must be in [0, 1] (got {soc_init})", fix="give SOC as a fraction")
        lo, hi = np.min(veh.battery.soc_min), np.max(veh.battery.soc_max)
        if not lo <= soc_init <= hi:  # (a pack outside its window would start beyond a limit it must respect)
            raise OptionError(f"soc_init {soc_init:g} lies outside the battery's SOC window [{lo:g}, {hi:g}]",
                              fix="give an SOC between battery.soc_min and battery.soc_max")
    iv = discretise(cyc)
    try:
        flows = evaluate(veh, iv, soc_init)
    except CycleError as exc:  # (the cycle's columns read against the vehicle, e.g. a gear it lacks)
        raise exc.with_file(cyc.source or cyc.name) from None
    follow_info = None
    evaluated = cyc
    if trace_miss == "follow" and flows.limits.missed.any():
        from qsim.core.follow import follow

        evaluated, flows, follow_info = follow(veh, cyc, flows, soc_init)
    elif trace_miss == "follow":
        follow_info = {"distance_lost_m": 0.0, "time_lost_s": 0.0}
    if vs_optimum and pt.vs_optimum is not None:
        flows = pt.vs_optimum(veh, iv if evaluated is cyc else discretise(evaluated), flows)
    return Result(vehicle=veh, cycle=evaluated, prescribed=cyc, flows=flows, audit=audit(flows.power_w, iv.dt_s),
                  options={"soc_init": soc_init, "trace_miss": trace_miss, "strategy": strategy,
                           "vs_optimum": vs_optimum}, follow=follow_info)
