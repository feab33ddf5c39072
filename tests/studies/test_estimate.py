"""Quick estimators (average operating point, label, regression) and the subsystem breakdown."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.real import estimate as estimate_cmd
from qsim.core.cycle import Cycle
from qsim.studies.estimate import (
    J_PER_KWH,
    average_operating_point,
    estimate,
    regression_notes,
    subsystem_breakdown,
    zhang_regression_kwh,
)


def test_regression_hand_computed():
    # 0.626 + 0.002·30 − 0.030·10 + 0.169·20 − 0.004·40 = 0.626 + 0.06 − 0.3 + 3.38 − 0.16 = 3.606 kWh
    assert zhang_regression_kwh(30.0, 10.0, 20.0, 40.0) == pytest.approx(3.606, abs=1e-12)
    assert zhang_regression_kwh(0.0, 0.0, 0.0, 0.0) == pytest.approx(0.626)


def test_regression_row_reproduces_its_inputs():
    out = estimate("compact_bev", "tsdc_trip_42648")
    veh = qsim.load_vehicle("compact_bev")
    s = qsim.simulate(veh, "tsdc_trip_42648").summary()
    km, h = s["distance_m"] / 1000.0, s["duration_s"] / 3600.0
    e_soc0 = veh.battery.stored_energy_j(0.0, s["soc_start"]) / J_PER_KWH
    by = {r["name"]: r for r in out["estimators"]}
    expected = 0.626 + 0.002 * e_soc0 - 0.030 * 20.0 + 0.169 * km - 0.004 * km / h  # 20 °C: no ambient given
    assert by["regression_zhang"]["energy_j"] / J_PER_KWH == pytest.approx(expected, rel=1e-12)
    assert by["label"]["energy_j"] == pytest.approx(220.0 * km * 3600.0)
    for r in out["estimators"]:
        assert r["difference_j"] == pytest.approx(r["energy_j"] - s["battery_j"])
        assert r["difference_pct"] == pytest.approx(100 * r["difference_j"] / s["battery_j"])


def test_regression_notes_where_it_does_not_apply():
    trike = qsim.load_vehicle("lev_trike")
    car = qsim.load_vehicle("compact_bev")
    assert any("passenger-car range" in n for n in regression_notes(trike, 20.0, 25.0, 0.5))
    assert regression_notes(car, 20.0, 40.0, 3.0) == []
    assert any("A/C" in n for n in regression_notes(car, 35.0, 40.0, 3.0))
    assert any("frost" in n for n in regression_notes(car, -10.0, 40.0, 3.0))
    assert any("motorway" in n for n in regression_notes(car, 20.0, 100.0, 3.0))
    assert any("non-physical" in n for n in regression_notes(car, 20.0, 40.0, -0.1))


def test_ambient_from_the_trip_column():
    t = np.arange(0.0, 601.0)
    v = np.where((t > 10) & (t < 590), 12.0, 0.0)
    cyc = Cycle(name="cold", time_s=t, speed_mps=v, extra={"ambient_temp_c": np.full(t.size, -5.0)})
    out = estimate("compact_bev", cyc)
    note = next(r["note"] for r in out["estimators"] if r["name"] == "regression_zhang")
    assert "T_amb -5.0 °C" in note and "frost" in note


def test_average_operating_point_exact_at_constant_speed():
    """At constant speed on a flat road the average point is the operating point: the estimate differs
    from the simulation only by the start/stop ramps (a few % here)."""
    t = np.arange(0.0, 1201.0)
    v = np.clip(np.minimum(t, 1200.0 - t) * 2.0, 0.0, 20.0)  # ramps of 10 s at 2 m/s²
    res = qsim.simulate("compact_bev", Cycle(name="const", time_s=t, speed_mps=v))
    aop = average_operating_point(res)
    assert aop["v_trac_mps"] == pytest.approx(20.0, rel=0.02)
    assert aop["energy_with_recuperation_j"] == pytest.approx(res.summary()["battery_j"], rel=0.02)


def test_breakdown_adds_up_and_names_subsystems():
    veh = qsim.load_vehicle("compact_bev", {"auxiliaries.hvac.ambient_temp_c": 0.0,
                                            "auxiliaries.lighting.headlights_on": True,
                                            "auxiliaries.other.power_w": 40.0})
    res = qsim.simulate(veh, "udds")
    b = subsystem_breakdown(res)
    names = [r["name"] for r in b["lines"]]
    assert names == ["propulsion", "accessories", "hvac", "lighting", "other_loads", "battery_losses"]
    assert sum(r["energy_j"] for r in b["lines"]) == pytest.approx(b["total_j"], rel=1e-9)
    assert sum(r["share"] for r in b["lines"]) == pytest.approx(1.0, rel=1e-9)
    by = {r["name"]: r for r in b["lines"]}
    assert by["hvac"]["energy_j"] == pytest.approx(res.losses()["hvac"])


def test_breakdown_conventional():
    veh = qsim.load_vehicle("midsize_conventional", {"auxiliaries.hvac.heating": "waste_heat",
                                                     "auxiliaries.hvac.ambient_temp_c": 0.0})
    b = subsystem_breakdown(qsim.simulate(veh, "udds"))
    assert b["basis"] == "fuel"
    assert sum(r["energy_j"] for r in b["lines"]) == pytest.approx(b["total_j"], rel=1e-9)
    hv = next(r for r in b["lines"] if r["name"] == "hvac")
    assert hv["shaft_j"] == pytest.approx(hv["electric_j"] / veh.accessories.alternator_efficiency)


def test_conventional_estimate_has_no_label_or_regression():
    out = estimate("midsize_conventional", "udds")
    by = {r["name"]: r for r in out["estimators"]}
    assert by["label"]["energy_j"] is None and by["regression_zhang"]["energy_j"] is None
    assert abs(by["average_operating_point"]["difference_pct"]) < 30.0


def test_cli_estimate():
    g = QsimGroup()
    g.add_command(estimate_cmd)
    r = CliRunner().invoke(g, ["estimate", "compact_bev", "tsdc_trip_42648", "--format", "json", "--wh-per-km", "180"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert [x["name"] for x in out["estimators"]] == ["average_operating_point", "average_operating_point_recuperation",
                                                     "label", "regression_zhang"]
    assert out["estimators"][2]["wh_per_km"] == pytest.approx(180.0)
    r = CliRunner().invoke(g, ["estimate", "compact_bev", "tsdc_trip_42648"])
    assert r.exit_code == 0 and "regression zhang" in r.output and "propulsion" in r.output
    r = CliRunner().invoke(g, ["estimate", "compact_bev", "tsdc_trip_42648", "--wh-per-km", "0"])
    assert r.exit_code == 1 and r.output.startswith("Error: label consumption must be > 0")
