"""Derive the engine maps of the bundled Camry-like sedan (``FC_A25A_DERIVED``) from ADVISOR's FC_SI95.

The bundled ADVISOR maps are 1990s engines (FC_SI95, a Saturn 1.9 L DOHC: peak brake efficiency
34.5 %, 165 N·m, 95 kW at 6 000 rpm); a 2018 Toyota 2.5 L A25A-FKS (direct and port injection,
13:1 compression, the 2018 Camry LE's engine) is rated 151 kW at 6 600 rpm and 249 N·m, and Toyota
gives its peak thermal efficiency as 40 %. No modern map with a public licence was at hand, so this
script scales FC_SI95 by a stated method, with three fitted factors:

* speed: every speed × ``S_SPEED`` = 6 600/6 000 (the rated-power speed moves to the A25A's), the
  fuel rate at a given torque × ``S_SPEED`` too (the same efficiency at the same torque and relative
  speed);
* torque: ADVISOR's scaling ``ṁ_s(ω, T) = s·ṁ(ω, T/s)``, envelope × s, with ``S_TORQUE`` =
  249/165.36 (the peak torque matched; the rated power then comes out 157 kW, 4 % above 151 kW);
  the closed-throttle (friction) torque scales with displacement instead, 2.487/1.9;
* efficiency: each point's efficiency, as a share of the old map's peak (34.5 %), is raised to the
  power ``GAMMA`` and multiplied by the new peak, 40 %: ``η_new = 0.40·(η_old/0.345)^γ``. γ = 1 would
  be a uniform gain (the 1990s part-load shape kept: the bundled car then makes 24/34 mpg city/highway
  against the label's 29/41); γ = 0.5 (fitted to the highway label) widens the island the way a modern
  engine's is wider (variable valve timing, high compression, lower friction): a point at 64 % of the
  old peak efficiency comes out at 80 % of the new one. It is the method's main approximation.

Writes ``maps/FC_A25A_DERIVED_fuel.csv`` and ``maps/FC_A25A_DERIVED_envelope.csv`` (with these
numbers printed; the provenance is in ``maps/SOURCES.md``). Usage: ``python scripts/derive_a25a_engine.py``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

MAPS = Path(__file__).resolve().parents[1] / "maps"
LHV_JPKG = 42.6e6  # ADVISOR's gasoline (the SI95 file's)
PEAK_TORQUE_NM, RATED_RPM, SOURCE_RATED_RPM = 249.0, 6600.0, 6000.0
PEAK_EFFICIENCY = 0.40
#: part-load exponent (fitted to the 2018 Camry LE's EPA highway label with the bundled car, with the
#: lock-up speed fitted to its city label): η_new = η_peak,new·(η_old/η_peak,old)^GAMMA
GAMMA = 0.5
DISPLACEMENT_RATIO = 2.487 / 1.9


def _read(name: str) -> tuple[list[str], np.ndarray]:
    rows = list(csv.reader(ln for ln in (MAPS / name).read_text(encoding="utf-8").splitlines()
                           if ln.strip() and not ln.startswith("#")))
    return rows[0], np.array(rows[1:], dtype=float)


def peak_efficiency(fuel: np.ndarray, env: np.ndarray) -> float:
    w, t, f = fuel.T
    t_max = np.interp(w, env[:, 0], env[:, 1])
    ok = (t > 0) & (t <= t_max * (1 + 1e-9)) & (f > 0)
    return float(np.max(np.where(ok, t * w / (f * 1e-3 * LHV_JPKG), 0.0)))


def main() -> None:
    _, fuel = _read("FC_SI95_fuel.csv")
    _, env = _read("FC_SI95_envelope.csv")
    s_speed = RATED_RPM / SOURCE_RATED_RPM
    s_torque = PEAK_TORQUE_NM / env[:, 1].max()
    s_fuel = peak_efficiency(fuel, env) / PEAK_EFFICIENCY
    w, t, f = fuel.T
    eta_old = t * w / (f * 1e-3 * LHV_JPKG)
    eta_peak_old = peak_efficiency(fuel, env)
    # the efficiency at each point: its share of the old peak raised to GAMMA, times the new peak
    gain = PEAK_EFFICIENCY * (eta_old / eta_peak_old) ** GAMMA / eta_old
    new_fuel = np.c_[w * s_speed, t * s_torque, f * s_speed * s_torque / gain]
    new_env = np.c_[env[:, 0] * s_speed, env[:, 1] * s_torque, env[:, 2] * DISPLACEMENT_RATIO]
    # (the bundled maps are plain CSV files: their provenance is in maps/SOURCES.md)
    head = (f"# FC_A25A_DERIVED: derived by scripts/derive_a25a_engine.py from ADVISOR FC_SI95 (maps/SOURCES.md;\n"
            f"# ADVISOR licence, LICENSE-ADVISOR.txt): speed x {s_speed:.6g}, torque x {s_torque:.6g} (ADVISOR scaling),\n"
            f"# efficiency 0.40*(eta/{s_fuel * PEAK_EFFICIENCY:.4f})^{GAMMA:g} (peak {PEAK_EFFICIENCY:.0%}), drag torque x {DISPLACEMENT_RATIO:.6g}.\n"
            f"# A stand-in for a 2018 Toyota A25A-FKS 2.5 L (151 kW, 249 N m, 40 % peak): not a measured map.\n")
    rows = [f"{a!r},{b!r},{c!r}" for a, b, c in new_fuel.tolist()]
    (MAPS / "FC_A25A_DERIVED_fuel.csv").write_text("speed_radps,torque_nm,fuel_rate_gps\n" + "\n".join(rows)
                                                   + "\n", encoding="utf-8")
    rows = [f"{a!r},{b!r},{c!r}" for a, b, c in new_env.tolist()]
    (MAPS / "FC_A25A_DERIVED_envelope.csv").write_text(
        "speed_radps,max_torque_nm,closed_throttle_torque_nm\n" + "\n".join(rows) + "\n", encoding="utf-8")
    print(head, end="")
    print(f"peak efficiency {peak_efficiency(new_fuel, new_env):.4f}, peak torque {new_env[:, 1].max():.1f} N·m, "
          f"rated power {np.max(new_env[:, 0] * new_env[:, 1]) / 1e3:.1f} kW")


if __name__ == "__main__":
    main()
