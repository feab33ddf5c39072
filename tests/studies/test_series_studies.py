"""The documented series-hybrid studies (examples/) run and show what they claim."""

from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent.parent / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_battery_sizing_has_an_interior_optimum():
    rows = load("battery_sizing").study([10, 40, 160], ["udds"])
    f = {r["modules"]: r["udds_fuel_cs_l_per_100km"] for r in rows}
    # too small: the pack cannot take the braking energy; too large: its mass
    assert f[40] < f[10] and f[40] < f[160]
    peak = [r["udds_peak_battery_kw"] for r in rows]
    assert peak == sorted(peak)  # a bigger pack is used harder
    assert rows[0]["test_mass_kg"] < rows[-1]["test_mass_kg"]


def test_cycle_comparison_runs():
    res = load("cycle_comparison").compare(["udds", "us06"])
    assert res["us06"]["fuel_cs_corrected_l_per_100km"] > res["udds"]["fuel_cs_corrected_l_per_100km"]
    for s in res.values():
        assert set(s["loss_groups_j"]) >= {"road", "machines", "engine", "battery"}


def test_strategy_comparison_orders_the_strategies():
    res = load("strategy_comparison").compare("nycc")
    assert res["dp"]["gap_to_dp_pct"] == 0.0
    for s in ("thermostat", "power_follower", "ecms"):
        assert res[s]["gap_to_dp_pct"] >= -0.3, s  # the DP grid error, see tests/strategies/test_strategies.py
    rules = min(res["thermostat"]["gap_to_dp_pct"], res["power_follower"]["gap_to_dp_pct"])
    assert res["ecms"]["gap_to_dp_pct"] < rules
