"""qsim — backward quasi-static vehicle energy calculator.

>>> import qsim
>>> r = qsim.simulate(qsim.load_vehicle("compact_bev"), qsim.load_cycle("udds"))
>>> r.summary()["electric_wh_per_km"]  # doctest: +SKIP
"""

__version__ = "0.1.0"

from . import allocator  # noqa: E402

allocator.tune()  # heap settings for array passes (qsim.allocator; QSIM_MALLOC=system leaves them)

from .cycle import Cycle, load_cycle  # noqa: E402
from .errors import QsimError  # noqa: E402
from .result import Result  # noqa: E402
from .simulation import simulate  # noqa: E402
from .vehicle import Vehicle, load_vehicle  # noqa: E402

__all__ = ["Cycle", "QsimError", "Result", "Vehicle", "load_cycle", "load_vehicle", "simulate", "__version__"]
