"""qsim — backward quasi-static vehicle energy calculator.

>>> import qsim
>>> r = qsim.simulate(qsim.load_vehicle("compact_bev"), qsim.load_cycle("udds"))
>>> r.summary()["electric_wh_per_km"]  # doctest: +SKIP
"""

from qsim._version import __version__
from qsim.core.cycle import Cycle, load_cycle
from qsim.core.errors import QsimError
from qsim.core.result import Result
from qsim.core.simulation import simulate
from qsim.io.vehicle import Vehicle, load_vehicle

__all__ = ["Cycle", "QsimError", "Result", "Vehicle", "__version__", "load_cycle", "load_vehicle", "simulate"]
