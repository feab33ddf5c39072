"""qsim — backward quasi-static vehicle energy calculator.

>>> import qsim
>>> r = qsim.simulate(qsim.load_vehicle("compact_bev"), qsim.load_cycle("udds"))
>>> r.summary()["electric_wh_per_km"]  # doctest: +SKIP
"""

from qsim._version import __version__

from qsim.kernels import allocator  # noqa: E402

allocator.tune()  # heap settings for array passes (qsim.kernels.allocator; QSIM_MALLOC=system leaves them)

from qsim.core.cycle import Cycle, load_cycle  # noqa: E402
from qsim.core.errors import QsimError  # noqa: E402
from qsim.core.result import Result  # noqa: E402
from qsim.core.simulation import simulate  # noqa: E402
from qsim.io.vehicle import Vehicle, load_vehicle  # noqa: E402

__all__ = ["Cycle", "QsimError", "Result", "Vehicle", "load_cycle", "load_vehicle", "simulate", "__version__"]
