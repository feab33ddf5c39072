"""SI unit suffixes used in every name that crosses a boundary, and presentation conversions."""

from __future__ import annotations

SUFFIXES = {  # suffix → unit (longest suffix wins)
    "_s": "s", "_mps": "m/s", "_mps2": "m/s^2", "_kmh": "km/h", "_mph": "mph", "_m": "m", "_m2": "m^2",
    "_n": "N", "_nm": "N*m", "_radps": "rad/s", "_rad": "rad", "_w": "W", "_j": "J", "_kg": "kg",
    "_a": "A", "_v": "V", "_ohm": "ohm", "_ah": "A*h", "_gps": "g/s", "_g": "g", "_l": "L", "_c": "degC",
    "_kgm2": "kg*m^2", "_kgpm3": "kg/m^3", "_jpkg": "J/kg", "_kgpl": "kg/L", "_spm": "s/m", "_1pm": "1/m",
    "_pct": "%", "_nspm": "N/(m/s)", "_ns2pm2": "N/(m/s)^2",
}
SPECIAL = {"soc": "fraction", "gear": "-", "grade": "rise/run", "trace_miss": "bool", "limit": "-",
           "engine_on": "bool", "efficiency": "fraction"}

J_PER_KWH = 3.6e6


def unit_of(name: str) -> str:
    """Unit of a unit-suffixed name (``''`` when it has none)."""
    if name in SPECIAL:
        return SPECIAL[name]
    best = ""
    for suffix in SUFFIXES:
        if name.endswith(suffix) and len(suffix) > len(best):
            best = suffix
    return SUFFIXES.get(best, "")
