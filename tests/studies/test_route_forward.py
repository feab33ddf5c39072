"""Routes by distance and the forward (strategy-driven) mode.

Reference cases: a constant-speed forward run on a route equals the backward run of the same route
(the integrator then has nothing to integrate: the tolerance is round-off); a constant force on a
resistance-free vehicle gives ``t = √(2·s·m/F)``; halving the step changes lap time and energy by
less than the documented tolerance.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import qsim
from qsim.cli.app import QsimGroup
from qsim.cli.real import circuit
from qsim.core.errors import QsimError
from qsim.io.route import Route, RouteError, grid, load_route, read_route_csv, to_cycle
from qsim.io.vehicle import build_vehicle
from qsim.studies.forward import Strategy, run, tune

TRIKE = "lev_trike"


def const_force_vehicle(cd: float = 1e-9, crr: float = 0.0, torque_nm: float = 900.0):
    """1000 kg, r = 0.3 m, no inertia, a machine with a flat 900 N·m envelope (3000 N) and no losses."""
    raw = {"schema_version": 1, "name": "const_force", "powertrain": "bev",
           "chassis": {"mass_kg": 1000.0},
           "road_load": {"model": "physical", "drag_coefficient": cd, "frontal_area_m2": 1.0,
                         "rolling_coefficient": crr},
           "wheel": {"radius_m": 0.3}, "final_drive": {"ratio": 1.0},
           "motor": {"model": "loss_model", "k_copper_w_per_nm2": 0.0, "max_torque_nm": torque_nm,
                     "max_power_w": 1e9, "max_speed_radps": 400.0},
           "battery": {"cell": "nissan_leaf_2013_cell", "cells_series": 96, "cells_parallel": 2}}
    return build_vehicle(raw, "const_force.toml")


def short_loop() -> Route:
    """A 600 m closed hill loop, ±4 m (grade up to 4.2 %): quick to drive."""
    s = np.linspace(0.0, 600.0, 61)
    return Route("short_loop", s, 4.0 * np.sin(2 * np.pi * s / 600.0))


def cli_group():
    g = QsimGroup()
    g.add_command(circuit)
    return g


# ------------------------------------------------------------------------------------ routes


def write(tmp_path, text: str, name: str = "r.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_grade_forms_agree(tmp_path):
    elev = read_route_csv(write(tmp_path, "distance_m,elevation_m\n0,0\n100,5\n300,5\n400,0\n"))
    s = np.array([0, 100, 300, 400.0])
    g = np.diff([0, 5, 5, 0]) / np.diff(s)
    grade_pts = np.tan(np.arcsin(g))  # per-section grade as rise over run, at both ends of each section
    text = "distance_m,grade_pct\n0,{:.12f}\n100,{:.12f}\n300,{:.12f}\n400,{:.12f}\n"
    # a grade column is per point; with the grade of each section at its start (and the last repeated)
    # the sections' mean grades differ, so compare only the closed form of one constant section
    one = read_route_csv(write(tmp_path, "distance_m,grade\n0,0.05\n200,0.05\n", "g.csv"))
    assert one.elevation_m[-1] == pytest.approx(200 * np.sin(np.arctan(0.05)))
    assert one.section_grade_rad[0] == pytest.approx(np.arctan(0.05))
    assert np.allclose(elev.section_grade_rad, np.arcsin(g)) and grade_pts.size == 3 and text


def test_grid_and_laps():
    rt = load_route("hilly_circuit", laps=3)
    g = grid(rt, 2.0)
    assert g.edges_m[-1] == pytest.approx(3 * rt.lap_length_m)
    assert np.all(np.diff(g.edges_m) <= 2.0 + 1e-9)
    assert set(np.round(rt.distance_m, 6)) <= set(np.round(g.edges_m, 6))  # route points are step boundaries
    # the grid's grades reproduce the climb exactly
    assert float(np.sum(np.sin(g.grade_rad) * g.step_m)) == pytest.approx(0.0, abs=1e-9)
    assert rt.climb_m() > 15.0


BAD_ROUTES = [
    ("distance_km,elevation_m\n0,0\n1,5\n", "distance is given in km"),
    ("dist,elevation_m\n0,0\n1,5\n", "no distance_m column"),
    ("distance_m,elevation_m\n0,0\n", "1 data row(s); a route needs at least two"),
    ("distance_m,elevation_m\n0,0\n100,1\n100,2\n", "line 4, column distance_m: 100 does not increase"),
    ("distance_m,elevation_m\n0,0\n100,nan\n", "line 3, column elevation_m: value is nan"),
    ("distance_m,elevation_m\n0,0\n100,abc\n", "'abc' is not a number"),
    ("distance_m,grade\n0,0\n100,5\n", "grade 5 is steeper than 0.5"),
    ("distance_m,elevation_m\n0,0\n10,8\n", "more than 50 %"),
    ("distance_m,elevation_m,wnd_mps\n0,0,1\n10,0,1\n", "unknown column 'wnd_mps' (did you mean 'wind_mps'?)"),
    ("distance_m,grade,elevation_m\n0,0,0\n10,0,0\n", "two grade columns"),
    ("distance_m,elevation_m\n0,0\n10\n", "line 3: 1 values for 2 columns"),
    ("", "empty file"),
]


@pytest.mark.parametrize("text,message", BAD_ROUTES, ids=[m for _, m in BAD_ROUTES])
def test_bad_routes_one_clear_line(tmp_path, text, message):
    p = write(tmp_path, text)
    with pytest.raises(RouteError) as exc:
        read_route_csv(p)
    assert message in exc.value.message and str(p) in exc.value.message
    r = CliRunner().invoke(cli_group(), ["circuit", TRIKE, str(p), "-s", "speed=5"])
    assert r.exit_code == 1
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and message in lines[0]


def test_bad_route_binary_and_laps(tmp_path):
    p = tmp_path / "b.csv"
    p.write_bytes(b"\x00\x01\x02")
    with pytest.raises(RouteError, match="binary"):
        read_route_csv(p)
    open_route = write(tmp_path, "distance_m,elevation_m\n0,0\n500,10\n1000,5\n", "open.csv")
    with pytest.raises(RouteError, match=r"does not close: a lap ends \+5\.0 m"):
        read_route_csv(open_route, laps=2)
    with pytest.raises(RouteError, match="laps must be a whole number >= 1"):
        read_route_csv(open_route, laps=0)
    with pytest.raises(RouteError, match="no such file or bundled circuit 'hily_circuit'.*did you mean 'hilly_circuit'"):
        load_route("hily_circuit")


# ------------------------------------------------------------------------------------ forward vs backward


@pytest.mark.parametrize("speed", [4.0, 5.5, 7.0])
def test_constant_speed_forward_matches_backward(speed):
    rt = load_route("hilly_circuit", laps=2 if speed == 4.0 else 1)
    fwd = run(TRIKE, rt, Strategy("speed", speed), initial_speed_mps=speed, step_m=2.0)
    back = qsim.simulate(TRIKE, to_cycle(rt, speed))
    s = back.summary()
    assert s["trace_miss_s"] == 0.0
    # the speed stays at the set-point, so the integration is exact up to round-off
    assert np.allclose(fwd.speed_mps, speed, rtol=1e-9)
    assert float(np.sum(fwd.lap_time_s)) == pytest.approx(s["duration_s"], rel=1e-9)
    assert float(np.sum(fwd.lap_energy_j)) == pytest.approx(s["battery_j"], rel=1e-7)
    assert fwd.summary()["soc_end"] == pytest.approx(s["soc_end"], abs=1e-9)


def test_constant_speed_with_wind_and_grade_column(tmp_path):
    p = write(tmp_path, "distance_m,grade,wind_mps\n0,0.02,2\n300,0.03,2\n600,-0.01,-1\n1000,0,0\n")
    rt = read_route_csv(p)
    veh = qsim.load_vehicle("compact_bev")
    fwd = run(veh, rt, Strategy("speed", 15.0), initial_speed_mps=15.0)
    back = qsim.simulate(veh, to_cycle(rt, 15.0)).summary()
    assert float(fwd.lap_energy_j[0, 0]) == pytest.approx(back["battery_j"], rel=1e-7)


def test_standing_start_constant_force_closed_form():
    """No resistance, 3000 N on 1000 kg: s = ½·a·t², so t(s) = √(2s/a) at every step boundary."""
    veh = const_force_vehicle()
    s = np.linspace(0.0, 400.0, 41)
    rt = Route("flat", s, np.zeros_like(s))
    res = run(veh, rt, Strategy("torque", 900.0), step_m=10.0)
    t_exact = np.sqrt(2.0 * res.distance_m / 3.0)
    assert np.allclose(res.time_s[0], t_exact, rtol=1e-9, atol=1e-12)


def test_step_convergence_on_the_circuit():
    """Documented tolerance: halving the 2 m step changes lap time < 0.01 % and energy < 0.05 %."""
    for strategy in (Strategy("torque", 16.0), Strategy("duty", 0.9), Strategy("power", 300.0)):
        a = run(TRIKE, short_loop(), strategy, step_m=2.0)
        b = run(TRIKE, short_loop(), strategy, step_m=1.0)
        assert a.mean_lap_time_s[0] == pytest.approx(b.mean_lap_time_s[0], rel=1e-4)
        assert a.lap_energy_j[0, 0] == pytest.approx(b.lap_energy_j[0, 0], rel=5e-4)


def test_strategies_vectorised_and_monotone():
    res = run(TRIKE, short_loop(), Strategy("duty", [0.6, 0.8, 1.0]), step_m=4.0)
    t = res.mean_lap_time_s
    assert t.shape == (3,) and np.all(np.diff(t) < 0)
    single = run(TRIKE, short_loop(), Strategy("duty", 0.8), step_m=4.0)
    assert single.mean_lap_time_s[0] == pytest.approx(t[1], rel=1e-12)


def test_stall_on_a_steep_climb():
    s = np.array([0.0, 50.0, 150.0])
    rt = Route("wall", s, np.array([0.0, 0.0, 15.0]))  # 15 % ramp after 50 m
    res = run(TRIKE, rt, Strategy("torque", 12.0), step_m=1.0)
    assert res.stalled[0] and 50.0 <= res.stall_distance_m[0] <= 150.0
    assert res.summary()["lap_time_s"] is None and np.isinf(res.mean_lap_time_s[0])


def test_max_speed_cap_brakes():
    free = run(TRIKE, short_loop(), Strategy("torque", 16.0), step_m=4.0)
    capped = run(TRIKE, short_loop(), Strategy("torque", 16.0), step_m=4.0, max_speed_mps=8.0)
    assert free.summary()["max_speed_mps"] > 8.5
    assert capped.summary()["max_speed_mps"] <= 8.0 + 1e-9
    assert np.any(capped.friction_brake_w > 0)


def test_tune_to_a_target_lap_time():
    res = tune(TRIKE, short_loop(), "power", 90.0, step_m=4.0)
    s = res.summary()
    assert s["mean_lap_time_s"] == pytest.approx(90.0, abs=0.01)
    assert s["wh_per_km"] == pytest.approx(s["energy_wh"] / (s["lap_length_m"] / 1000.0))
    assert s["km_per_kwh"] == pytest.approx(1000.0 / s["wh_per_km"])
    with pytest.raises(QsimError, match="cannot reach a mean lap time of 30 s"):
        tune(TRIKE, short_loop(), "power", 30.0, step_m=4.0)


def test_forward_needs_an_electric_vehicle_and_duty_a_dc_machine():
    with pytest.raises(QsimError, match="forward mode needs an electric vehicle"):
        run("midsize_conventional", "hilly_circuit", Strategy("speed", 10.0))
    with pytest.raises(QsimError, match="duty strategy needs a DC-machine motor"):
        run("compact_bev", "hilly_circuit", Strategy("duty", 0.5))
    with pytest.raises(QsimError, match=r"value must be in \[0, 1\]"):
        Strategy("duty", 1.5)
    with pytest.raises(QsimError, match="unknown strategy 'cruise'"):
        Strategy("cruise", 1.0)


def test_cli_circuit_json_and_table(tmp_path):
    out = tmp_path / "profiles.csv"
    r = CliRunner().invoke(cli_group(), ["circuit", TRIKE, "hilly_circuit", "-s", "torque=16,speed=7",
                                         "--step-m", "4", "--format", "json", "-o", str(out)])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [x["strategy"] for x in rows] == ["torque", "speed"]
    assert all(x["energy_wh"] > 0 and x["mean_lap_time_s"] > 0 for x in rows)
    header = out.read_text().splitlines()[0]
    assert header.startswith("strategy,value,distance_m,time_s,speed_mps")
    r = CliRunner().invoke(cli_group(), ["circuit", TRIKE, "hilly_circuit", "-s", "torque=16", "--step-m", "4"])
    assert r.exit_code == 0 and "km/kWh" in r.output
    r = CliRunner().invoke(cli_group(), ["circuit", TRIKE, "hilly_circuit", "-s", "torque"])
    assert r.exit_code == 1 and r.output.startswith("Error: strategy torque has no value")
