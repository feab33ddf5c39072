"""qsim.core.chain (with qsim.core.audit, qsim.core.feasibility, qsim.core.simulation): the energy audit of every bundled
vehicle on every bundled cycle, stage-by-stage balances, hand-computed runs and trace misses.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import qsim
from builders import G, assert_same_run, bev_file, cycle
from qsim.core.audit import SINKS, SOURCES
from qsim.io.resources import bundled_names

VEHICLES = bundled_names("vehicles")
CYCLES = bundled_names("cycles") + ["us06+hwfet", "udds+hwfet+udds"]

# lines the issue requires of each powertrain (more may exist, e.g. auxiliaries)
REQUIRED = {
    "bev": {"aero", "rolling", "grade", "kinetic", "friction_brakes", "final_drive", "gearbox", "motor",
            "accessories", "battery_internal", "battery_coulombic", "battery_stored"},
    "conventional": {"aero", "rolling", "grade", "kinetic", "friction_brakes", "final_drive", "gearbox",
                     "clutch_slip", "engine", "accessories", "fuel"},
}


def throughput_j(r) -> float:
    """Fuel energy + battery energy discharged + battery energy charged (issue 2 §4), from the flows."""
    dt = r.flows.intervals.dt_s
    total = float(np.sum(r.flows.engine.fuel_power_w * dt)) if r.flows.engine is not None else 0.0
    if r.flows.battery is not None:
        total += float(np.sum(np.abs(r.flows.battery.chemical_power_w) * dt))
    return total


@pytest.fixture(scope="module")
def loaded():
    return {name: qsim.load_vehicle(name) for name in VEHICLES}


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_energy_audit_closes_for_every_bundled_vehicle_and_cycle(loaded, vehicle):
    veh = loaded[vehicle]
    for cyc in CYCLES:
        r = qsim.simulate(veh, cyc)
        p, dt = r.flows.power_w, r.flows.intervals.dt_s
        assert set(p) <= set(SINKS) | set(SOURCES), f"unclassified audit line(s) {set(p) - set(SINKS) - set(SOURCES)}"
        need = REQUIRED.get(veh.powertrain, set())
        assert need <= set(p), f"{vehicle}: missing lines {need - set(p)}"
        for k, v in p.items():
            assert np.all(np.isfinite(v)), f"{vehicle} {cyc}: line {k} is not finite"
        # interval by interval: sources - sinks is round-off (every line is its own stage's power)
        per_interval = sum(p[k] for k in p if k in SOURCES) - sum(p[k] for k in p if k in SINKS)
        scale = sum(np.abs(p[k]) for k in p)
        assert np.all(np.abs(per_interval) <= 1e-9 * scale + 1e-9), f"{vehicle} {cyc}: an interval does not close"
        residual = float(np.sum(per_interval * dt))
        tp = throughput_j(r)
        assert tp > 0
        # below 1e-9 of the energy throughput (issue 2 §4); the summary reports the same residual
        assert abs(residual) <= 1e-9 * tp, f"{vehicle} {cyc}: residual {residual:g} J of {tp:g} J"
        assert abs(r.summary()["balance_residual_j"]) <= 1e-9 * tp


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_each_stage_balances_its_own_power(loaded, vehicle):
    # power in = power out + loss for every stage, so no audit line can be the remainder of others
    veh = loaded[vehicle]
    for cyc in ("udds", "us06"):
        f = qsim.simulate(veh, cyc).flows
        iv, rl, wh, br, fd, gb = f.intervals, f.road, f.wheel, f.brakes, f.final_drive, f.gearbox
        close = {"rtol": 1e-9, "atol": 1e-6}
        np.testing.assert_allclose(rl.aero_power_w + rl.rolling_power_w + rl.grade_power_w + rl.inertia_power_w
                                   + f.power_w.get("geared_inertia", 0.0), wh.power_w, **close)
        np.testing.assert_allclose(wh.power_w, rl.total_force_n * iv.speed_mps, **close)  # T·ω = F·v
        np.testing.assert_allclose(br.drive_torque_nm * wh.speed_radps, wh.power_w + br.friction_loss_w, **close)
        p_fd = fd.input_torque_nm * fd.input_speed_radps
        np.testing.assert_allclose(p_fd - br.drive_torque_nm * wh.speed_radps, f.power_w["final_drive"], **close)
        np.testing.assert_allclose(gb.input_torque_nm * gb.input_speed_radps - p_fd, f.power_w["gearbox"], **close)
        assert np.all(f.power_w["friction_brakes"] >= -1e-9)
        if f.motor is not None:
            m = f.motor
            np.testing.assert_allclose(m.mech_power_w, gb.input_torque_nm * gb.input_speed_radps, **close)
            np.testing.assert_allclose(m.elec_power_w - m.mech_power_w, f.power_w["motor"], **close)
        if f.battery is not None:
            b = f.battery
            internal = f.power_w["battery_internal"] + f.power_w["battery_coulombic"] + f.power_w.get(
                "battery_polarisation", 0.0)
            np.testing.assert_allclose(b.stored_power_w, b.terminal_power_w + internal, **close)
        if f.engine is not None:
            e = f.engine
            np.testing.assert_allclose(e.fuel_power_w - e.torque_nm * e.speed_radps, f.power_w["engine"], **close)
        if f.converter is not None:  # an automatic: pump power = turbine power + converter loss
            c = f.converter
            np.testing.assert_allclose(c.pump_torque_nm * c.pump_speed_radps - c.turbine_torque_nm
                                       * gb.input_speed_radps, f.power_w["torque_converter"], **close)
            np.testing.assert_allclose((c.turbine_torque_nm - gb.input_torque_nm) * gb.input_speed_radps,
                                       np.where(c.decoupled, 0.0, c.creep_brake_w), **close)
        elif f.clutch is not None:
            cl = f.clutch
            shut = ~cl.open
            slip = (cl.torque_nm * (cl.engine_speed_radps - gb.input_speed_radps))[shut]
            np.testing.assert_allclose(slip, f.power_w["clutch_slip"][shut], **close)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_kinetic_and_aero_lines_from_their_own_equations(loaded, vehicle, tmp_path):
    # an accelerating trace with uneven steps that ends at speed: the kinetic line is ½(m + m_rot)·v²
    veh = loaded[vehicle]
    spec = veh.spec
    t = np.array([0.0, 0.7, 2.0, 2.5, 4.0, 6.0, 9.0])
    v = np.array([0.0, 0.5, 1.5, 2.0, 3.0, 4.0, 5.5])
    r = qsim.simulate(veh, cycle(t, v))
    m = veh.test_mass_kg
    # rotating mass from the inertias, by hand (or the given equivalent mass)
    ratios = np.asarray(spec.gearbox.ratios if spec.gearbox is not None else [1.0])
    j_gb = spec.gearbox.inertia_kgm2 if spec.gearbox is not None else 0.0
    # machines on the wheels' side: the motor, and the engine of a conventional car (a series
    # hybrid's engine turns only its generator)
    coupled = (spec.motor, spec.engine if veh.powertrain == "conventional" else None)
    j_m = sum(c.inertia_kgm2 for c in coupled if c is not None)
    i_fd, rw = spec.final_drive.ratio, spec.wheel.radius_m
    fixed = (spec.wheel.inertia_kgm2 + spec.final_drive.inertia_kgm2 * i_fd**2) / rw**2  # wheel side
    geared = (j_gb + j_m) * (i_fd * ratios) ** 2 / rw**2  # behind the gearbox, per gear
    if spec.chassis.rotating_mass_kg is not None:
        # the wheels' and driveline's equivalent mass; the machines still count through their gears
        fixed, geared = spec.chassis.rotating_mass_kg, j_m * (i_fd * ratios) ** 2 / rw**2
    if ratios.size == 1:  # one ratio: every rotating part turns in proportion to the wheels
        fixed, geared = fixed + geared[0], np.zeros(1)
    losses = r.losses()
    assert losses["kinetic"] == pytest.approx(0.5 * (m + fixed) * v[-1] ** 2, rel=1e-12)
    # the engine-side parts change their ratio to the wheels with the gear: their line lies between
    # the lightest and the heaviest gear's equivalent mass on this accelerating trace
    g = losses.get("geared_inertia", 0.0)
    assert 0.5 * geared.min() * v[-1] ** 2 * (1 - 1e-12) <= g <= 0.5 * geared.max() * v[-1] ** 2 * (1 + 1e-12)
    iv = r.flows.intervals
    rl = spec.road_load
    k = rl.c_ns2pm2 if rl.model == "coastdown" else 0.5 * rl.air_density_kgpm3 * rl.drag_coefficient * rl.frontal_area_m2
    assert r.losses()["aero"] == pytest.approx(float(np.sum(k * iv.speed_mps**3 * iv.dt_s)), rel=1e-12)
    assert r.losses()["grade"] == 0.0


# ------------------------------------------------------------------------------------ hand-computed runs
# rel=1e-10 below: a stage loss is T_in·ω_in - T_o·ω_o, a difference of nearly equal powers, which
# amplifies round-off by 1/(1 - η) ≈ 20; battery figures also carry the Rint fixed point's stopping
# tolerance (currents to 1e-10 relative). A wrong efficiency or formula is off by ≥ 1e-3.

RHO, CD, AREA, CRR, MASS, R_W = 1.2, 0.3, 2.0, 0.01, 1500.0, 0.3
I_FD, ETA_FD, ETA_M = 8.0, 0.95, 0.9
OCV, R_PACK, Q_C = 100 * 3.7, 100 * 0.002, 50.0 * 3600.0  # builders' default pack: 100 s × 1 p


def test_constant_speed_on_a_flat_road_by_hand(tmp_path):
    veh = qsim.load_vehicle(bev_file(tmp_path))
    v, duration = 20.0, 100.0
    r = qsim.simulate(veh, cycle(np.arange(101.0), np.full(101, v)))
    f_aero = 0.5 * RHO * CD * AREA * v**2  # 144 N
    f_roll = MASS * G * CRR  # 147.1 N
    p_wheel = (f_aero + f_roll) * v
    e_wheel = p_wheel * duration
    s, losses = r.summary(), r.losses()
    np.testing.assert_allclose(r.flows.road.total_force_n, f_aero + f_roll, rtol=1e-13)
    assert s["traction_j"] == pytest.approx(e_wheel, rel=1e-12)
    assert losses["aero"] == pytest.approx(f_aero * v * duration, rel=1e-12)
    assert losses["rolling"] == pytest.approx(f_roll * v * duration, rel=1e-12)
    assert losses["final_drive"] == pytest.approx(e_wheel * (1 / ETA_FD - 1), rel=1e-10)
    assert losses["motor"] == pytest.approx(e_wheel / ETA_FD * (1 / ETA_M - 1), rel=1e-10)
    # constant efficiencies: battery terminal energy = wheel energy / (η_fd · η_m)
    p_term = p_wheel / (ETA_FD * ETA_M)
    assert s["battery_terminal_j"] == pytest.approx(p_term * duration, rel=1e-10)
    # the pack: constant OCV and R, so the current follows from the Rint quadratic by hand
    i = (OCV - math.sqrt(OCV**2 - 4 * R_PACK * p_term)) / (2 * R_PACK)
    assert s["battery_j"] == pytest.approx(OCV * i * duration, rel=1e-10)  # ∫ OCV·I dt
    assert losses["battery_internal"] == pytest.approx(i * i * R_PACK * duration, rel=1e-10)
    assert s["soc_end"] == pytest.approx(0.9 - i * duration / Q_C, rel=1e-12)
    km = v * duration / 1000
    assert s["electric_wh_per_km"] == pytest.approx(OCV * i * duration / 3600 / km, rel=1e-10)


def test_slow_climb_costs_potential_energy_over_chain_efficiency(tmp_path):
    # 1 m/s up a 5 % grade for 10 minutes; no rolling resistance and a negligible drag area
    # (½ρ·Cd·A·v² = 1.2e-9 N against 734 N of grade force, far below the 1e-9 tolerance)
    veh = qsim.load_vehicle(bev_file(tmp_path, {"road_load.drag_coefficient": 1e-9, "road_load.rolling_coefficient": 0.0}))
    n = 601
    r = qsim.simulate(veh, cycle(np.arange(float(n)), np.ones(n), grade=np.full(n, 0.05)))
    dh = (n - 1) * 1.0 * math.sin(math.atan(0.05))  # 600 m along the road at sin θ
    mgh = MASS * G * dh
    assert r.losses()["grade"] == pytest.approx(mgh, rel=1e-12)
    assert r.summary()["battery_terminal_j"] == pytest.approx(mgh / (ETA_FD * ETA_M), rel=1e-9)


def test_regeneration_by_hand(tmp_path):
    # 20 → 10 m/s at 1 m/s²: everything the road does not take comes back through η_fd·η_m
    veh = qsim.load_vehicle(bev_file(tmp_path))
    t = np.arange(11.0)
    v = 20.0 - t
    r = qsim.simulate(veh, cycle(t, v))
    vm = 0.5 * (v[1:] + v[:-1])
    force = 0.5 * RHO * CD * AREA * vm**2 + MASS * G * CRR - MASS * 1.0
    assert np.all(force < 0)
    p_term = force * vm * ETA_FD * ETA_M
    np.testing.assert_allclose(r.flows.battery.terminal_power_w, p_term, rtol=1e-10)
    assert r.losses()["friction_brakes"] == 0.0  # regen_share 1, no limit reached


def test_regeneration_share_and_power_limit_by_hand(tmp_path):
    # 60 % of the braking on the driven axle, at most 5 kW at the machine shaft: the rest is friction
    share, cap = 0.6, 5000.0
    veh = qsim.load_vehicle(bev_file(tmp_path, {"brakes": {"regen_share": share, "regen_max_power_w": cap}}))
    t = np.arange(9.0)
    v = 10.0 - t  # 10 → 2 m/s at 1 m/s²
    r = qsim.simulate(veh, cycle(t, v))
    vm = 0.5 * (v[1:] + v[:-1])
    p_wheel = (0.5 * RHO * CD * AREA * vm**2 + MASS * G * CRR - MASS * 1.0) * vm  # < 0: braking
    shaft = np.maximum(share * p_wheel * ETA_FD, -cap)  # what reaches the motor shaft
    assert np.any(shaft == -cap) and np.any(shaft > -cap)  # both regimes occur
    np.testing.assert_allclose(r.flows.motor.mech_power_w, shaft, rtol=1e-10)
    np.testing.assert_allclose(r.flows.power_w["friction_brakes"], -p_wheel + shaft / ETA_FD, rtol=1e-10)
    np.testing.assert_allclose(r.flows.battery.terminal_power_w, shaft * ETA_M, rtol=1e-10)


def test_timeseries_integrates_to_the_totals():
    r = qsim.simulate("midsize_conventional", "udds")
    ts = r.timeseries()
    assert len(ts) == r.flows.intervals.n  # one row per interval
    assert ts["time_s"].iloc[-1] == 1369.0
    for line, energy in r.losses().items():
        assert float((ts[f"loss_{line}_w"] * ts["dt_s"]).sum()) == pytest.approx(energy, rel=1e-12, abs=1e-9)
    assert float((ts["fuel_rate_gps"] * ts["dt_s"]).sum()) == pytest.approx(r.summary()["fuel_g"], rel=1e-12)


def test_adhesion_limit_flags_trace_misses(tmp_path):
    mu, share = 0.3, 0.6  # driven axle carries 60 % (the schema's default)
    veh = qsim.load_vehicle(bev_file(tmp_path, {"wheel.adhesion_coefficient": mu}))
    t = np.arange(0.0, 13.0)
    v = np.minimum(3.5 * t, 30.0)  # 3.5 m/s² launch: m·a = 5250 N > μ·m_driven·g = 2648 N
    r = qsim.simulate(veh, cycle(t, v))
    iv = r.flows.intervals
    force = 0.5 * RHO * CD * AREA * iv.speed_mps**2 + MASS * G * CRR + MASS * iv.accel_mps2
    expected = force > mu * share * MASS * G
    assert expected.sum() == 9  # the 3.5 m/s² intervals (the 9th ends at 30 m/s)
    np.testing.assert_array_equal(r.flows.limits.missed, expected)
    s = r.summary()
    assert s["trace_miss_s"] == pytest.approx(float(np.sum(iv.dt_s[expected])))
    assert s["trace_miss_limit"] == "adhesion"


WEAK = {"motor": {"model": "loss_model", "k_copper_w_per_nm2": 0.01, "max_torque_nm": 150.0,
                  "max_power_w": 25000.0, "max_speed_radps": 1200.0}}


def test_a_car_too_weak_for_us06_reports_trace_miss_seconds_and_the_limit(tmp_path):
    veh = qsim.load_vehicle(bev_file(tmp_path, WEAK))
    r = qsim.simulate(veh, "us06")
    iv = r.flows.intervals
    # by hand: the motor must give T = F·r/(i·η_fd) at ω = v̄·i/r; it can give 150 N·m and 25 kW
    force = 0.5 * RHO * CD * AREA * iv.speed_mps**2 + np.where(iv.speed_mps > 0, MASS * G * CRR, 0) + MASS * iv.accel_mps2
    torque = force * R_W / (I_FD * ETA_FD)
    omega = iv.speed_mps / R_W * I_FD
    over_power = (force > 0) & (torque * omega > 25000.0)
    over_torque = (force > 0) & (torque > 150.0)
    expected = over_power | over_torque
    assert expected.sum() > 50  # US06 needs ~3× this motor
    np.testing.assert_array_equal(r.flows.limits.missed, expected)
    s = r.summary()
    assert s["trace_miss_s"] == pytest.approx(float(np.sum(iv.dt_s[expected])))
    # most misses are power-limited (above 6 m/s 25 kW is less than 150 N·m)
    assert over_power.sum() > (over_torque & ~over_power).sum()
    assert s["trace_miss_limit"] == "motor_power"
    assert s["trace_miss_worst_shortfall_w"] > 0
    assert s["trace_miss_worst_time_s"] in set(iv.time_s[expected])  # the worst is one of the misses
    # the bundled cars drive the standard cycles (short misses only on US06, from the scaled maps)
    for name in ("compact_bev", "midsize_conventional"):
        assert qsim.simulate(name, "udds").summary()["trace_miss_s"] == 0.0


def test_follow_mode_drives_at_the_limits(tmp_path):
    veh = qsim.load_vehicle(bev_file(tmp_path, WEAK))
    flagged = qsim.simulate(veh, "us06")
    r = qsim.simulate(veh, "us06", trace_miss="follow")
    achieved, prescribed = r.cycle.speed_mps, r.prescribed.speed_mps
    assert np.all(achieved <= prescribed + 1e-9)  # never faster than the trace
    s = r.summary()
    # the lost distance is the difference of the two traces' distances, and it is positive
    assert s["distance_lost_m"] == pytest.approx(r.prescribed.distance_m - r.cycle.distance_m, rel=1e-9)
    assert s["distance_lost_m"] > 0
    # where it falls behind, the car is at its limit: within the search's resolution (v/4096 per
    # interval, ~1.5 % of 25 kW at US06 speeds) of 25 kW or 150 N·m
    m = r.flows.motor
    behind = achieved[1:] < prescribed[1:] - 1e-6
    use = np.maximum(m.mech_power_w / 25000.0, m.torque_nm / 150.0)[behind & flagged.flows.limits.missed]
    assert use.size > 0 and np.all(use <= 1 + 1e-9) and np.all(use > 0.97)


def test_integrate_by_hand_for_full_and_broadcast_lines():
    # Σ P·Δt per leading index, also where a line is broadcast along variants (a constant load),
    # which is integrated once and spread (qsim.core.audit.integrate)
    from qsim.core.audit import integrate

    dt = np.array([1.0, 0.5, 2.0, 0.25])
    row = np.array([10.0, -4.0, 3.0, 8.0])
    by_hand = 10.0 * 1.0 - 4.0 * 0.5 + 3.0 * 2.0 + 8.0 * 0.25  # 16
    assert integrate(row, dt) == pytest.approx(by_hand, rel=1e-15)
    spread = np.broadcast_to(row, (3, 4))
    got = integrate(spread, dt)
    assert got.shape == (3,) and got.flags.writeable
    np.testing.assert_allclose(got, by_hand, rtol=1e-15)
    # broadcast along the middle (variant) axis only, different rows on the first
    two = np.stack([row, 2.0 * row])[:, None, :]
    mixed = np.broadcast_to(two, (2, 5, 4))
    np.testing.assert_allclose(integrate(mixed, dt), [[by_hand] * 5, [2.0 * by_hand] * 5], rtol=1e-15)
    full = np.arange(12.0).reshape(3, 4)
    np.testing.assert_allclose(integrate(full, dt), [(full[i] * dt).sum() for i in range(3)], rtol=1e-15)


def test_limit_checks_skip_only_limits_that_are_not_set():
    from qsim.core.feasibility import _stacked, exceeds

    x = np.array([-3.0, 0.0, 2.0, np.inf])
    assert exceeds(x, np.inf).tolist() == [False, False, False, False]  # no limit set: never exceeded
    assert exceeds(x, 1.0).tolist() == [False, False, True, True]
    assert exceeds(x, 1.0, magnitude=True).tolist() == [True, False, True, True]
    # a per-variant limit (a sweep's) is compared even where one variant has none
    per = np.array([[np.inf], [1.0]])
    assert exceeds(x, per).tolist() == [[False] * 4, [False, False, True, True]]
    # masks of one shape, and masks that broadcast (a flag shared by all variants)
    a, b = np.array([True, False]), np.array([[False, False], [True, False]])
    assert _stacked(a, a).tolist() == [[True, False], [True, False]]
    assert _stacked(a, b).tolist() == [[[True, False], [True, False]], [[False, False], [True, False]]]


# ------------------------------------------------------- gears known before the run (one evaluation)

GEARED_BEV = {"gearbox": {"ratios": [2.2, 1.0], "efficiency": [0.96, 0.98], "inertia_kgm2": 0.02},
              "wheel.inertia_kgm2": 1.2, "final_drive.ratio": 4.5}


def _geared(name, tmp_path):
    return qsim.load_vehicle(name) if name != "two_speed_bev" else qsim.load_vehicle(bev_file(tmp_path, GEARED_BEV))


@pytest.mark.parametrize("name", ["midsize_conventional", "midsize_conventional_powernet", "two_speed_bev"])
@pytest.mark.parametrize("cycle_name", ["udds", "us06", "wltc_class3b"])
def test_a_gear_column_of_the_chosen_gears_reproduces_the_min_fuel_run(name, cycle_name, tmp_path, monkeypatch):
    """A cycle's gear column (and a shift schedule) is evaluated in that gear only, not on the
    candidate axis of every gear; fed the gears ``min_fuel`` chose, it must give the same run to the
    bit (the gear's row of the candidate pass is the same numbers in the same operations)."""
    veh = _geared(name, tmp_path)
    assert veh.gear_ratios.size > 1 and veh.shift == "min_fuel"
    cyc = qsim.load_cycle(cycle_name)
    chosen = qsim.simulate(veh, cyc)
    g = np.asarray(chosen.flows.gear)
    assert g.min() >= 1 and np.unique(g).size > 1  # (several gears used: the test can tell them apart)
    from dataclasses import replace

    from qsim.powertrains import conventional as chain

    def no_candidates(*_):
        raise AssertionError("the candidate pass ran although the gears were known")

    monkeypatch.setattr(chain, "take", no_candidates)
    prescribed = qsim.simulate(veh, replace(cyc, gear=np.concatenate(([g[0]], g)).astype(np.int64)))
    assert_same_run(prescribed, chosen)


def test_a_shift_schedule_equals_its_gears_as_a_gear_column(tmp_path):
    """schedule ↔ gear column: the two ways of knowing the gear before the run agree, and the
    schedule's gears are ``1 + #{upshift speeds ≤ v̄}`` of each interval."""
    from dataclasses import replace

    base = qsim.load_vehicle("midsize_conventional")
    up = np.array([4.0, 8.0, 12.5, 17.0])
    veh = replace(base, shift="schedule", upshift_speeds_mps=up)
    cyc = qsim.load_cycle("udds")
    sched = qsim.simulate(veh, cyc)
    g = np.asarray(sched.flows.gear)
    np.testing.assert_array_equal(g, 1 + (sched.flows.intervals.speed_mps[:, None] >= up).sum(axis=1))
    col = qsim.simulate(base, replace(cyc, gear=np.concatenate(([1], g)).astype(np.int64)))
    assert_same_run(col, sched)
    assert sched.summary()["fuel_j"] > chosen_fuel(base, cyc)  # min_fuel is the cheapest choice per interval


def chosen_fuel(veh, cyc):
    return qsim.simulate(veh, cyc).summary()["fuel_j"]


@pytest.mark.parametrize("cycle_name", ["udds", "us06"])
@pytest.mark.parametrize("name,changes", [("compact_bev", {}), ("series_hev", {"control.strategy": "thermostat"})])
def test_a_multi_gear_electric_drive_closes_its_balance_with_a_geared_inertia_line(name, changes, cycle_name):
    """Rotating parts behind a gearbox of several gears have their own audit line (the kinetic line
    excludes them); without it a two-speed BEV's balance missed ~35 kJ on UDDS (0.4 % of throughput),
    a two-speed series hybrid's ~56 kJ."""
    veh = qsim.load_vehicle(name, {"gearbox": {"ratios": [2.2, 1.0]}, **changes})
    s = qsim.simulate(veh, cycle_name).summary()
    assert "geared_inertia" in s["losses_j"] and s["losses_j"]["geared_inertia"] != 0.0
    assert abs(s["balance_residual_j"]) < 1e-12 * s["throughput_j"]
