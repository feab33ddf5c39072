"""qsim — backward quasi-static vehicle energy calculator.

>>> import qsim
>>> r = qsim.simulate(qsim.load_vehicle("compact_bev"), qsim.load_cycle("udds"))
>>> r.summary()["electric_wh_per_km"]  # doctest: +SKIP

The names below load on first use (PEP 562): ``import qsim.cli.app`` — what the ``qsim`` program
starts with — then costs no pydantic or numpy import before the program has set up its signal
handling, so a Ctrl-C or SIGTERM during start-up is one ``Error: interrupted`` line too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from qsim._version import __version__

if TYPE_CHECKING:
    from qsim.core.cycle import Cycle, load_cycle
    from qsim.core.errors import QsimError
    from qsim.core.result import Result
    from qsim.core.simulation import simulate
    from qsim.io.vehicle import Vehicle, load_vehicle

_LAZY = {"Cycle": "qsim.core.cycle", "load_cycle": "qsim.core.cycle", "QsimError": "qsim.core.errors",
         "Result": "qsim.core.result", "simulate": "qsim.core.simulation", "Vehicle": "qsim.io.vehicle",
         "load_vehicle": "qsim.io.vehicle"}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'qsim' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = ["Cycle", "QsimError", "Result", "Vehicle", "__version__", "load_cycle", "load_vehicle", "simulate"]
