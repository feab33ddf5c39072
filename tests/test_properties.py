"""Physical invariants of whole runs, checked with Hypothesis on random traces and parameters.

* more mass never costs less energy on a flat cycle (a car with a gear choice: in the same gears);
* at zero speed only the accessories and the idling engine use energy;
* with every efficiency ≤ 1 every loss line is ≥ 0, interval by interval;
* regenerated energy never exceeds the kinetic plus potential energy released.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import qsim
from builders import G, bev_file, conventional_file, cycle
from qsim.core.audit import GROUPS, SINKS
from qsim.io.resources import bundled_names

VEHICLES = bundled_names("vehicles")
# the powertrains of issue 2; a hybrid's energy use also depends on its strategy and SOC, so the
# mass and standstill properties below do not apply to it as stated
CORE = [v for v in VEHICLES if qsim.load_vehicle(v).powertrain in ("bev", "conventional")]
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
# sinks that are energy changes, of either sign interval by interval (the geared-inertia line is the
# kinetic energy of the engine-side rotating parts, seen through the gear of each interval)
NOT_LOSSES = {"kinetic", "grade", "geared_inertia", "lv_battery_charge"}  # storage terms, either sign


@st.composite
def traces(draw, min_len=3, max_len=40, max_grade=0.0, uneven=True, from_rest=False):
    """A speed trace of plausible accelerations (−3…+2.5 m/s², ≤ 35 m/s), optionally with grade."""
    n = draw(st.integers(min_len, max_len))
    dt = np.array(draw(st.lists(st.floats(0.5, 2.0) if uneven else st.just(1.0), min_size=n - 1, max_size=n - 1)))
    acc = np.array(draw(st.lists(st.floats(-3.0, 2.5), min_size=n - 1, max_size=n - 1)))
    v = [0.0 if from_rest else round(draw(st.floats(0.0, 20.0)), 3)]
    for a, h in zip(acc, dt):  # to 1 mm/s, like recorded cycles (no 1e-308 m/s crawls)
        v.append(round(float(np.clip(v[-1] + a * h, 0.0, 35.0)), 3))
    t = np.concatenate([[0.0], np.cumsum(dt)])
    grade = None
    if max_grade > 0:
        grade = np.array(draw(st.lists(st.floats(-max_grade, max_grade), min_size=n, max_size=n)))
    return cycle(t, np.array(v), grade=grade)


@pytest.fixture(scope="module")
def bundled():
    return {name: qsim.load_vehicle(name) for name in VEHICLES}


def energy_used(r) -> float:
    s = r.summary()
    return s["fuel_j"] + s["battery_j"]


# ------------------------------------------------------------------------------------ mass


def _ramp(v_max, accel, decel, dt=1.0):
    """From rest to ``v_max`` at ``accel``, then a gentle ``decel`` down to 1 m/s."""
    t_a, t_d = v_max / accel, (v_max - 1.0) / decel
    t = np.arange(0.0, t_a + t_d + dt, dt)
    return cycle(t, np.round(np.where(t <= t_a, accel * t, np.maximum(v_max - decel * (t - t_a), 1.0)), 3))


# found by Hypothesis on CI: the lighter car ends in a light overrun just above the drag torque,
# the heavier one at it (the fuel cut-off used to be a jump of 0.085 g/s there: 3 % of the trip)
CUT_OFF_EDGE = cycle([0.0, 1.0, 2.0, 3.0, 4.0, 5.6640625, 6.6640625, 7.6640625, 8.6640625, 9.6484375, 10.6484375,
                      12.1484375, 13.1484375, 14.1484375, 15.6484375],
                     [0.0, 0.0, 0.0, 0.0, 0.0, 3.328, 3.328, 3.328, 3.328, 2.544, 2.544, 3.622, 3.622, 3.622, 2.186])


def _in_gears_of(trace, result):
    """The trace with the gears a run chose as its gear column (0 = neutral)."""
    gear = np.concatenate([[0], result.flows.gear])
    return cycle(trace.time_s, trace.speed_mps, gear=gear)


@pytest.mark.parametrize("vehicle", CORE)
@SETTINGS
@example(trace=CUT_OFF_EDGE, extra_kg=1.0)
@example(trace=_ramp(8.0, 0.5, 0.1), extra_kg=1.0)
@given(trace=traces(from_rest=True), extra_kg=st.floats(1.0, 800.0))
def test_more_mass_never_costs_less_energy_on_a_flat_cycle(vehicle, trace, extra_kg):
    """A cycle that starts at rest: a heavier car has to supply its extra kinetic energy and gets back
    at most part of it (a trace starting at speed would hand it that energy for free). The payload
    is added to the test mass of every vehicle, also one defined by its coast-down test.

    A car with a gear choice is compared in the same gears: choosing the gear is a discrete
    decision, and a heavier car may take one a lighter car cannot. On ``_ramp(8, 0.5, 0.1)`` at
    7.35 m/s the lighter car, declutched in 5th gear (below idle), would still need a pull of
    +0.001 N·m at the wheels: a stall, so it stays in 4th at 86 rad/s. 1 kg more turns that pull
    into a braking of −0.003 N·m, so the heavier car may declutch in 5th and idle at 84 rad/s,
    saving more (≈ 210 J) than the extra kilogram costs (≈ 110 J). That is the optimiser doing its
    job, not physics run backwards; ``test_the_gear_choice_may_spend_a_heavier_cars_extra_braking``
    pins the case. In the same gears the physics must hold, and the heavier car's own choice is
    never worse than those where it is the lowest-fuel choice (an automatic's shift map is not).
    """
    light = qsim.load_vehicle(vehicle)
    heavy = qsim.load_vehicle(vehicle, overrides={"chassis.cargo_mass_kg": extra_kg})
    assert heavy.test_mass_kg == pytest.approx(light.test_mass_kg + extra_kg)
    r_light = qsim.simulate(light, trace)
    e_light = energy_used(r_light)
    r_heavy = qsim.simulate(heavy, trace)
    if light.powertrain == "conventional" and light.gear_ratios.size > 1:
        geared = _in_gears_of(trace, r_light)
        assert energy_used(qsim.simulate(light, geared)) == pytest.approx(e_light, rel=1e-12)  # same run
        r_same = qsim.simulate(heavy, geared)
        assert energy_used(r_same) >= e_light - 1e-9 * abs(e_light)  # round-off only
        # those gears are all feasible for the heavier car, and its own are the optimiser's (a shift map is
        # a rule, not an optimum: its gears for the heavier car may cost more than the lighter car's)
        if r_same.summary()["trace_miss_s"] == 0.0 and light.shift == "min_fuel":
            assert energy_used(r_heavy) <= energy_used(r_same) * (1.0 + 1e-12)
    else:
        assert energy_used(r_heavy) >= e_light - 1e-9 * abs(e_light)  # round-off only


def test_the_gear_choice_may_spend_a_heavier_cars_extra_braking():
    # the case of the docstring above, pinned: interval 22 of the ramp is a light pull for the
    # lighter car and a light braking for the heavier one, which declutches in 5th gear and idles
    trace, k = _ramp(8.0, 0.5, 0.1), 22
    car = qsim.load_vehicle("midsize_conventional_powernet")
    light = qsim.simulate(car, trace)
    heavy = qsim.simulate(qsim.load_vehicle("midsize_conventional_powernet",
                                            overrides={"chassis.cargo_mass_kg": 1.0}), trace)
    assert (light.flows.gear[k], heavy.flows.gear[k]) == (4, 5)
    assert bool(heavy.flows.clutch.open[k]) and not bool(light.flows.clutch.open[k])
    assert heavy.flows.wheel.torque_nm[k] < 0.0
    gears = np.concatenate([[0], light.flows.gear])
    gears[k + 1] = 5  # the lighter car in 5th there: a pull below idle, the engine would stall
    in_5th = qsim.simulate(car, cycle(trace.time_s, trace.speed_mps, gear=gears))
    assert in_5th.flows.wheel.torque_nm[k] > 0.0
    assert in_5th.flows.limits.missed[k] and in_5th.summary()["trace_miss_limit"] == "engine_stall"
    e = car.engine
    assert heavy.flows.engine.speed_radps[k] == e.idle_speed_radps < light.flows.engine.speed_radps[k]
    assert heavy.flows.engine.fuel_rate_gps[k] < light.flows.engine.fuel_rate_gps[k]
    assert energy_used(heavy) < energy_used(light)  # the whole trip: the strict statement fails here
    assert energy_used(qsim.simulate(qsim.load_vehicle("midsize_conventional_powernet",
                                                       overrides={"chassis.cargo_mass_kg": 1.0}),
                                     _in_gears_of(trace, light))) > energy_used(light)


# ------------------------------------------------------------------------------------ standstill


def _accessory_lines(r) -> float:
    return sum(r.losses().get(k, 0.0) for k in GROUPS["accessories"] if k != "alternator")


@pytest.mark.parametrize("vehicle", CORE)
@SETTINGS
@given(dt=st.lists(st.floats(0.1, 30.0), min_size=1, max_size=20))
def test_zero_speed_uses_only_accessory_and_idle_energy(bundled, vehicle, dt):
    veh = bundled[vehicle]
    t = np.concatenate([[0.0], np.cumsum(dt)])
    r = qsim.simulate(veh, cycle(t, np.zeros(t.size)))
    duration = t[-1]
    losses = r.losses()
    allowed = set(GROUPS["accessories"]) | set(GROUPS["battery"]) | {"engine"}
    a_t = veh.automatic  # an automatic in drive at a stop: the converter at stall and the oil pump load the engine
    if a_t is not None and not (a_t.neutral_at_stop or veh.engine.stop_at_standstill):
        w_i = veh.engine.idle_speed_radps
        t_stall = float(a_t.curves.capacity[0]) / float(a_t.k_scale) ** 2 * w_i**2  # (ω_idle/K(0))²
        pump_w = a_t.pump_c0_w + a_t.pump_c1_wspradps * w_i + a_t.pump_c2_ws2prad2 * w_i**2
        assert losses["torque_converter"] == pytest.approx(t_stall * w_i * duration, rel=1e-12)
        assert losses["transmission_pump"] == pytest.approx(pump_w * duration, rel=1e-12)
        allowed |= {"torque_converter", "transmission_pump"}
    for k, e in losses.items():
        if k not in allowed:
            assert e == 0.0, f"{k} uses {e} J at standstill"
    s = r.summary()
    if veh.powertrain == "bev":
        # the pack delivers exactly what the accessories draw; the motor is inactive
        acc = veh.accessories.electrical_power_w + veh.accessories.mechanical_power_w
        if veh.auxiliaries is None:
            assert _accessory_lines(r) == pytest.approx(acc * duration, rel=1e-12)
        assert s["battery_terminal_j"] == pytest.approx(_accessory_lines(r), rel=1e-9, abs=1e-9)
        assert s["fuel_j"] == 0.0
    else:
        e = veh.engine
        if e.stop_at_standstill:
            assert s["fuel_j"] == 0.0
            return
        a = veh.accessories
        if veh.auxiliaries is not None:  # the idle torque then depends on the auxiliary models
            pytest.skip("auxiliary loads")
        if veh.power_net is not None:  # the electric loads reach the engine through the alternator map
            t_acc = (a.mechanical_power_w + r.flows.power_net.alternator_shaft_w) / e.idle_speed_radps
            rate = e.fuel_map(np.full(t_acc.shape, e.idle_speed_radps), t_acc / e.torque_scale) * e.torque_scale
            assert s["fuel_g"] == pytest.approx(float(np.sum(np.maximum(rate, 0.0) * np.diff(r.cycle.time_s))),
                                                rel=1e-12)
            return
        t_acc = (a.mechanical_power_w + a.electrical_power_w / a.alternator_efficiency) / e.idle_speed_radps
        if a_t is not None and not a_t.neutral_at_stop:  # the converter's stall load and the pump
            t_acc += t_stall + pump_w / e.idle_speed_radps
        s_t = e.torque_scale
        rate = e.idle_fuel_rate_gps if e.idle_fuel_rate_gps is not None else max(
            s_t * float(e.fuel_map(np.array([e.idle_speed_radps]), np.array([t_acc / s_t]))[0]), 0.0)
        # idle fuel at standstill is the map at idle speed and accessory torque, all the time
        assert s["fuel_g"] == pytest.approx(rate * duration, rel=1e-12)
        assert s["battery_j"] == 0.0


# ------------------------------------------------------------------------------------ losses ≥ 0

ETAS = (0.35, 0.7, 0.93, 1.0)


@pytest.fixture(scope="module")
def efficiency_cars(tmp_path_factory):
    """Test BEVs with a flat motor efficiency of each of ETAS (map files cannot be overridden)."""
    cars = {}
    for eta in ETAS:
        folder = tmp_path_factory.mktemp(f"eta{eta}")
        cars[eta] = bev_file(folder, eta_motor=eta)
    folder = tmp_path_factory.mktemp("conv")
    cars["conventional"] = conventional_file(folder, {"gearbox.ratios": [3.4, 2.0, 1.3, 1.0]})
    return cars


def _assert_losses_non_negative(r, label):
    for k, p in r.flows.power_w.items():
        if k in SINKS and k not in NOT_LOSSES:
            scale = 1e-9 * (1.0 + np.abs(r.flows.wheel.power_w))
            assert np.all(p >= -scale), f"{label}: {k} is negative ({p.min():g} W)"


@SETTINGS
@given(trace=traces(max_grade=0.08), eta_m=st.sampled_from(ETAS), eta_fd=st.floats(0.5, 1.0),
       spin=st.floats(0.0, 300.0), share=st.floats(0.0, 1.0))
def test_efficiency_at_most_one_means_every_loss_is_non_negative(efficiency_cars, trace, eta_m, eta_fd, spin, share):
    veh = qsim.load_vehicle(efficiency_cars[eta_m], overrides={
        "final_drive.efficiency": eta_fd, "final_drive.spin_loss_w": spin, "brakes.regen_share": share})
    _assert_losses_non_negative(qsim.simulate(veh, trace), f"η_m={eta_m}, η_fd={eta_fd}")


@SETTINGS
@given(trace=traces(max_grade=0.08), etas=st.lists(st.floats(0.6, 1.0), min_size=4, max_size=4),
       eta_fd=st.floats(0.6, 1.0))
def test_efficiency_at_most_one_means_every_loss_is_non_negative_conventional(efficiency_cars, trace, etas, eta_fd):
    veh = qsim.load_vehicle(efficiency_cars["conventional"],
                            overrides={"gearbox.efficiency": etas, "final_drive.efficiency": eta_fd})
    _assert_losses_non_negative(qsim.simulate(veh, trace), f"η_gb={etas}")


@pytest.mark.parametrize("vehicle", VEHICLES)
@SETTINGS
@given(trace=traces(max_grade=0.06))
def test_bundled_vehicles_have_no_negative_loss(bundled, vehicle, trace):
    _assert_losses_non_negative(qsim.simulate(bundled[vehicle], trace), vehicle)


# ------------------------------------------------------------------------------------ regeneration


def _released_power_w(veh, r) -> np.ndarray:
    """−(d/dt)(kinetic + potential energy) per interval, from the trace and the masses by hand."""
    spec, iv = veh.spec, r.flows.intervals
    j_m = spec.motor.inertia_kgm2 if spec.motor is not None else 0.0
    machine = j_m * spec.final_drive.ratio**2 / spec.wheel.radius_m**2
    m_rot = (spec.wheel.inertia_kgm2 + spec.final_drive.inertia_kgm2 * spec.final_drive.ratio**2) / spec.wheel.radius_m**2
    if spec.chassis.rotating_mass_kg is not None:  # the wheels' and driveline's; the motor's still counts
        m_rot = spec.chassis.rotating_mass_kg
    m_rot = m_rot + machine
    m = veh.test_mass_kg
    return -((m + m_rot) * iv.accel_mps2 + m * G * np.sin(iv.grade_rad)) * iv.speed_mps


BEVS = [v for v in CORE if qsim.load_vehicle(v).powertrain == "bev" and qsim.load_vehicle(v).spec.gearbox is None]


@pytest.mark.parametrize("vehicle", BEVS + ["lossless"])
@SETTINGS
@given(trace=traces(max_grade=0.1))
def test_regeneration_never_exceeds_the_energy_released(bundled, efficiency_cars, vehicle, trace):
    if vehicle == "lossless":  # η = 1 everywhere: the tightest case, only aero and rolling stay
        veh = qsim.load_vehicle(efficiency_cars[1.0], overrides={"final_drive.efficiency": 1.0})
    else:
        veh = bundled[vehicle]
    r = qsim.simulate(veh, trace)
    regen = np.maximum(-r.flows.motor.mech_power_w, 0.0)
    released = np.maximum(_released_power_w(veh, r), 0.0)
    # interval by interval: what the machine recovers comes out of the kinetic and potential energy
    # (aero and rolling only take from it; there is no wind), to round-off
    assert np.all(regen <= released * (1 + 1e-9) + 1e-6)
    dt = r.flows.intervals.dt_s
    assert r.summary()["regen_j"] <= float(np.sum(released * dt)) * (1 + 1e-9) + 1e-6
    charged = float(np.sum(np.maximum(-r.flows.battery.terminal_power_w, 0.0) * dt))
    assert charged <= float(np.sum(released * dt)) * (1 + 1e-9) + 1e-6


# --- the compiled Rint solver solves the array solver's equations ------------------------------

@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(-60e3, 80e3), min_size=2, max_size=60), st.floats(0.02, 1.0),
       st.floats(0.3, 3.0), st.integers(60, 140))
def test_compiled_and_array_rint_solvers_agree(powers, soc0, dt, cells):
    pytest.importorskip("numba")
    import os
    from dataclasses import replace

    from qsim.battery.rint import rint

    p = replace(qsim.load_vehicle("compact_bev").battery, cells_series=float(cells))
    power = np.array(powers)
    dts = np.full(power.size, dt)
    old = os.environ.get("QSIM_KERNELS")
    try:
        os.environ["QSIM_KERNELS"] = "numpy"
        a = rint(p, power, dts, soc0, tol=1e-13)
        os.environ["QSIM_KERNELS"] = "numba"
        b = rint(p, power, dts, soc0, tol=1e-13)
    finally:
        os.environ.pop("QSIM_KERNELS") if old is None else os.environ.__setitem__("QSIM_KERNELS", old)
    scale = 1.0 + np.abs(a.current_a).max()
    np.testing.assert_allclose(b.current_a, a.current_a, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(b.soc, a.soc, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.terminal_power_w, a.terminal_power_w, rtol=0,
                               atol=1e-9 * (1.0 + np.abs(a.terminal_power_w).max()))
    # an interval at the edge of feasibility (OCV² = 4RP within round-off) may flip either way
    margin = np.abs(a.ocv_v**2 - 4 * a.resistance_ohm * power) > 1e-9 * a.ocv_v**2
    assert np.array_equal(a.over_power[margin], b.over_power[margin])
