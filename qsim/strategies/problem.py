"""What every supervisory strategy of a series hybrid shares: the problem, the decision, the battery.

A strategy decides, per interval, whether the engine runs and how much electric power ``P_gen`` the
genset puts on the bus. The wheel side does not depend on that decision, so the series chain
(:mod:`qsim.powertrains.series_hev`) computes the bus demand ``P_bus`` (traction motor electric power + electric
accessories) once for the whole cycle and hands it to the strategy as a :class:`Problem`; the
battery takes the balance ``P_bat = P_bus - P_gen``. Each strategy returns a :class:`Decision`;
:mod:`qsim.strategies.registry` names them and runs one. This module imports no strategy.

**The battery, seen from a strategy.** Strategies reach the pack only through two functions of this
module, so that another battery model plugs in here:

* :func:`soc_path` — the SOC at the end of every interval for a terminal-power trajectory, exactly as
  the chain's battery will compute it (``rint``: :func:`qsim.battery.rint.rint_soc`, the same solve as
  :func:`qsim.battery.rint.rint` without the bookkeeping it does not need; other models: the chain's
  :func:`qsim.powertrains.common.battery_flow` itself);
* :func:`battery_step` — one interval from a given SOC for many candidate powers at once (ECMS, DP):
  the Rint relations at the interval's starting SOC, the current
  ``I = 2P/(OCV + √(OCV² - 4RP))`` (:func:`qsim.battery.current.rint_current_a`),
  ``ΔSOC = -η·I·Δt/Q`` (``η = η_c`` while charging), and the stored-energy release ``OCV·η·I``.
  With an ``rc``/``kibam`` plant this Rint view of the same pack is the strategies' control model.

:func:`enforce_min_times` applies the genset's minimum on and off times to a wanted on/off sequence
(a loop over its switching events, not over time steps).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.battery.current import rint_current_a
from qsim.battery.rint import RintParams, rint_soc, rint_soc_tracks
from qsim.stages.genset import GensetParams
from qsim.strategies.rule_formulas import genset_bounds_w

F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]

BIG_W = 1e9  # penalty power (W) on infeasible battery operation in ECMS and DP costs


@dataclass(frozen=True)
class Problem:
    """What a strategy sees: the cycle's bus demand and the components that can serve it."""

    bus_power_w: F64  # (T,) drawn from the bus (motor electric + accessories), positive = demand
    dt_s: F64
    genset: GensetParams
    battery: RintParams  # the strategies' model of the pack
    soc_init: float
    soc_target: float
    control: Any  # qsim.io.schema.Control
    discharge_max_w: float  # battery terminal power limits
    charge_max_w: float
    plant: Callable[[F64, F64, float], F64] | None = None  # exact SOC path when the plant is not rint
    initial_flag: bool | None = None  # rule strategies: charge flag at the start (None: SOC < soc_low)

    @property
    def n(self) -> int:
        return int(self.bus_power_w.shape[-1])

    @property
    def soc_min(self) -> float:
        return self.battery.soc_min

    @property
    def soc_max(self) -> float:
        return self.battery.soc_max

    def levels_w(self) -> F64:
        """Genset power levels (engine on) that ECMS and DP choose from: ``power_levels`` points from
        the genset's minimum to its maximum power, plus the best-efficiency point."""
        g = self.genset
        lv = np.linspace(min(g.min_power_w, g.max_power_w), g.max_power_w, self.control.power_levels)
        return np.unique(np.concatenate((lv, [g.line.best_power_w] if g.line.best_power_w >= g.min_power_w else [])))

    def with_soc_init(self, soc: float, initial_flag: bool | None = None) -> Problem:
        return replace(self, soc_init=float(soc), initial_flag=initial_flag)


@dataclass(frozen=True)
class Decision:
    """A strategy's choice per interval, and what it learnt on the way."""

    genset_power_w: F64
    engine_on: Mask
    soc_init: float  # the initial SOC the decision is for (iterated for rule strategies on request)
    info: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# The battery interface


def soc_path(prob: Problem, power_w: F64, dt_s: F64, soc0: float) -> F64:
    """SOC at the end of each interval for the terminal powers ``power_w``: the chain's own battery
    model (:func:`qsim.battery.rint.rint`, or the vehicle's rc/kibam plant), so that the strategies see
    exactly the SOC the chain will compute for their schedule."""
    if prob.plant is not None:
        return prob.plant(power_w, dt_s, soc0)
    return rint_soc(prob.battery, power_w, dt_s, soc0)


