"""Write maps/TC_GENERIC.csv, the generic torque-converter characteristic, from its derivation.

Torque ratio: linear from the stall torque ratio 2.0 at speed ratio 0 to 1.0 at the coupling point
0.87, then 1.0 (the stator freewheels). Capacity 1/K²: constant up to speed ratio 0.6 at
K_stall = 17 rad/s per √(N·m) (162 rpm per √(N·m)), then ``C_stall·(1 − ((ν − 0.6)/0.4)²)``, zero at
ν = 1 (qsim continues it linearly to zero beyond the last row). The numbers lie in the ranges given
by Naunheimer et al., *Automotive Transmissions* (2nd ed., 2011), ch. 6 (stall torque ratio 1.7–2.5,
coupling point 0.8–0.9) and Guzzella & Sciarretta, *Vehicle Propulsion Systems* (3rd ed.), §3.3.3;
K_stall puts the stall speed of a 250 N·m engine at ≈ 2 570 rpm and loads an idling engine
(700 rpm) with ≈ 19 N·m at a stop.

Usage: python scripts/make_generic_converter.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TR_STALL, NU_COUPLING, K_STALL, NU_FLAT = 2.0, 0.87, 17.0, 0.6
NU = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.87,
      0.9, 0.93, 0.95, 0.97)

#: what maps/SOURCES.md says of the file (the bundled maps are plain CSV files)
HEADER = """# TC_GENERIC: a generic torque-converter characteristic (labelled generic: no particular converter).
# Written by scripts/make_generic_converter.py (its docstring gives the derivation and the sources):
# TR = 2.0 at stall falling linearly to 1.0 at the coupling point 0.87, then 1.0; K = 17 rad/s per sqrt(N m)
# up to speed ratio 0.6, then 1/K^2 falling as 1 - ((nu - 0.6)/0.4)^2 towards zero at nu = 1.
"""


def main() -> None:
    nu = np.asarray(NU)
    tr = np.where(nu < NU_COUPLING, TR_STALL - (TR_STALL - 1.0) * nu / NU_COUPLING, 1.0)
    c_stall = 1.0 / K_STALL**2
    cap = np.where(nu <= NU_FLAT, c_stall, c_stall * (1.0 - ((nu - NU_FLAT) / (1.0 - NU_FLAT)) ** 2))
    k = 1.0 / np.sqrt(cap)
    rows = [f"{a!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(NU, tr, k, strict=True)]
    out = Path(__file__).resolve().parents[1] / "maps" / "TC_GENERIC.csv"
    out.write_text("speed_ratio,torque_ratio,k_factor_radps_per_sqrtnm\n" + "\n".join(rows) + "\n",
                   encoding="utf-8")


if __name__ == "__main__":
    main()
