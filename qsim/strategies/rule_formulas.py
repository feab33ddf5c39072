"""The rule strategies' per-interval decisions, written once for the event loop and the compiled pass.

Formulas of :mod:`qsim.kernels.compile`: :mod:`qsim.strategies.rules` calls them with the arrays of
a look-ahead chunk, the compiled SOC solver (:func:`qsim.kernels.rint.soc_path`) with one interval's
scalars. The flag (SOC hysteresis) is a Python ``bool`` in both.
"""

from __future__ import annotations

from typing import Any

from qsim.kernels.compile import formula, maximum, minimum, select


@formula
def genset_bounds_w(bus_w: Any, charge_max_w: Any, discharge_max_w: Any, genset_min_w: Any,
                    genset_max_w: Any) -> tuple[Any, Any]:
    """Genset output bounds while running that keep the battery within its power limits:
    ``max(P_min, P_bus − P_dis) ≤ P_gen ≤ min(P_max, max(P_bus + P_chg, 0))`` (the charge bound wins)."""
    hi = minimum(maximum(bus_w + charge_max_w, 0.0), genset_max_w)
    return minimum(maximum(genset_min_w, bus_w - discharge_max_w), hi), hi


@formula
def thermostat(bus_w: Any, flag: bool, set_w: Any, lo_w: Any, hi_w: Any, discharge_max_w: Any) -> tuple[Any, Any]:
    """(genset output if running, engine wanted on): the set power within the bounds, wanted while
    the flag is up or where the battery alone cannot serve the bus."""
    return minimum(maximum(set_w, lo_w), hi_w), (bus_w > discharge_max_w) | flag


@formula
def power_follower(bus_w: Any, flag: bool, charge_w: Any, on_w: Any, lo_w: Any, hi_w: Any,
                   discharge_max_w: Any) -> tuple[Any, Any]:
    """(genset output if running, engine wanted on): the bus demand plus the charge power while the
    flag is up, within the bounds; wanted while that request reaches ``on_w``, the flag is up or the
    battery alone cannot serve the bus."""
    request = bus_w + select(flag, charge_w, 0.0)
    return minimum(maximum(request, lo_w), hi_w), (request >= on_w) | flag | (bus_w > discharge_max_w)


@formula
def flag_flips(soc: Any, flag: bool, soc_low: Any, soc_high: Any) -> Any:
    """Whether the charge flag flips after an interval ending at ``soc``: lowered above ``soc_high``,
    raised below ``soc_low``."""
    return select(flag, soc > soc_high, soc < soc_low)
