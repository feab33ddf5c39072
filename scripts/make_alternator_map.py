"""Derive ``maps/ALT_14V_120A_efficiency.csv`` and ``maps/ALT_14V_120A_output_limit.csv``: a 14 V, 120 A
claw-pole alternator (efficiency over alternator speed × electric output, and the output limit).

No measured map of a particular unit is bundled; this is a **loss-model map** whose parameters are
chosen so that it shows the behaviour commonly reported for passenger-car claw-pole alternators with
diode rectifiers: cut-in near 1000 rpm, about 60 % of rated current at engine idle (≈ 1800 rpm at
the alternator), rated current at 6000 rpm; peak efficiency ≈ 65–70 % at low speed and medium
load, ≈ 55 % at full output at 6000 rpm, and poor efficiency (≈ 30 % and below) at light load and
high speed, where iron and fan losses dominate. It is an assumption-based map for examples,
not a measurement. Losses at speed ``n`` (rpm) and output current ``I = P_el / 14 V``:

* rectifier: two diodes in conduction, ``2 × 1.0 V · I``;
* stator copper (DC-equivalent): ``0.045 Ω · I²``;
* excitation: ``10 W + 40 W · I / I_max(n)``;
* iron: ``300 W · (n / 6000)^1.5``;
* fan and bearings: ``120 W · (n / 6000)^3 + 30 W · n / 6000``;

``η = P_el / (P_el + Σ losses)``; output limit ``I_max(n) = 130 A · (1 − 1000/n)^0.7`` above the
1000 rpm cut-in (0 below). Run from the repository root: ``python3 scripts/make_alternator_map.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EFF = ROOT / "maps" / "ALT_14V_120A_efficiency.csv"
ENV = ROOT / "maps" / "ALT_14V_120A_output_limit.csv"
V_BUS = 14.0
RPM = [1000, 1500, 1800, 2500, 3000, 4000, 5000, 6000, 8000, 10000, 12000, 15000, 18000]
POWER_W = [50, 100, 200, 300, 400, 600, 800, 1000, 1200, 1400, 1600, 1800]
HEADER = ("# 14 V 120 A claw-pole alternator, loss-model map (assumption-based, not a measurement):\n"
          "# written by scripts/make_alternator_map.py, which documents the loss model and its parameters.\n")


def i_max(n: float) -> float:
    return 130.0 * (1.0 - 1000.0 / n) ** 0.7 if n > 1000.0 else 0.0


def efficiency(n: float, p: float) -> float:
    i = p / V_BUS
    x = n / 6000.0
    loss = 2.0 * i + 0.045 * i * i + 10.0 + 40.0 * min(i / max(i_max(n), 1.0), 1.0) + 300.0 * x ** 1.5 \
        + 120.0 * x ** 3 + 30.0 * x
    return p / (p + loss)


def main() -> None:
    rad = lambda n: n * 2.0 * math.pi / 60.0
    lines = [HEADER + "speed_radps,electric_power_w,efficiency"]
    for n in RPM:
        for p in POWER_W:
            lines.append(f"{rad(n):.4f},{p:.1f},{efficiency(n, p):.4f}")
    EFF.write_text("\n".join(lines) + "\n")
    env = [HEADER + "speed_radps,max_power_w"]
    env += [f"{rad(n):.4f},{V_BUS * i_max(n):.1f}" for n in [0, 999.9] + RPM[1:]]
    ENV.write_text("\n".join(env) + "\n")
    print(f"wrote {EFF.relative_to(ROOT)} and {ENV.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
