"""The backward chain: hands the operating points to the vehicle's powertrain, contains no physics.

``evaluate(vehicle, intervals, soc_init)`` returns a :class:`~qsim.core.flows.Flows` (every stage's
flow, the feasibility masks and the audit's power lines). Each powertrain sequences its own stages
(:mod:`qsim.powertrains`); the registry loads only the vehicle's.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from qsim.core.cycle import Intervals
from qsim.core.flows import Flows
from qsim.core.vehicle import Vehicle
from qsim.powertrains import registry

F64 = NDArray[np.float64]


def evaluate(vehicle: Vehicle, iv: Intervals, soc_init: float | F64 | None = None) -> Flows:
    """Run the backward chain for ``vehicle`` over the operating points ``iv``."""
    flows: Flows = registry.of(vehicle).evaluate(vehicle, iv, soc_init)  # (the registry's hooks return Any)
    return flows
