"""qsim.io.vehicle and qsim.io.schema: loading, derived figures and validation at the edge.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

import numpy as np
import pytest

import qsim
from builders import BEV_BASE, CONV_BASE, bev_file, conventional_file, merge, write_toml
from qsim.core.errors import VehicleError
from qsim.io.resources import bundled_names

VEHICLES = bundled_names("vehicles")


@pytest.mark.parametrize("name", VEHICLES)
def test_bundled_vehicles_load_with_their_test_mass(name):
    veh = qsim.load_vehicle(name)
    s = veh.spec
    assert veh.name == name and veh.powertrain == s.powertrain
    ch = s.chassis
    if ch.mass_kg is not None:
        pack = 0.0
        if s.battery is not None and s.battery.cell_mass_kg is not None:
            pack = s.battery.cell_mass_kg * s.battery.cells_series * s.battery.cells_parallel
        expected = ch.mass_kg + pack + ch.cargo_mass_kg + ch.driver_mass_kg
    else:  # EPA equivalent test weight
        expected = s.road_load.test_mass_kg + ch.cargo_mass_kg + ch.driver_mass_kg
    assert veh.test_mass_kg == pytest.approx(expected, rel=1e-14)


def test_compact_bev_derived_figures_by_hand():
    veh = qsim.load_vehicle("compact_bev")
    d, s = veh.derived, veh.spec
    # curb mass + EPA payload; the wheels' inertia and the rotor's through the final drive, over r²
    assert d["test_mass_kg"] == pytest.approx(s.chassis.mass_kg + s.chassis.driver_mass_kg + s.chassis.cargo_mass_kg)
    j = s.wheel.inertia_kgm2 + s.motor.inertia_kgm2 * s.final_drive.ratio**2
    assert d["rotating_mass_kg"] == pytest.approx(j / s.wheel.radius_m**2, rel=1e-12)
    # the AC75 map scaled to 80 kW (ADVISOR convention: the peak of T·ω at the envelope's points)
    env = veh.motor.max_torque
    assert float(np.max(env.x * env.y)) * veh.motor.torque_scale == pytest.approx(80e3, rel=1e-12)
    # between the points the torque is interpolated linearly, which lets T·ω bulge above the
    # points' peak in the constant-power region (by ~2 % for this map): within 3 %
    assert d["motor_peak_power_w"] == pytest.approx(80e3, rel=3e-2)
    # 96 s × 2 p Leaf cells (≈ 33 Ah each, ≈ 3.8 V): a ~24 kWh pack
    assert 20e3 * 3600 < d["battery_energy_j"] < 28e3 * 3600


def test_map_scaled_to_a_peak_torque():
    veh = qsim.load_vehicle("bolt_ev_coastdown")
    assert veh.derived["motor_peak_torque_nm"] == pytest.approx(360.0, rel=1e-12)


def test_payload_adds_to_every_test_mass(tmp_path):
    for name in ("compact_bev", "bolt_ev_coastdown"):
        base = qsim.load_vehicle(name).test_mass_kg
        heavier = qsim.load_vehicle(name, overrides={"chassis.cargo_mass_kg": 250.0}).test_mass_kg
        assert heavier == pytest.approx(base + 250.0)


def test_rotating_mass_per_gear_by_hand(tmp_path):
    path = conventional_file(tmp_path, {"gearbox.ratios": [3.5, 1.5], "wheel.inertia_kgm2": 2.0,
                                        "gearbox.inertia_kgm2": 0.02, "engine.inertia_kgm2": 0.15})
    veh = qsim.load_vehicle(path)
    i_fd, r = 4.0, 0.3
    expected = (2.0 + (0.02 + 0.15) * (i_fd * np.array([3.5, 1.5])) ** 2) / r**2
    np.testing.assert_allclose(veh.road.rotating_mass_kg, expected, rtol=1e-12)
    # an explicit equivalent mass replaces the wheel and driveline inertias; the engine's still counts
    veh = qsim.load_vehicle(path, overrides={"chassis.rotating_mass_kg": 40.0, "wheel.inertia_kgm2": 0.0,
                                             "gearbox.inertia_kgm2": 0.0})
    np.testing.assert_allclose(veh.road.rotating_mass_kg, 40.0 + 0.15 * (i_fd * np.array([3.5, 1.5])) ** 2 / r**2,
                               rtol=1e-12)


def test_map_paths_are_relative_to_the_vehicle_file(tmp_path, monkeypatch):
    path = bev_file(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert qsim.load_vehicle(str(path)).motor.loss_map.source == str(tmp_path / "flat_motor_eff.csv")


def test_overrides_reach_nested_keys_and_keep_the_file(tmp_path):
    path = bev_file(tmp_path)
    veh = qsim.load_vehicle(path, overrides={"road_load.drag_coefficient": 0.25, "chassis.driver_mass_kg": 80.0})
    assert veh.spec.road_load.drag_coefficient == 0.25
    assert veh.test_mass_kg == pytest.approx(1580.0)
    assert qsim.load_vehicle(path).spec.road_load.drag_coefficient == 0.3  # the file is unchanged
    with pytest.raises(VehicleError, match="is a value, not a table"):
        qsim.load_vehicle(path, overrides={"name.x": 1})


# ------------------------------------------------------------------------------------ validation


def _error(tmp_path, doc) -> VehicleError:
    bev_file(tmp_path)  # the data files
    path = write_toml(tmp_path / "bad.toml", doc)
    with pytest.raises(VehicleError) as exc:
        qsim.load_vehicle(path)
    assert exc.value.file == str(path)  # every message names the file
    return exc.value


@pytest.mark.parametrize("changes, what, fix", [
    ({"chassis.mass_kgg": 1.0}, "unknown key chassis.mass_kgg", "did you mean 'mass_kg'?"),
    ({"motor.efficency_map": "x"}, "unknown key motor.efficency_map", "did you mean 'efficiency_map'?"),
    ({"batery": {}}, "unknown key batery", "did you mean 'battery'?"),
    ({"wheel.radius_m": None}, "missing key wheel.radius_m", None),
    ({"chassis.mass_kg": "heavy"}, "chassis.mass_kg must be a number", None),
    ({"chassis.mass_kg": True}, "chassis.mass_kg: must be a number, not true", None),
    ({"chassis.mass_kg": -5.0}, "chassis.mass_kg must be > 0", None),
    ({"road_load.frontal_area_m2": 0.0}, "road_load.frontal_area_m2 must be > 0", None),
    ({"final_drive.ratio": 0.0}, "final_drive.ratio must be > 0", None),
    ({"final_drive.efficiency": 1.01}, "final_drive.efficiency must be <= 1", None),
    ({"battery.soc_min": 0.95, "battery.soc_max": 0.9}, "soc_min (0.95) must be below soc_max (0.9)", None),
    ({"battery": None}, "powertrain 'bev' needs a [battery] section", None),
    ({"motor.model": "magic"}, "motor.model", None),
    ({"schema_version": 0}, "schema_version 0 is older than this qsim's 1", "migration"),
    ({"schema_version": None}, "missing key schema_version", "schema_version = 1"),
])
def test_validation_errors_name_the_key_and_the_fix(tmp_path, changes, what, fix):
    err = _error(tmp_path, merge(BEV_BASE, changes))
    assert what in err.what
    if fix is not None:
        assert fix in err.fix


@pytest.mark.parametrize("changes, what", [
    ({"gearbox.ratios": [3.5, -1.0]}, "gearbox.ratios[1] must be > 0"),
    ({"gearbox.ratios": []}, "gearbox.ratios must not be empty"),
    ({"gearbox.efficiency": [0.97, 0.96]}, "efficiency has 2 values for 1 gears"),
    ({"gearbox.shift": "schedule"}, "shift = 'schedule' needs upshift_speeds_mps"),
    ({"motor": {"model": "loss_model", "k_copper_w_per_nm2": 0.01, "max_torque_nm": 100.0,
                "max_power_w": 1e4, "max_speed_radps": 500.0}}, "'conventional' has no [motor]; remove it or set powertrain = 'bev' or 'series_hev'"),
])
def test_conventional_validation(tmp_path, changes, what):
    conventional_file(tmp_path)
    path = write_toml(tmp_path / "bad.toml", merge(CONV_BASE, changes))
    with pytest.raises(VehicleError) as exc:
        qsim.load_vehicle(path)
    assert what in exc.value.what and exc.value.file == str(path)


def test_building_with_overrides_leaves_the_base_and_the_overrides_alone():
    # vehicle.copy_tree replaces copy.deepcopy for the parsed TOML: a built variant shares no table
    # or array with its base or with the caller's override values
    import copy

    from qsim.io.vehicle import copy_tree

    base = qsim.load_vehicle("midsize_conventional")
    before = copy.deepcopy(base.raw)
    ratios = [3.2, 1.9, 1.3, 1.0, 0.8]
    v = qsim.load_vehicle(base, {"gearbox.ratios": ratios, "chassis.mass_kg": 1400.0})
    assert v.raw["gearbox"]["ratios"] == ratios and v.raw["chassis"]["mass_kg"] == 1400.0
    v.raw["gearbox"]["ratios"].append(0.5)
    v.raw["chassis"]["mass_kg"] = 1.0
    assert ratios == [3.2, 1.9, 1.3, 1.0, 0.8] and base.raw == before
    tree = copy_tree(base.raw)
    assert tree == copy.deepcopy(base.raw) and tree is not base.raw and tree["gearbox"] is not base.raw["gearbox"]
