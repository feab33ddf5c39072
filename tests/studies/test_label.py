"""Label figures (qsim.studies.label): the equations against hand-computed values, and the wiring."""

from __future__ import annotations

import json
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.reg import label_command
from qsim.stages.charger import charger_params, recharge
from qsim.studies.label import city_adjusted_mpg, combined, highway_adjusted_mpg, label, mpg, mpge, wh_per_mi_from_mpge
from qsim.studies.phases import phase_summaries

DATA = Path(__file__).parent.parent / "data"
FLAT = str(DATA / "flat_bev.toml")


@click.group(cls=QsimGroup)
def cli():
    pass


cli.add_command(label_command)


def figures(doc) -> dict[str, float]:
    return {f["key"]: f["value"] for f in doc["figures"]}


# ------------------------------------------------------------------------------ equations by hand


def test_epa_derived_five_cycle_city():
    # 1.1805 / 30 = 0.03935; + 0.003259 = 0.042609; 1 / 0.042609 = 23.46922…
    assert city_adjusted_mpg(30.0) == pytest.approx(23.469220, abs=1e-6)


def test_epa_derived_five_cycle_highway():
    # 1.3466 / 40 = 0.033665; + 0.001376 = 0.035041; 1 / 0.035041 = 28.53800…
    assert highway_adjusted_mpg(40.0) == pytest.approx(28.537998, abs=1e-6)


def test_combined_55_45_harmonic():
    # 0.55 / 25 = 0.022; 0.45 / 35 = 0.0128571…; 1 / 0.0348571… = 28.68852…
    assert combined(25.0, 35.0) == pytest.approx(28.688525, abs=1e-6)
    assert combined(30.0, 30.0) == pytest.approx(30.0)


def test_units():
    # one mile on one US gallon; one mile on 33.705 kWh = one gallon of gasoline equivalent
    assert mpg(1609.344, 3.785411784) == pytest.approx(1.0, rel=1e-15)
    assert mpge(1609.344, 33.705 * 3.6e6) == pytest.approx(1.0, rel=1e-15)
    assert wh_per_mi_from_mpge(100.0) == pytest.approx(337.05)


# ------------------------------------------------------------------------------ fuel car


def test_conventional_label_reproduces_hand_calculation():
    doc = label("midsize_conventional")
    f = figures(doc)
    city_run = qsim.simulate("midsize_conventional", "udds").summary()
    hwy_run = qsim.simulate("midsize_conventional", "hwfet").summary()
    city = (city_run["distance_m"] / 1609.344) / (city_run["fuel_l"] / 3.785411784)
    hwy = (hwy_run["distance_m"] / 1609.344) / (hwy_run["fuel_l"] / 3.785411784)
    assert f["city_unadjusted_mpg"] == pytest.approx(city, rel=1e-12)
    assert f["highway_unadjusted_mpg"] == pytest.approx(hwy, rel=1e-12)
    assert f["city_adjusted_mpg"] == pytest.approx(1 / (0.003259 + 1.1805 / city), rel=1e-12)
    assert f["highway_adjusted_mpg"] == pytest.approx(1 / (0.001376 + 1.3466 / hwy), rel=1e-12)
    assert f["combined_unadjusted_mpg"] == pytest.approx(1 / (0.55 / city + 0.45 / hwy), rel=1e-12)
    ca, ha = f["city_adjusted_mpg"], f["highway_adjusted_mpg"]
    assert f["combined_adjusted_mpg"] == pytest.approx(1 / (0.55 / ca + 0.45 / ha), rel=1e-12)
    w = qsim.simulate("midsize_conventional", "wltc_class3b").summary()
    assert f["wltp_combined_l_per_100km"] == pytest.approx(w["fuel_l_per_100km"], rel=1e-12)
    assert doc["charger"] is None
    for fig in doc["figures"]:
        assert fig["method"] and fig["unit"] and fig["label"]


