"""The powertrain registry: every powertrain is one module that declares itself in a :class:`Powertrain`.

A vehicle file names its powertrain (``powertrain = "bev"``); :func:`get` loads that powertrain's
module on first use and returns its declaration. Only the vehicle's own powertrain is loaded, so a
battery-electric run never imports the engine stages. Code outside this module asks the declaration
(``get(vehicle.powertrain).fuelled``) instead of comparing powertrain names.

To add a powertrain: write ``qsim/powertrains/<name>.py`` with an ``evaluate(vehicle, intervals,
soc_init)`` and a module-level ``POWERTRAIN = Powertrain(...)``, and add its name to :data:`MODULES`
(see docs/internals.md).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from qsim.core.errors import OptionError, did_you_mean

# The hooks are typed loosely on purpose: the registry imports nothing of the package's own (the
# vehicle-file schema reads it), so it cannot name the Vehicle and Flows types; every registered
# powertrain's hooks run in the tests on every bundled cycle. Vehicle: qsim.core.vehicle.Vehicle,
# Flows: qsim.core.flows.Flows, Intervals: qsim.core.cycle.Intervals.
Vehicle = Any
Flows = Any
Intervals = Any

# name -> module under qsim.powertrains (loaded lazily)
MODULES = {"bev": "bev", "conventional": "conventional", "series_hev": "series_hev"}
NAMES = tuple(MODULES)
_LOADED: dict[str, Powertrain] = {}  # the declarations loaded so far (every run asks for one)
# the vehicle file's sections that depend on the powertrain (the others every vehicle has or may have)
SECTIONS = ("gearbox", "torque_converter", "motor", "engine", "battery", "power_net", "generator", "genset", "control")


@dataclass(frozen=True)
class Powertrain:
    """What a powertrain is, for the code that sequences, validates, sweeps and presents it."""

    name: str
    description: str
    evaluate: Callable[..., Flows]  # (vehicle, intervals, soc_init=None) -> Flows
    requires: tuple[str, ...]  # component sections of the vehicle file it needs
    allows: tuple[str, ...]  # component sections it may have besides (the rest of SECTIONS it cannot)
    electric_traction: bool  # the wheels are driven by an electric machine
    fuelled: bool  # burns fuel
    battery_only: bool  # all its energy comes from the traction battery (range, kWh labels)
    engine_drives_wheels: bool  # the engine's inertia is geared to the wheels
    strategies: tuple[str, ...]  # supervisory strategies that apply (empty: none)
    stacks: Callable[[Vehicle], bool]  # design variants of this vehicle go on a leading axis in one pass
    compiled_totals: bool  # sweeps may take the compiled totals pass (qsim.kernels.bev)
    summary: Callable[[Flows], dict[str, Any]] | None = None  # summary fields beyond the common ones
    # per-variant summary columns beyond the common ones: (vehicle, flows, n) -> {name: (n,)}, names
    # from qsim.core.summary.EXTRA (NaN for the powertrains without)
    columns: Callable[[Vehicle, Flows, int], dict[str, Any]] | None = None
    with_strategy: Callable[[Vehicle, str], Vehicle] | None = None  # the vehicle under another strategy
    vs_optimum: Callable[[Vehicle, Intervals, Flows], Flows] | None = None  # the gap to the DP optimum
    stages: tuple[str, ...] = ()  # the stage modules (qsim.stages.<name>) it sequences
    audit_lines: tuple[str, ...] = ()  # the audit lines its runs may have (qsim.core.audit's names)
    unstackable: tuple[str, ...] = ()  # parameter paths that are structure for this powertrain's sweeps
    unstackable_prefixes: tuple[str, ...] = ()  # whole subtrees of them
    sweep_auto_min_intervals: int | None = None  # where a sweep's compiled solver pays (None: the default)


def get(name: str) -> Powertrain:
    """The declaration of powertrain ``name`` (its module is imported on first use)."""
    got = _LOADED.get(name)
    if got is not None:
        return got
    module = MODULES.get(name)
    if module is None:
        hint = did_you_mean(name, NAMES)
        raise OptionError(f"unknown powertrain {name!r}" + (f"; {hint}" if hint else ""),
                          fix=f"use one of {', '.join(NAMES)}")
    pt: Powertrain = importlib.import_module(f"{__package__}.{module}").POWERTRAIN
    _LOADED[name] = pt
    return pt


def declared(name: str) -> Powertrain | None:
    """The declaration of ``name``, or None for a name this version does not know (a saved result
    written by another version, say)."""
    return get(name) if name in MODULES else None


def check_sections(name: str, present: set[str]) -> None:
    """Raise ValueError (a schema error) where the sections ``present`` do not fit powertrain ``name``."""
    pt = get(name)
    for comp in pt.requires:
        if comp not in present:
            raise ValueError(f"powertrain '{name}' needs a [{comp}] section")
    for comp in SECTIONS:
        if comp in present and comp not in pt.requires + pt.allows:
            owners = [n for n in NAMES if comp in get(n).requires + get(n).allows]
            fix = " or ".join(f"'{n}'" for n in owners)
            raise ValueError(f"a '{name}' has no [{comp}]; remove it or set powertrain = {fix}")


def of(vehicle: Vehicle) -> Powertrain:
    """The declaration of ``vehicle``'s powertrain."""
    return get(vehicle.powertrain)
