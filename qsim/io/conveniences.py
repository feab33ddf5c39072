"""What users compute by hand before writing a vehicle file: a wheel's radius from its tyre code, a
frontal area from the car's width and height, and Cd and Crr from coast-down coefficients.

* **Tyre code** (ISO metric, ``215/50R17``: section width mm / aspect ratio % R rim diameter in):
  unloaded radius ``r₀ = d_rim/2 + w·(aspect/100)``; the rolling radius under load is
  ``r = f·r₀`` with :data:`ROLLING_RADIUS_FACTOR` (the loaded radial tyre rolls on ~97 % of its free
  radius; ETRTO's rolling-circumference factor 3.05·d ≈ 0.97·2πr₀).
* **Frontal area** ``A = φ·W·H`` with the fill factor φ (default :data:`FRONTAL_FILL_FACTOR`, the
  share of the width × height rectangle a passenger car's silhouette fills; Hucho, *Aerodynamics of
  Road Vehicles*, 4th ed., ≈ 0.81–0.85 for cars; wheels, mirrors and ground clearance in it).
* **Coast-down** ``F(v) = A + B·v + C·v²``: ``Crr = A/(m g)``, ``Crr_v = B/(m g)`` (s/m),
  ``Cd = 2C/(ρ A_f)``. A is rolling plus driveline drag, so Crr from it is an upper bound of the
  tyre's; B < 0 is common in fits and is not a physical rolling term; the checks below flag values
  outside what cars have.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from qsim.stages.roadload import GRAVITY_MPS2 as G

ROLLING_RADIUS_FACTOR = 0.97
FRONTAL_FILL_FACTOR = 0.81
_TYRE = re.compile(r"^\s*(?:P|LT)?(\d{3})\s*/\s*(\d{2,3})\s*Z?R?F?\s*(\d{2}(?:\.\d)?)\s*$", re.IGNORECASE)

# physical bounds of the coast-down conversion's results for road cars (values outside: a warning)
CD_RANGE = (0.15, 0.8)  # record low production cars ~0.2; vans and trucks up to ~0.8
CRR_RANGE = (0.004, 0.025)  # low-rolling-resistance car tyres ~0.006; A also holds driveline drag


def tyre_radius_m(code: str, factor: float = ROLLING_RADIUS_FACTOR) -> float:
    """Rolling radius (m) of a tyre ``code`` such as ``215/50R17`` (see the module docstring)."""
    m = _TYRE.match(code.replace("-", "R"))
    if not m:
        raise ValueError(f"tire {code!r} is not a tyre code like 215/50R17 (width mm / aspect % R rim inches)")
    width_mm, aspect, rim_in = float(m.group(1)), float(m.group(2)), float(m.group(3))
    if not (100 <= width_mm <= 450 and 20 <= aspect <= 95 and 8 <= rim_in <= 30):
        raise ValueError(f"tire {code!r}: width {width_mm:g} mm, aspect {aspect:g} %, rim {rim_in:g} in "
                         "is not a road tyre")
    free_m = (rim_in * 25.4 / 2 + width_mm * aspect / 100) / 1000
    return factor * free_m


def frontal_area_m2(width_m: float, height_m: float, fill: float = FRONTAL_FILL_FACTOR) -> float:
    """Frontal area from the overall width and height and the fill factor (module docstring)."""
    return fill * width_m * height_m


@dataclass(frozen=True)
class CoastdownFit:
    drag_coefficient: float
    rolling_coefficient: float
    rolling_coefficient_spm: float
    warnings: tuple[str, ...]


def coastdown_to_physical(a_n: float, b_nspm: float, c_ns2pm2: float, mass_kg: float, frontal_area_m2: float,
                          air_density_kgpm3: float = 1.2) -> CoastdownFit:
    """Cd, Crr and the speed-proportional Crr from coast-down A, B, C (module docstring), with a warning
    for each result outside what road cars have (:data:`CD_RANGE`, :data:`CRR_RANGE`, B < 0)."""
    if not (mass_kg > 0 and frontal_area_m2 > 0 and air_density_kgpm3 > 0):
        raise ValueError("mass, frontal area and air density must be > 0")
    crr = a_n / (mass_kg * G)
    crr_v = b_nspm / (mass_kg * G)
    cd = 2.0 * c_ns2pm2 / (air_density_kgpm3 * frontal_area_m2)
    warnings = []
    if not CD_RANGE[0] <= cd <= CD_RANGE[1]:
        warnings.append(f"Cd = {cd:.3f} lies outside {CD_RANGE[0]}–{CD_RANGE[1]}: check C ({c_ns2pm2:g} N/(m/s)²) "
                        f"and the frontal area ({frontal_area_m2:g} m²)")
    if not CRR_RANGE[0] <= crr <= CRR_RANGE[1]:
        warnings.append(f"Crr = {crr:.4f} lies outside {CRR_RANGE[0]}–{CRR_RANGE[1]}: check A ({a_n:g} N) and "
                        f"the test mass ({mass_kg:g} kg)")
    if b_nspm < 0:
        warnings.append(f"B = {b_nspm:g} N/(m/s) < 0: a fitted term with no physical rolling meaning "
                        "(A and C absorb it); the fit may be ill-conditioned")
    return CoastdownFit(cd, crr, crr_v, tuple(warnings))