def soc_tracks(prob: Problem, power_w: F64, dt_s: F64, soc0: float, soc_iterated0: float) -> tuple[F64, F64]:
    """:func:`soc_path` for a piece of a trajectory that continues an earlier piece: (reported SOC,
    the SOC the pack's OCV is evaluated at), from both at the piece's start
    (:func:`qsim.battery.rint.rint_soc_tracks`; they differ only after an interval the pack cannot
    deliver). A plant model has one SOC."""
    if prob.plant is not None:
        s = prob.plant(power_w, dt_s, soc0)
        return s, s
    return rint_soc_tracks(prob.battery, power_w, dt_s, soc0, soc_iterated0)


def battery_step(p: RintParams, soc: F64 | float, power_w: F64, dt_s: F64 | float,
                 discharge_max_w: float = np.inf, charge_max_w: float = np.inf) -> tuple[F64, F64, Mask]:
    """One interval of the Rint pack from ``soc`` (broadcast with ``power_w``).

    Returns the SOC at the interval's end, the stored-energy release power ``OCV·η·I`` (W, positive =
    discharge) and whether the power is deliverable (``P ≤ OCV²/4R`` and within the power limits).
    """
    charging = power_w < 0.0
    ocv = p.ocv_v(soc)
    if np.ndim(soc) == 0:  # one SOC: two resistances, picked by the sign of each power
        r = np.where(charging, p.resistance_ohm(soc, True), p.resistance_ohm(soc, False))
    else:
        r = p.resistance_ohm(soc, charging)
    cur, disc = rint_current_a(ocv, r, power_w)
    ok = (disc >= 0.0) & (power_w <= discharge_max_w) & (-power_w <= charge_max_w)
    if not ok.all():
        cur = np.where(disc >= 0.0, cur, ocv / (2.0 * r))
    eta = np.where(charging, p.eta_c, 1.0)
    stored = ocv * eta * cur
    return soc - eta * cur * dt_s / p.capacity_c, stored, ok


def infeasible_penalty_w(prob: Problem, power_w: F64, ok: Mask) -> F64:
    """Penalty power on battery terminal powers ``power_w`` that are not deliverable (``~ok``):
    ``BIG_W`` plus ``BIG_W`` per kW beyond the pack's power limits. The grading matters where no
    option is feasible (a bus demand above genset maximum + battery discharge limit): the least
    bad option is then the closest to feasible (the genset at full power), not the cheapest in fuel."""
    exc = np.maximum(power_w - prob.discharge_max_w, 0.0) + np.maximum(-power_w - prob.charge_max_w, 0.0)
    return np.where(ok, 0.0, BIG_W * (1.0 + 1e-3 * exc))


def enforce_min_times(want: Mask, dt_s: F64, min_on_s: float, min_off_s: float, prev_on: bool = False,
                      elapsed_s: float = np.inf) -> Mask:
    """The on/off sequence closest to ``want`` in which every on run lasts ≥ ``min_on_s`` and every
    off run ≥ ``min_off_s`` (a run in progress at the start has lasted ``elapsed_s`` already).

    A switch that comes too early is postponed until the minimum time has passed, then taken only if
    still wanted. State: the current engine state and when it began; one iteration per switching
    event of ``want`` (searchsorted on the interval start times), not per time step.
    """
    want = np.asarray(want, dtype=bool)
    if (min_on_s <= 0.0 and min_off_s <= 0.0) or want.size == 0:
        return want
    t_start = np.concatenate(([0.0], np.cumsum(dt_s)[:-1]))  # start time of each interval
    out = np.empty_like(want)
    state = bool(prev_on)
    since = -float(elapsed_s)  # time at which the current state began
    i, n = 0, want.size
    while i < n:
        # next interval from i where the wanted state differs from the current one
        diff = np.flatnonzero(want[i:] != state)
        if diff.size == 0:
            out[i:] = state
            break
        j = i + int(diff[0])
        earliest = since + (min_on_s if state else min_off_s)
        if t_start[j] < earliest - 1e-9:
            k = int(np.searchsorted(t_start, earliest - 1e-9, side="left"))
            out[i:min(k, n)] = state
            i = k
            continue  # re-examine the wish at the first allowed interval
        out[i:j] = state
        state = not state
        since = t_start[j]
        out[j] = state
        i = j + 1
    return out


def power_bounds(prob: Problem, bus_w: F64) -> tuple[F64, F64]:
    """Genset output bounds while running that keep the battery within its power limits:
    ``max(P_min, P_bus - P_dis) ≤ P_gen ≤ min(P_max, P_bus + P_chg)`` (the charge bound wins)."""
    g = prob.genset
    lo, hi = genset_bounds_w(bus_w, prob.charge_max_w, prob.discharge_max_w, g.min_power_w, g.max_power_w)
    return lo, hi