def test_ftp_bag_weighting_equals_udds_without_cold_start():
    """The method string claims FTP-75 bag weighting = UDDS here; check it with the bags."""
    bags = {p["phase"]: p for p in phase_summaries(qsim.simulate("midsize_conventional", "ftp75"))}
    b1, b2, b3 = bags["bag_1"], bags["bag_2"], bags["bag_3"]
    l_per_m = (0.43 * (b1["fuel_l"] + b2["fuel_l"]) / (b1["distance_m"] + b2["distance_m"])
               + 0.57 * (b3["fuel_l"] + b2["fuel_l"]) / (b3["distance_m"] + b2["distance_m"]))
    gal_per_mi = l_per_m * 1609.344 / 3.785411784
    ftp = 1.0 / gal_per_mi
    assert ftp == pytest.approx(figures(label("midsize_conventional"))["city_unadjusted_mpg"], rel=1e-9)


# ------------------------------------------------------------------------------ electric car


def test_ev_label_uses_wall_energy():
    veh = qsim.load_vehicle("compact_bev")
    f = figures(label(veh))
    s = qsim.simulate(veh, "udds", soc_init=veh.battery.soc_max).summary()
    rc = recharge(veh.battery, charger_params(veh), s["soc_end"], veh.battery.soc_max)
    miles = s["distance_m"] / 1609.344
    city = miles / (rc.ac_energy_j / 3.6e6 / 33.705)
    assert f["city_unadjusted_mpge"] == pytest.approx(city, rel=1e-12)
    assert f["city_unadjusted_wh_per_mi"] == pytest.approx(rc.ac_energy_j / 3600 / miles, rel=1e-12)
    assert f["city_adjusted_mpge"] == pytest.approx(0.7 * city, rel=1e-12)
    assert f["city_adjusted_kwh_per_100mi"] == pytest.approx(rc.ac_energy_j / 3.6e6 / miles * 100 / 0.7, rel=1e-12)
    assert f["city_battery_wh_per_mi"] == pytest.approx(s["battery_j"] / 3600 / miles, rel=1e-12)
    hwy = f["highway_unadjusted_mpge"]
    assert f["combined_unadjusted_mpge"] == pytest.approx(1 / (0.55 / city + 0.45 / hwy), rel=1e-12)
    # harmonic in MPGe = arithmetic in consumption
    assert f["combined_unadjusted_wh_per_mi"] == pytest.approx(
        0.55 * f["city_unadjusted_wh_per_mi"] + 0.45 * f["highway_unadjusted_wh_per_mi"], rel=1e-12)
    assert f["wltp_combined_wh_per_km"] > f["wltp_battery_wh_per_km"]  # charger and charging losses


def test_ev_label_charger_efficiency_option():
    a = figures(label(FLAT, charger_efficiency=0.9))
    b = figures(label(FLAT, charger_efficiency=0.6))
    assert b["city_unadjusted_mpge"] == pytest.approx(a["city_unadjusted_mpge"] * 0.6 / 0.9, rel=1e-12)
    assert b["city_battery_wh_per_mi"] == a["city_battery_wh_per_mi"]


# ------------------------------------------------------------------------------ CLI


def test_cli_label_json():
    res = CliRunner().invoke(cli, ["label", "compact_bev", "--format", "json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    keys = {f["key"] for f in doc["figures"]}
    assert {"city_adjusted_mpge", "highway_adjusted_wh_per_mi", "combined_adjusted_kwh_per_100mi",
            "wltp_combined_wh_per_km"} <= keys
    assert "[charger]" in doc["charger"]


def test_cli_label_table():
    res = CliRunner().invoke(cli, ["label", "midsize_conventional"], terminal_width=200)
    assert res.exit_code == 0, res.output
    assert "derived 5-cycle" in res.stdout and "mpg" in res.stdout


@pytest.mark.parametrize("args, needle", [
    (["label", "no_such_car"], "no such file or bundled vehicle"),
    (["label", "compact_bev", "--charger-efficiency", "0"], "charger efficiency must be in (0, 1]"),
    (["label", "midsize_conventional", "--charger-efficiency", "0.9"], "not charged from the wall"),
])
def test_cli_bad_inputs(args, needle):
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 1 and res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and needle in lines[0]
