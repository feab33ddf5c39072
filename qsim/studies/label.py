"""Fuel-economy and energy-consumption labels: US city / highway / combined and WLTP combined.

Runs (hot start; qsim has no thermal or cold-start model): UDDS for city, HWFET for highway and
WLTC class 3b for WLTP. Electric vehicles start each run full (``battery.soc_max``) and are then
recharged to full through the charger (:mod:`qsim.stages.charger`); their label figures use that **wall
(AC) energy**, as the EPA does (SAE J1634 measures the AC recharge energy), with the battery's
electrochemical energy per distance given beside it.

Equations (US units: 1 mi = 1609.344 m, 1 US gal = 3.785411784 L):

* unadjusted fuel economy ``mpg = miles / gallons`` of the run's fuel volume. The FTP-75's
  bag-weighted value ``1 / (0.43·F₁₂/D₁₂ + 0.57·F₃₂/D₃₂)`` equals the UDDS value here, because bag
  3 repeats bag 1's trace and, without a cold-start model, its fuel too;
* adjusted (label) fuel economy, EPA's derived 5-cycle equations (40 CFR 600.210):
  ``city = 1 / (0.003259 + 1.1805 / FTP mpg)``, ``highway = 1 / (0.001376 + 1.3466 / HWFET mpg)``;
* combined: 55 % city, 45 % highway, harmonic in fuel economy (i.e. arithmetic in fuel per mile),
  ``1 / (0.55/city + 0.45/highway)`` — for mpg and MPGe alike;
* electricity: ``MPGe = miles / (kWh / 33.705)`` (33.705 kWh per gallon of gasoline equivalent),
  ``Wh/mi`` and ``kWh/100 mi`` of wall energy; adjusted = unadjusted MPGe × 0.7 (consumption ÷ 0.7),
  the EPA's factor for electric vehicles;
* WLTP combined: consumption over the whole WLTC class 3b, Wh/km of wall energy (electric; UN GTR
  15 defines EC_AC from the recharge energy too, over a full depletion test — here one cycle and
  its recharge) or L/100 km and g CO2/km (fuel).

Vehicles with an engine and a battery (hybrids, not charged from the wall) get the fuel figures;
a run whose battery net energy change exceeds 1 % of its fuel energy is flagged (SAE J1711's
tolerance for uncorrected charge-sustaining results; qsim does not SOC-correct).

Each figure carries a ``method`` string saying which run and equation produced it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from qsim.core.errors import OptionError
from qsim.core.simulation import simulate
from qsim.io.vehicle import Vehicle, load_vehicle
from qsim.powertrains import registry
from qsim.stages.charger import charger_params, recharge

M_PER_MI = 1609.344
L_PER_GAL = 3.785411784
KWH_PER_GAL = 33.705  # EPA gasoline gallon equivalent
J_PER_KWH = 3.6e6
CITY_SHARE = 0.55
EV_ADJUSTMENT = 0.7
CITY_CYCLE, HIGHWAY_CYCLE, WLTP_CYCLE = "udds", "hwfet", "wltc_class3b"
NEC_TOLERANCE = 0.01  # hybrids: |battery net energy change| / fuel energy accepted without correction


# ------------------------------------------------------------------------------------ equations


def mpg(distance_m: float, fuel_l: float) -> float:
    """Miles per US gallon."""
    return (distance_m / M_PER_MI) / (fuel_l / L_PER_GAL)


def mpge(distance_m: float, energy_j: float) -> float:
    """Miles per gallon of gasoline equivalent (33.705 kWh)."""
    return (distance_m / M_PER_MI) / (energy_j / J_PER_KWH / KWH_PER_GAL)


def city_adjusted_mpg(ftp_mpg: float) -> float:
    """EPA derived 5-cycle city: ``1 / (0.003259 + 1.1805 / FTP mpg)``."""
    return 1.0 / (0.003259 + 1.1805 / ftp_mpg)


def highway_adjusted_mpg(hwfet_mpg: float) -> float:
    """EPA derived 5-cycle highway: ``1 / (0.001376 + 1.3466 / HWFET mpg)``."""
    return 1.0 / (0.001376 + 1.3466 / hwfet_mpg)


def combined(city: float, highway: float, city_share: float = CITY_SHARE) -> float:
    """55/45 harmonic combination of two fuel economies (mpg or MPGe)."""
    return 1.0 / (city_share / city + (1.0 - city_share) / highway)


def wh_per_mi_from_mpge(value: float) -> float:
    return KWH_PER_GAL * 1000.0 / value


# ------------------------------------------------------------------------------------ label


@dataclass(frozen=True)
class Figure:
    key: str
    label: str
    value: float
    unit: str
    method: str


def _check(s: dict[str, Any], warnings: list[str]) -> None:
    if s["trace_miss_s"] > 0:
        warnings.append(f"{s['vehicle']} misses the {s['cycle']} trace for {s['trace_miss_s']:.0f} s "
                        f"(limited by {s['trace_miss_limit']}); the figure is for the prescribed trace")


def _fuel_figures(veh: Vehicle, warnings: list[str]) -> tuple[list[Figure], dict[str, Any]]:
    runs = {}
    for cyc in (CITY_CYCLE, HIGHWAY_CYCLE, WLTP_CYCLE):
        s = simulate(veh, cyc).summary()
        _check(s, warnings)
        if s["soc_start"] is not None and s["fuel_j"] > 0:  # a hybrid: is the run charge-sustaining?
            nec = s["battery_j"] / s["fuel_j"]
            if abs(nec) > NEC_TOLERANCE:
                warnings.append(f"{cyc}: the battery's net energy change is {100 * nec:+.2f} % of the fuel "
                                f"energy (SAE J1711 accepts ±{100 * NEC_TOLERANCE:g} % uncorrected); the "
                                "figure is not SOC-corrected")
        runs[cyc] = {"distance_m": s["distance_m"], "fuel_l": s["fuel_l"], "fuel_g": s["fuel_g"],
                     "co2_g_per_km": s["co2_g_per_km"], "fuel_l_per_100km": s["fuel_l_per_100km"],
                     "trace_miss_s": s["trace_miss_s"]}
    city = mpg(runs[CITY_CYCLE]["distance_m"], runs[CITY_CYCLE]["fuel_l"])
    hwy = mpg(runs[HIGHWAY_CYCLE]["distance_m"], runs[HIGHWAY_CYCLE]["fuel_l"])
    city_a, hwy_a = city_adjusted_mpg(city), highway_adjusted_mpg(hwy)
    mpg_m = "miles / US gallons of fuel (3.785411784 L/gal)"
    comb_m = "55 % city / 45 % highway, harmonic: 1 / (0.55/city + 0.45/highway)"
    w = runs[WLTP_CYCLE]
    figs = [
        Figure("city_unadjusted_mpg", "US city, unadjusted", city, "mpg",
               f"UDDS run, {mpg_m}; equals the FTP-75 bag-weighted value (no cold-start model)"),
        Figure("highway_unadjusted_mpg", "US highway, unadjusted", hwy, "mpg", f"HWFET run, {mpg_m}"),
        Figure("combined_unadjusted_mpg", "US combined, unadjusted", combined(city, hwy), "mpg", comb_m),
        Figure("city_adjusted_mpg", "US city, label (adjusted)", city_a, "mpg",
               "EPA derived 5-cycle: 1 / (0.003259 + 1.1805 / unadjusted city mpg)"),
        Figure("highway_adjusted_mpg", "US highway, label (adjusted)", hwy_a, "mpg",
               "EPA derived 5-cycle: 1 / (0.001376 + 1.3466 / unadjusted highway mpg)"),
        Figure("combined_adjusted_mpg", "US combined, label (adjusted)", combined(city_a, hwy_a), "mpg",
               f"{comb_m}, of the adjusted values"),
        Figure("wltp_combined_l_per_100km", "WLTP combined", w["fuel_l_per_100km"], "L/100 km",
               "WLTC class 3b run (hot start): fuel volume / distance"),
        Figure("wltp_combined_co2_g_per_km", "WLTP combined CO2", w["co2_g_per_km"], "g/km",
               "WLTC class 3b run (hot start): CO2 from the fuel's carbon / distance"),
    ]
    return figs, runs


def _ev_run(veh: Vehicle, cyc: str, charger, warnings: list[str]) -> dict[str, Any]:
    soc_full = float(veh.battery.soc_max)
    s = simulate(veh, cyc, soc_init=soc_full).summary()
    _check(s, warnings)
    rc = recharge(veh.battery, charger, s["soc_end"], soc_full)
    return {"distance_m": s["distance_m"], "battery_j": s["battery_j"], "battery_terminal_j": s["battery_terminal_j"],
            "soc_start": s["soc_start"], "soc_end": s["soc_end"], "recharge_dc_j": rc.dc_energy_j,
            "wall_energy_j": rc.ac_energy_j, "trace_miss_s": s["trace_miss_s"]}


def _ev_figures(veh: Vehicle, charger, warnings: list[str]) -> tuple[list[Figure], dict[str, Any]]:
    runs = {cyc: _ev_run(veh, cyc, charger, warnings) for cyc in (CITY_CYCLE, HIGHWAY_CYCLE, WLTP_CYCLE)}
    wall = "wall (AC) energy to recharge to full through the charger after the run"
    figs: list[Figure] = []
    values = {}
    for key, cyc, name in (("city", CITY_CYCLE, "UDDS"), ("highway", HIGHWAY_CYCLE, "HWFET")):
        r = runs[cyc]
        values[key] = mpge(r["distance_m"], r["wall_energy_j"])
        figs.append(Figure(f"{key}_battery_wh_per_mi", f"US {key}, battery", r["battery_j"] / 3600.0 /
                           (r["distance_m"] / M_PER_MI), "Wh/mi",
                           f"{name} run from full charge: electrochemical battery energy / miles (no charger)"))
        for adj, factor, how in (("unadjusted", 1.0, f"{name} run from full charge, {wall}"),
                                 ("adjusted", EV_ADJUSTMENT, (f"unadjusted × {EV_ADJUSTMENT} (EPA factor for "
                                                              "electric vehicles)"))):
            figs.extend(_ev_triplet(f"{key}_{adj}", f"US {key}, {'label (adjusted)' if factor < 1 else adj}",
                                    values[key] * factor, how))
    comb_m = "55 % city / 45 % highway, harmonic in MPGe (arithmetic in Wh/mi)"
    comb = combined(values["city"], values["highway"])
    figs.extend(_ev_triplet("combined_unadjusted", "US combined, unadjusted", comb, comb_m))
    figs.extend(_ev_triplet("combined_adjusted", "US combined, label (adjusted)", comb * EV_ADJUSTMENT,
                            f"{comb_m}, × {EV_ADJUSTMENT}"))
    w = runs[WLTP_CYCLE]
    km = w["distance_m"] / 1000.0
    figs += [
        Figure("wltp_combined_wh_per_km", "WLTP combined", w["wall_energy_j"] / 3600.0 / km, "Wh/km",
               f"WLTC class 3b run from full charge, {wall} / distance"),
        Figure("wltp_combined_kwh_per_100km", "WLTP combined", w["wall_energy_j"] / J_PER_KWH / km * 100.0,
               "kWh/100 km", "the same, per 100 km"),
        Figure("wltp_battery_wh_per_km", "WLTP combined, battery", w["battery_j"] / 3600.0 / km, "Wh/km",
               "WLTC class 3b run from full charge: electrochemical battery energy / distance (no charger)"),
    ]
    return figs, runs


def _ev_triplet(key: str, label: str, value_mpge: float, method: str) -> list[Figure]:
    wh_mi = wh_per_mi_from_mpge(value_mpge)
    return [Figure(f"{key}_mpge", label, value_mpge, "MPGe", f"{method}; MPGe = miles / (kWh / 33.705)"),
            Figure(f"{key}_wh_per_mi", label, wh_mi, "Wh/mi", f"{method}; 33705 / MPGe"),
            Figure(f"{key}_kwh_per_100mi", label, wh_mi / 10.0, "kWh/100 mi", f"{method}; Wh/mi / 10")]


def label(vehicle: Vehicle | str, charger_efficiency: float | None = None) -> dict[str, Any]:
    """Label figures of ``vehicle`` (see the module docstring) as a JSON-ready dict."""
    veh = load_vehicle(vehicle)
    warnings: list[str] = []
    charger = None
    if registry.of(veh).battery_only and veh.battery is not None:
        charger = charger_params(veh, charger_efficiency)
        figs, runs = _ev_figures(veh, charger, warnings)
    elif veh.engine is not None:
        if charger_efficiency is not None:
            raise OptionError(f"a charger efficiency was given for '{veh.name}', which is not charged from the "
                              "wall", fix="leave --charger-efficiency out")
        figs, runs = _fuel_figures(veh, warnings)
    else:
        raise OptionError(f"no label method for powertrain '{veh.powertrain}'",
                          fix="labels cover battery-electric vehicles and vehicles with an engine")
    return {"vehicle": veh.name, "vehicle_source": veh.source, "powertrain": veh.powertrain,
            "charger": charger.describe() if charger is not None else None,
            "figures": [asdict(f) for f in figs], "runs": runs, "warnings": warnings}
