"""A run's headline figures as (label, text) rows, shared by the terminal table and the HTML report."""

from __future__ import annotations

from typing import Any

from qsim.core.units import J_PER_KWH
from qsim.powertrains import registry


def kwh(j: float) -> str:
    """Energy in kWh with three decimals, without a "-0.000" for round-off."""
    value = j / J_PER_KWH
    return f"{0.0 if abs(value) < 5e-4 else value:,.3f}"


def energy_text(j: float) -> str:
    """kWh with three decimals; below 0.01 kWh in Wh, so a small flow never reads 0.000."""
    if abs(j) < 0.01 * J_PER_KWH:
        return f"{j / 3600.0:.3g} Wh"
    return f"{kwh(j)} kWh"


def _stored_row(s: dict[str, Any]) -> list[tuple[str, str]]:
    """The stored-energy change (the breakdown's battery source): the electrochemical energy plus the
    Coulombic loss, said so, so that two battery figures a few Wh apart are not a puzzle."""
    stored = s.get("sources_j", {}).get("battery_stored")
    coulombic = s.get("losses_j", {}).get("battery_coulombic", 0.0)
    if stored is None or not coulombic:
        return []
    return [("battery stored energy", f"{kwh(stored)} kWh  (+{kwh(coulombic)} kWh Coulombic loss)")]


def key_figures(s: dict[str, Any]) -> list[tuple[str, str]]:
    """The summary's headline numbers as (label, formatted value) rows."""
    km = s["distance_m"] / 1000.0
    rows = [("duration", f"{s['duration_s']:.0f} s"), ("distance", f"{km:.3f} km"),
            ("test mass", f"{s['test_mass_kg']:.0f} kg")]
    pt = registry.declared(s["powertrain"])
    if (pt is not None and pt.fuelled) or s["fuel_j"] > 0:
        rows += [("fuel", (f"{s['fuel_l']:.3f} L  ({s['fuel_l_per_100km']:.2f} L/100 km, "
                   f"{s['co2_g_per_km']:.0f} g CO2/km)")), ("fuel energy (LHV)", f"{kwh(s['fuel_j'])} kWh")]
    if s.get("soc_start") is not None:
        rows += [("battery energy (electrochemical)", (f"{kwh(s['battery_j'])} kWh  "
                   f"({s['electric_wh_per_km']:.1f} Wh/km)")),
                 ("battery energy (terminals)", f"{kwh(s['battery_terminal_j'])} kWh"),
                 *_stored_row(s),
                 ("SOC", f"{s['soc_start']:.4f} → {s['soc_end']:.4f}")]
    if s.get("regen_j"):
        rows.append(("regenerated (machine shaft)", f"{kwh(s['regen_j'])} kWh"))
    if s.get("strategy") and pt is not None and pt.strategies:
        eq = f", s = {s['equivalence_factor']:.3f}" if s.get("equivalence_factor") is not None else ""
        rows += [("strategy", f"{s['strategy']}{eq}"),
                 ("engine", f"{s['engine_starts']} starts, on for {s['engine_on_s']:.0f} s"),
                 ("genset mean efficiency", f"{100 * s['genset_mean_efficiency']:.1f} %"),
                 ("fuel, charge-sustaining corr.", (f"{s['fuel_cs_corrected_l_per_100km']:.3f} L/100 km  "
                   f"(ΔSOC {s['delta_soc']:+.4f})"))]
        if s.get("dp_gap_pct") is not None:
            rows.append(("vs dynamic-programming optimum", (f"{s['dp_fuel_cs_corrected_l_per_100km']:.3f} "
                          f"L/100 km  (gap {s['dp_gap_pct']:+.2f} %)")))
    miss = s["trace_miss_s"]
    worst = s.get("trace_miss_worst_shortfall_w")  # (None when the followed trace has no shortfall left)
    at = s.get("trace_miss_worst_time_s")
    limit = s.get("trace_miss_limit") or "the limits"
    if miss == 0:
        rows.append(("trace miss", "none"))
    elif worst is None or at is None:
        rows.append(("trace miss", f"{miss:.0f} s, limited by {limit}"))
    elif worst >= 50.0:  # (shown to 0.1 kW)
        rows.append(("trace miss", f"{miss:.0f} s, limited by {limit}, worst shortfall {worst / 1000:.1f} kW at t = {at:.0f} s"))
    else:  # a speed limit: no power shortfall to rank the misses by
        rows.append(("trace miss", f"{miss:.0f} s, limited by {limit}, first at t = {at:.0f} s"))
    if "distance_lost_m" in s:
        rows.append(("followed trace", f"{s['distance_lost_m']:.1f} m and {s['time_lost_s']:.1f} s lost"))
    return rows
