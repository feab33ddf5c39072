"""The compiled rule strategies of the series hybrid (qsim.kernels.rint.hysteresis) and the series
chain over stacked design variants that they make possible.

Checked against things that can fail: the event loop of qsim.strategies.rules (an independent, array
implementation of the same rules), a hand-computed switching time on a pack with flat OCV and
resistance, and the one-variant-at-a-time chain for a stacked sweep group.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qsim
from qsim.battery.rint import CellTable, RintParams
from qsim.core.cycle import discretise
from qsim.kernels import choice as kernels
from qsim.powertrains import registry
from qsim.powertrains.series_hev import bus_demand, problem, stacks, with_strategy
from qsim.strategies.registry import run
from qsim.sweeps.groups import evaluate_group
from qsim.sweeps.spec import SweepSpec, parse_spec
from qsim.sweeps.sweep import prepare

pytest.importorskip("numba")


@pytest.fixture(scope="module")
def veh():
    return qsim.load_vehicle("series_hev")


def constrained(veh):
    """Minimum on/off times, a genset minimum power and battery power limits that force the engine on."""
    return replace(veh, genset=replace(veh.genset, min_on_time_s=30.0, min_off_time_s=20.0, min_power_w=5000.0),
                   battery=replace(veh.battery, max_discharge_power_w=20000.0, max_charge_power_w=15000.0))


def decide(veh, cycle, strategy, soc0, solver):
    iv = discretise(qsim.load_cycle(cycle))
    v = with_strategy(veh, strategy)
    prob = problem(v, iv, bus_demand(v, iv).bus_power_w, soc0)
    with kernels.using(solver):
        return run(prob, strategy)


@pytest.mark.parametrize("cycle", ["udds", "us06+hwfet", "wltc_class3b", "nycc"])
@pytest.mark.parametrize("strategy", ["thermostat", "power_follower"])
@pytest.mark.parametrize("soc0", [0.3, 0.55, 0.72])
@pytest.mark.parametrize("limits", [False, True])
def test_compiled_rules_decide_as_the_event_loop(veh, cycle, strategy, soc0, limits):
    v = constrained(veh) if limits else veh
    a = decide(v, cycle, strategy, soc0, "numpy")
    b = decide(v, cycle, strategy, soc0, "numba")
    assert a.info["flag_events"] == b.info["flag_events"]
    np.testing.assert_array_equal(a.engine_on, b.engine_on)
    np.testing.assert_allclose(b.genset_power_w, a.genset_power_w, rtol=1e-12, atol=1e-9)
    if limits:  # the constraints are active somewhere, or the case would test nothing more
        assert np.any(b.engine_on & (b.genset_power_w >= 5000.0 - 1e-9))


@pytest.mark.parametrize("solver", ["numpy", "numba"])
def test_thermostat_switches_when_hand_computed(veh, solver):
    """Flat OCV 350 V and R 0.1 Ω, 1 s steps, 10 kW bus demand: the current is the root of
    R·I² − V·I + P = 0, the SOC falls by I·dt/Q per step; starting 0.001 above soc_low the flag
    rises after ceil(0.001/ΔSOC) intervals and the engine runs from the next one at its set power."""
    cap_c = 40.0 * 3600.0
    flat = CellTable(soc=np.array([0.0, 1.0]), ocv_v=np.full(2, 350.0), r_discharge_ohm=np.full(2, 0.1),
                     r_charge_ohm=np.full(2, 0.1), capacity_ah=40.0, coulombic_efficiency=1.0)
    bat = RintParams(cell=flat, cells_series=1.0, cells_parallel=1.0)
    p_set, bus = 30e3, 10e3
    t = 400
    prob = replace(problem(with_strategy(veh, "thermostat"), discretise(qsim.load_cycle("udds")),
                           np.zeros(1369), 0.501),
                   bus_power_w=np.full(t, bus), dt_s=np.ones(t), battery=bat,
                   control=veh.control.model_copy(update={"thermostat": veh.control.thermostat.model_copy(
                       update={"power_w": p_set, "soc_low": 0.5, "soc_high": 0.5005})}),
                   discharge_max_w=1e6, charge_max_w=1e6)
    i_dis = (350.0 - math.sqrt(350.0**2 - 4 * 0.1 * bus)) / (2 * 0.1)
    n_off = math.ceil(0.001 / (i_dis / cap_c))
    with kernels.using(solver):
        d = run(prob, "thermostat")
    on = np.flatnonzero(d.engine_on)
    assert on[0] == n_off  # the flag rose at the end of interval n_off - 1
    assert d.genset_power_w[on[0]] == pytest.approx(p_set)
    # then the pack charges at P = bus - p_set until the SOC passes soc_high
    i_chg = (350.0 - math.sqrt(350.0**2 - 4 * 0.1 * (bus - p_set))) / (2 * 0.1)
    soc_on = 0.501 - n_off * i_dis / cap_c
    n_on = math.ceil((0.5005 - soc_on) / (-i_chg / cap_c))
    off_again = on[0] + np.flatnonzero(~d.engine_on[on[0]:])[0]
    assert off_again - on[0] == n_on


def test_stacking_needs_a_compiled_rule_strategy(veh):
    th = with_strategy(veh, "thermostat")
    with kernels.using("numba"):
        assert stacks(th) and stacks(with_strategy(veh, "power_follower"))
        assert not stacks(with_strategy(veh, "ecms")) and not stacks(with_strategy(veh, "dp"))
        assert not stacks(replace(th, control=th.control.model_copy(update={"soc_iteration": True})))
    with kernels.using("numpy"):
        assert not stacks(th)


def test_a_stacked_series_sweep_equals_one_variant_at_a_time():
    """A mass × motor × initial-SOC grid with the thermostat: evaluated in array passes with the
    compiled strategy, every total equals the one-at-a-time event-loop chain within round-off."""
    spec = SweepSpec("series_hev", ("udds",), (
        parse_spec("chassis.mass_kg", [1150.0, 1300.0, 1450.0]),
        parse_spec("motor.peak_power_w", [60e3, 110e3]),
        parse_spec("battery.soc_init", [0.45, 0.6, 0.75]),
        parse_spec("genset.min_power_w", [0.0, 8000.0]),
        parse_spec("control.strategy", ["thermostat"])))
    _, cycles, _, codes, plan = prepare(spec)
    groups, errors = plan.build(codes)
    assert not errors and len(groups) == 1
    cyc = cycles[0]
    iv = discretise(cyc)
    out = {}
    for solver in ("numpy", "numba"):
        with kernels.using(solver):
            out[solver], errs = evaluate_group(groups[0], cyc, iv)
        assert not errs
    a, b = out["numpy"], out["numba"]
    scale = a["throughput_j"]
    assert np.all(scale > 0)
    for col in a:
        if a[col].dtype.kind != "f" or not np.isfinite(a[col]).any():
            continue
        if col.endswith("_j"):
            np.testing.assert_allclose(b[col], a[col], rtol=0, atol=1e-9 * scale.max(), err_msg=col)
        else:
            np.testing.assert_allclose(b[col], a[col], rtol=1e-9, atol=1e-12, err_msg=col)
    assert np.all(np.abs(b["balance_residual_j"]) <= 1e-9 * b["throughput_j"])
    # the grid really varies the outcome (fuel differs across variants)
    assert np.ptp(b["fuel_j"]) > 0.01 * b["fuel_j"].mean()


def test_series_sweeps_take_the_compiled_solver_sooner(monkeypatch):
    monkeypatch.delenv("QSIM_KERNELS", raising=False)
    n = kernels.AUTO_MIN_INTERVALS_SERIES
    least = registry.get("series_hev").sweep_auto_min_intervals
    assert least == kernels.AUTO_MIN_INTERVALS_SERIES
    assert kernels.for_sweep(n, least) == "numba"
    assert kernels.for_sweep(n) == "numpy"
    assert kernels.for_sweep(n - 1, least) == "numpy"


def test_the_battery_stage_reuses_the_strategys_pack_solution_exactly(veh):
    """With the compiled strategy the chain's battery takes the SOC solution from the strategy's
    pass; it must be the one the battery model itself gives for that power."""
    from qsim.battery.rint import rint

    iv = discretise(qsim.load_cycle("udds"))
    v = with_strategy(veh, "thermostat")
    with kernels.using("numba"):
        fl = qsim.core.chain.evaluate(v, iv, 0.55)
        assert fl.hybrid.decision.info["battery_path"] is not None
        power = fl.hybrid.timeseries["bus_power_w"] - fl.hybrid.genset.electric_power_w
        ref = rint(v.battery, power, iv.dt_s, 0.55)
    for name in ("soc", "current_a", "ocv_v", "resistance_ohm", "terminal_power_w", "unserved_w"):
        np.testing.assert_array_equal(getattr(fl.battery, name), getattr(ref, name), err_msg=name)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), rule=st.sampled_from(["thermostat", "power_follower"]),
       lo=st.floats(0.3, 0.6), width=st.floats(0.0005, 0.1), soc0=st.floats(0.25, 0.75),
       min_on=st.sampled_from([0.0, 5.0, 30.0]), min_off=st.sampled_from([0.0, 3.0, 20.0]),
       dis_max=st.sampled_from([np.inf, 25e3]), g_min=st.sampled_from([0.0, 4000.0]),
       flag=st.sampled_from([None, False, True]))
def test_compiled_rules_equal_the_event_loop_on_random_demands(veh, seed, rule, lo, width, soc0, min_on, min_off,
                                                              dis_max, g_min, flag):
    """Random bus demands (drive and regeneration, uneven steps) and controller settings: the
    compiled pass and the array event loop make the same decisions."""
    rng = np.random.default_rng(seed)
    t = 300
    bus = np.clip(np.cumsum(rng.normal(0.0, 2500.0, t)) + rng.normal(8000.0, 3000.0), -30e3, 45e3)
    dt = rng.choice([0.5, 1.0, 2.0], t)
    v = with_strategy(veh, rule)
    v = replace(v, genset=replace(v.genset, min_on_time_s=min_on, min_off_time_s=min_off, min_power_w=g_min),
                control=v.control.model_copy(update={
                    "thermostat": v.control.thermostat.model_copy(update={"soc_low": lo, "soc_high": lo + width}),
                    "power_follower": v.control.power_follower.model_copy(update={"soc_low": lo,
                                                                                  "soc_high": lo + width})}))
    # the bundled pack (1.7 kWh): the SOC crosses the thresholds within the trace. (A pack far
    # smaller for its demand — 0.5 Ah modules at tens of kW — can give an interval two
    # self-consistent mid-point solutions where it cannot deliver, and the two solvers may then
    # pick different ones: not a case for comparing decisions.)
    bat = replace(v.battery, max_discharge_power_w=dis_max)
    base = problem(v, discretise(qsim.load_cycle("udds")), np.zeros(1369), soc0)
    prob = replace(base, bus_power_w=bus, dt_s=dt, battery=bat, discharge_max_w=dis_max, initial_flag=flag)
    with kernels.using("numpy"):
        a = run(prob, rule)
    with kernels.using("numba"):
        b = run(prob, rule)
    assert a.info["flag_events"] == b.info["flag_events"]
    np.testing.assert_array_equal(a.engine_on, b.engine_on)
    np.testing.assert_allclose(b.genset_power_w, a.genset_power_w, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("solver", ["numpy", "numba"])
def test_soc_pieces_join_into_the_whole_trajectory_through_undeliverable_intervals(veh, solver):
    """A strategy solving the pack piece by piece (the event loop) continues both SOC tracks, so
    its pieces give exactly the whole-trace SOC of the chain's battery even where the demand
    exceeds what the pack can deliver (there the two tracks part)."""
    from qsim.battery.rint import rint
    from qsim.strategies.problem import soc_tracks

    # (the tracks' own joining, without the SOC window that qsim.battery.limits would hold this
    # small pack to: the strategies' look-ahead tracks do not apply it, see that module)
    bat = replace(veh.battery, cells_parallel=1.0, capacity_ah=0.5, soc_min=-np.inf, soc_max=np.inf)
    rng = np.random.default_rng(3)
    power = np.concatenate((rng.normal(5e3, 3e3, 40), np.full(10, 90e3), rng.normal(-4e3, 2e3, 60)))
    dt = np.ones(power.size)
    prob = replace(problem(with_strategy(veh, "thermostat"), discretise(qsim.load_cycle("udds")), np.zeros(1369),
                           0.6), battery=bat)
    with kernels.using(solver):
        whole = rint(bat, power, dt, 0.6)
        assert whole.unserved_w.any()  # the case has undeliverable intervals
        soc = soc_it = 0.6
        pieces = []
        for lo, hi in ((0, 45), (45, 48), (48, 80), (80, power.size)):
            s, s_it = soc_tracks(prob, power[lo:hi], dt[lo:hi], soc, soc_it)
            pieces.append(s)
            soc, soc_it = float(s[-1]), float(s_it[-1])
    np.testing.assert_allclose(np.concatenate(pieces), whole.soc, rtol=0, atol=1e-12)


def test_cs_factors_of_stacked_variants_equal_the_single_factor(veh):
    """The per-variant charge-sustaining factor (stacked pack sizes, charge limits and target SOCs)
    equals :func:`cs_factor` of each variant built on its own."""
    from qsim.strategies.cs_correction import cs_factor, cs_factors

    par = np.array([1.0, 2.0, 3.0])
    chg = np.array([np.inf, 5000.0, 20000.0])
    soc = np.array([0.4, 0.6, 0.75])
    stacked = replace(veh.battery, cells_parallel=par[:, None], max_charge_power_w=chg[:, None])
    got = cs_factors(stacked, veh.genset.line, soc, stacked.max_charge_power_w, 3)
    for i in range(3):
        one = replace(veh.battery, cells_parallel=par[i], max_charge_power_w=chg[i])
        assert got[i] == pytest.approx(cs_factor(one, veh.genset.line, soc[i], chg[i]), rel=1e-12)
    assert got[1] != pytest.approx(got[0], rel=1e-3)  # the variants really differ


def test_cs_factor_by_hand(veh):
    """Flat pack (OCV 350 V, R 0.1 Ω, η_c 0.98) charged at the genset's best power P: the charge
    current solves R·I² + OCV·I − P = 0, η_charge = η_c·OCV·I/P, k = 1/(η_genset,best·η_charge);
    with a 10 kW charge limit P is capped there."""
    from qsim.strategies.cs_correction import cs_factor

    flat = CellTable(soc=np.array([0.0, 1.0]), ocv_v=np.full(2, 350.0), r_discharge_ohm=np.full(2, 0.5),
                     r_charge_ohm=np.full(2, 0.1), capacity_ah=40.0, coulombic_efficiency=0.98)
    bat = RintParams(cell=flat, cells_series=1.0, cells_parallel=1.0)
    line = veh.genset.line
    for cap in (np.inf, 10e3):
        p = min(line.best_power_w, cap)
        i = (-350.0 + math.sqrt(350.0**2 + 4 * 0.1 * p)) / (2 * 0.1)
        k = 1.0 / (line.best_efficiency * 0.98 * 350.0 * i / p)
        assert cs_factor(bat, line, 0.6, cap) == pytest.approx(k, rel=1e-12)


def test_a_hybrid_sweep_ranks_by_the_cs_corrected_fuel(tmp_path):
    """Hybrid variants end at different SOCs: their sweep rows carry the CS-corrected fuel of a single
    run, and the summary ranks by it unless told otherwise."""
    from qsim.sweeps.analysis import analyse
    from qsim.sweeps.sweep import run_sweep

    spec = SweepSpec("series_hev", ("udds",), (parse_spec("chassis.mass_kg", [1200.0, 1400.0]),
                                                parse_spec("control.strategy", ["thermostat"])))
    run_sweep(spec, tmp_path / "h.parquet", workers=1)
    a = analyse(tmp_path / "h.parquet")
    assert a["objective"] == "fuel_cs_corrected_l_per_100km"
    import pandas as pd

    df = pd.read_parquet(tmp_path / "h.parquet")
    assert np.all(df["fuel_cs_corrected_l_per_100km"] > 0) and np.all(df["cs_factor"] > 1.0)
    # corrected = raw + k·released, in J
    released = df["source_battery_stored_j"].to_numpy()
    np.testing.assert_allclose(df["fuel_cs_corrected_j"], df["fuel_j"] + df["cs_factor"] * released, rtol=1e-12)
    # and each row is the single run's figure
    for mass in (1200.0, 1400.0):
        one = qsim.simulate(qsim.load_vehicle("series_hev", {"chassis.mass_kg": mass,
                                                             "control.strategy": "thermostat"}), "udds").summary()
        row = df[df["chassis.mass_kg"] == mass].iloc[0]
        for c in ("cs_factor", "fuel_cs_corrected_j", "fuel_cs_corrected_l_per_100km"):
            assert row[c] == pytest.approx(one[c], rel=1e-12), c


def test_default_objective_per_powertrain():
    import pandas as pd

    from qsim.sweeps.analysis import default_objective

    nan = float("nan")
    assert default_objective(pd.DataFrame({"battery_j": [1e6], "fuel_j": [0.0],
                                           "fuel_cs_corrected_l_per_100km": [nan]})) == "electric_wh_per_km"
    assert default_objective(pd.DataFrame({"battery_j": [0.0], "fuel_j": [1e7],
                                           "fuel_cs_corrected_l_per_100km": [nan]})) == "fuel_l_per_100km"
    assert default_objective(pd.DataFrame({"battery_j": [-1e5], "fuel_j": [1e7],
                                           "fuel_cs_corrected_l_per_100km": [4.4]})) == "fuel_cs_corrected_l_per_100km"
