"""Gear choice: the cycle's gear column, a speed-based shift schedule, or the lowest-cost gear.

``min_fuel`` (the default) evaluates every gear in one array pass and keeps, per interval, the
feasible gear with the lowest cost (fuel rate for an engine, electric power for a machine); where no
gear is feasible the one with the fewest violations — then the lowest cost — is kept, and the
interval is flagged. ``schedule`` picks gear ``1 + #{upshift speeds ≤ v̄}``. ``cycle`` uses the
cycle's ``gear`` column (0 = neutral: the clutch is open). The last two (and a one-gear box) fix the
gear before the run (:func:`prescribed`): the chain then evaluates that gear only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Intervals
from qsim.core.errors import CycleError, OptionError, VehicleError
from qsim.core.shapes import shape_of
from qsim.kernels.compile import BoolOrArray, FloatOrArray, FloatOrArrayT, arrays, formula, select

if TYPE_CHECKING:
    from qsim.stages.clutch import ClutchFlow

F64 = NDArray[np.float64]


class Gearing(Protocol):
    """What the gear choice reads of a vehicle (:class:`qsim.core.vehicle.Vehicle`; a protocol, as
    the vehicle module imports the stages)."""

    @property
    def shift(self) -> str: ...

    @property
    def gear_ratios(self) -> NDArray[Any]: ...

    @property
    def upshift_speeds_mps(self) -> NDArray[Any] | None: ...


def neutral(veh: Gearing, iv: Intervals) -> NDArray[np.bool_]:
    """Intervals in neutral (only a cycle's gear column can ask for it)."""
    if veh.shift == "cycle" or (iv.gear is not None and veh.gear_ratios.size > 1):
        if iv.gear is None:
            raise OptionError("gearbox.shift = 'cycle' needs a gear column in the cycle",
                              fix="add a gear column to the cycle or choose another shift strategy")
        in_neutral: NDArray[np.bool_] = iv.gear == 0
        return in_neutral
    return np.zeros(iv.speed_mps.shape, dtype=bool)


def prescribed(veh: Gearing, iv: Intervals) -> NDArray[np.intp] | None:
    """Index of the gear used per interval where it is known before the chain runs: the only gear,
    the cycle's gear column (neutral: first gear's ratio, clutch open) or the shift schedule; ``None``
    for ``min_fuel``, whose gear is chosen from the evaluated gears (:func:`choose`)."""
    n = veh.gear_ratios.size
    if iv.gear is not None and np.any(iv.gear > n):  # (a single ratio too: not a gear column to ignore)
        g = iv.gear
        k = int(np.flatnonzero(g > n)[0])
        has = f"the gearbox has {n} gears" if n > 1 else "the vehicle has a single ratio"
        raise CycleError(f"gear {int(g[k])} at t = {iv.time_s[k]:g} s, but {has}",
                         fix=f"use gears 0…{n} in the cycle's gear column" if n > 1 else
                         "drop the cycle's gear column (or give 0 and 1 only)")
    if n == 1:
        return np.zeros(shape_of(iv.speed_mps), dtype=np.intp)
    if iv.gear is not None:
        return (np.maximum(iv.gear, 1) - 1).astype(np.intp)
    if veh.shift == "schedule":
        if veh.upshift_speeds_mps is None:
            raise VehicleError("gearbox.shift = 'schedule' needs upshift speeds",
                               fix="give the gearbox's upshift speeds or choose another shift strategy")
        return np.searchsorted(veh.upshift_speeds_mps, iv.speed_mps, side="right").astype(np.intp)
    return None


#: Costs within this share of ``1 + |least cost|`` of the least are a tie, which the first (lowest)
#: gear wins: two solvers whose costs differ by round-off (~1e-16 relative) then choose alike, unless
#: two gears' costs lie within round-off of this boundary.
TIE = 1e-12


@formula
def fuel_cost(fuel_rate_gps: FloatOrArray, engine_speed_radps: FloatOrArray) -> FloatOrArray:
    """The cost ``min_fuel`` compares: the fuel rate, and of two gears of equal fuel (an idling or
    cut-off engine) the one of lower engine speed (1e-9 g/s per rad/s)."""
    return fuel_rate_gps + 1e-9 * engine_speed_radps


@formula
def penalised(cost: FloatOrArray, infeasible: BoolOrArray, span: FloatOrArray) -> FloatOrArray:
    """A gear's cost for the choice: infeasible gears behind every feasible one (``span``: 1 + the
    largest |cost|)."""
    return select(infeasible, cost + 10.0 * span, cost)


@formula
def tie(least: FloatOrArrayT) -> FloatOrArray:
    """The largest cost that ties with the least one (:data:`TIE`)."""
    return least + TIE * (1.0 + abs(least))


def choose(cost: F64, infeasible: NDArray[np.bool_], shape: tuple[int, ...]) -> NDArray[np.intp]:
    """Index of the gear (candidate, axis 0 of ``shape``) kept per interval where it is not
    :func:`prescribed`: the feasible gear of lowest ``cost`` (where none is feasible, the lowest cost
    of all); the first of gears whose costs tie (:data:`TIE`)."""
    c = np.broadcast_to(cost, shape)
    bad = np.broadcast_to(infeasible, shape)
    span = float(np.max(np.abs(c))) + 1.0
    pen = arrays(penalised(c, bad, span))
    ok = pen <= tie(pen.min(axis=0))
    # the first gear that ties (``np.argmax(ok, axis=0)``, 0 where none does), gear by gear from the
    # last: argmax along axis 0 copies the mask into columns first, which costs more than these few passes
    index: NDArray[np.intp] = np.where(ok[-1], ok.shape[0] - 1, 0)
    for g in range(ok.shape[0] - 2, -1, -1):
        index = np.where(ok[g], g, index)
    return index


def stall(cl: ClutchFlow, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """Only first gear may launch with a slipping clutch; below idle in a higher gear the engine stalls."""
    slipping = np.broadcast_to(cl.slipping, shape)
    higher = np.arange(shape[0]).reshape((-1,) + (1,) * (len(shape) - 1)) > 0
    return slipping & higher


def stalled(cl: ClutchFlow, gear_index: NDArray[np.intp]) -> NDArray[np.bool_]:
    """:func:`stall` of the gears kept: ``cl`` already reduced to them, ``gear_index`` their indices."""
    return cl.slipping & (gear_index > 0)
