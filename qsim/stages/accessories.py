"""Accessory loads: a constant electrical load on the bus, or a mechanical load on the engine.

Electric vehicles: ``P_acc`` is drawn from the power bus at all times. Conventional vehicles: the
accessories are driven by the engine — mechanical loads directly, electrical loads through the
alternator with efficiency ``η_alt`` — so the engine carries ``T_acc = P_mech/ω_e`` with
``P_mech = P_mech_load + P_el_load/η_alt``; the alternator's loss is its own audit line. While the
engine is stopped (start–stop) the engine-driven accessories are off. While braking, qsim's default lets
the braking drive them (the engine's braking limit is its drag less their torque, so the engine can
stay at cut-off); ``braking_drives = False`` (``accessories.while_braking = "from_fuel"``) is
FASTSim's convention: the engine is fired for them whatever the wheels do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qsim.core.shapes import ndim_of, shape_of
from qsim.kernels.compile import FloatOrArray, arrays, formula

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class AccessoryParams:
    electrical_power_w: float | F64 = 0.0
    mechanical_power_w: float | F64 = 0.0
    alternator_efficiency: float = 1.0
    #: while braking, the braking drives the engine's accessories (the engine at cut-off); False: the
    #: fired engine does (FASTSim's convention), so engine braking leaves their load out
    braking_drives: bool = True


@dataclass(frozen=True)
class AccessoryFlow:
    load_w: F64  # power consumed by the accessory loads themselves
    alternator_loss_w: F64
    shaft_power_w: F64  # mechanical power drawn from the engine (conventional)
    bus_power_w: F64  # electrical power drawn from the bus (electric)


@formula
def bus_load(electrical_w: FloatOrArray, mechanical_w: FloatOrArray) -> FloatOrArray:
    """The bus-fed accessories' draw: electrical and (electrically driven) mechanical loads, W."""
    return electrical_w + mechanical_w


@formula
def engine_load(electrical_w: FloatOrArray, mechanical_w: FloatOrArray,
                alternator_efficiency: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
    """(load, alternator loss, shaft power) of engine-driven accessories, W: the electrical loads
    through the alternator, ``P_shaft = P_mech + P_el/η_alt``."""
    alt_in = electrical_w / alternator_efficiency
    return electrical_w + mechanical_w, alt_in - electrical_w, mechanical_w + alt_in


def electric(p: AccessoryParams, like: F64) -> AccessoryFlow:
    """Bus-fed accessories (electric powertrains)."""
    value = bus_load(p.electrical_power_w, p.mechanical_power_w)
    shape = shape_of(like)
    if ndim_of(value) == 0 and len(shape) == 1:  # one run (np.full: a fraction of np.broadcast_to's fixed cost)
        load = np.full(shape, float(value))
    else:
        load = np.broadcast_to(np.asarray(value, dtype=float), shape)
    zero = np.zeros(shape)
    return AccessoryFlow(load_w=load, alternator_loss_w=zero, shaft_power_w=zero, bus_power_w=load)


def engine_driven(p: AccessoryParams, engine_on: NDArray[np.bool_]) -> AccessoryFlow:
    """Engine-driven accessories; off while the engine is stopped."""
    el = np.where(engine_on, p.electrical_power_w, 0.0)
    mech = np.where(engine_on, p.mechanical_power_w, 0.0)
    load, alternator, shaft = engine_load(el, mech, p.alternator_efficiency)
    return AccessoryFlow(load_w=arrays(load), alternator_loss_w=arrays(alternator), shaft_power_w=arrays(shaft),
                         bus_power_w=np.zeros(shape_of(engine_on)))
