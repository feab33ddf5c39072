"""Supervisory strategies (qsim.strategies.registry, rules, ecms, dp): optimality ordering, charge
sustenance, hysteresis, minimum on/off times, engine-state DP, the initial-SOC iteration."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qsim
from qsim.strategies.names import NAMES, RULE_BASED
from qsim.strategies.problem import enforce_min_times

CYCLES = ("udds", "hwfet", "us06")
RULES = RULE_BASED

# DP versus the others, on corrected fuel at (near) equal ΔSOC. The DP optimum is exact only for its
# discretised problem; the tolerance is its grid error (measured on the bundled vehicle): with 500 SOC
# nodes 0.001 apart the DP lies 0.01–0.02 % above its own 2000-node optimum on UDDS, HWFET and US06
# and 0.07 % on NYCC (and the 2000-node one is not converged either). The value function is interpolated linearly between nodes while at low load
# the SOC moves a fraction of a cell per second, so the error diffuses along the cycle and shrinks
# only slowly with the grid (Sundström & Guzzella 2009). Smaller terms: the DP's battery step takes
# OCV and R at the interval's starting SOC, the chain at its mid-point (≈ 0.02 %); the others end
# within |ΔSOC| ≤ 0.002 and are corrected with a fixed slope (≤ 0.03 %). ECMS — for a series hybrid
# whose SOC window is never reached, Pontryagin's optimum with a constant co-state — lands inside this
# band, at most 0.05 % below the 500-node DP here (0.21 % on NYCC); the rule strategies are 2.4–9.4 %
# above it.
DP_TOL = 0.003


@pytest.fixture(scope="module")
def veh():
    return qsim.load_vehicle("series_hev", overrides={"control.soc_iteration": True})


@pytest.fixture(scope="module")
def runs(veh):
    out = {}
    for cyc in CYCLES:
        for s in NAMES:
            out[cyc, s] = qsim.simulate(veh, cyc, strategy=s)
    return out


@pytest.mark.parametrize("cycle", CYCLES)
def test_dp_is_the_optimum(runs, cycle):
    dp = runs[cycle, "dp"].summary()
    assert abs(dp["delta_soc"]) < 1e-4  # the end constraint holds in the chain, too
    for s in ("thermostat", "power_follower", "ecms"):
        other = runs[cycle, s].summary()
        assert abs(other["delta_soc"]) <= 0.002, (s, other["delta_soc"])  # equal ΔSOC (iterated / root-found)
        assert dp["fuel_cs_corrected_g"] <= other["fuel_cs_corrected_g"] * (1 + DP_TOL), s


@pytest.mark.parametrize("cycle", CYCLES)
def test_ecms_beats_the_rule_strategies(runs, cycle):
    ecms = runs[cycle, "ecms"].summary()["fuel_cs_corrected_g"]
    for s in RULES:
        assert ecms < runs[cycle, s].summary()["fuel_cs_corrected_g"] * (1 - 0.01), s


@pytest.mark.parametrize("cycle", CYCLES)
def test_charge_sustaining_or_corrected(runs, veh, cycle):
    tol = veh.control.cs_tolerance_soc
    for s in NAMES:
        r = runs[cycle, s].summary()
        assert abs(r["delta_soc"]) <= tol and r["charge_sustaining"]
        assert r["soc_iterated"] == (s in RULES)
    # without the iteration a rule strategy may end off its start: it reports it and is corrected
    r = qsim.simulate("series_hev", cycle, strategy="thermostat").summary()
    assert r["charge_sustaining"] == (abs(r["delta_soc"]) <= tol)
    if abs(r["delta_soc"]) > 1e-6:
        assert (r["fuel_cs_corrected_g"] - r["fuel_g"]) * r["delta_soc"] < 0


@pytest.mark.parametrize("cycle", CYCLES)
def test_audit_closes(runs, cycle):
    for s in NAMES:
        r = runs[cycle, s].summary()
        assert abs(r["balance_residual_j"]) <= 1e-9 * r["throughput_j"], s


def test_vs_optimum(veh):
    e = qsim.simulate(veh, "udds", strategy="ecms", vs_optimum=True).summary()
    t = qsim.simulate(veh, "udds", strategy="thermostat", vs_optimum=True).summary()
    assert e["dp_gap_pct"] >= -100 * DP_TOL and t["dp_gap_pct"] > 1.0
    assert e["dp_fuel_cs_corrected_g"] == pytest.approx(t["dp_fuel_cs_corrected_g"], rel=2e-3)


# ----------------------------------------------------------------------------- hysteresis


def _start_soc(r):
    b = r.flows.battery
    return np.concatenate(([float(b.soc_start)], b.soc[:-1]))


@pytest.mark.parametrize("cycle", ["udds+hwfet", "us06", "wltc_class3b"])
def test_thermostat_never_runs_against_its_hysteresis(cycle):
    lo, hi = 0.56, 0.64
    v = qsim.load_vehicle("series_hev", overrides={"control.thermostat.soc_low": lo, "control.thermostat.soc_high": hi})
    r = qsim.simulate(v, cycle, strategy="thermostat")
    on = r.flows.engine.on
    s0 = _start_soc(r)  # the SOC each interval starts from (the chain's own)
    bus = r.flows.hybrid.timeseries["bus_power_w"]
    forced = bus > v.battery.max_discharge_power_w
    prev = np.concatenate(([False], on[:-1]))
    starts = on & ~prev & ~forced
    stops = ~on & prev
    assert np.all(s0[starts] < lo)  # only below soc_low does it start
    i_stop = np.flatnonzero(stops)
    # only above soc_high does it stop (or after an interval it ran only because the battery could not)
    assert np.all((s0[i_stop] > hi) | forced[i_stop - 1])
    # between the thresholds the state never changes (apart from intervals the battery cannot serve)
    band = (s0 >= lo) & (s0 <= hi) & ~forced & ~np.concatenate(([False], forced[:-1]))
    assert np.all(on[band] == prev[band])
    assert np.count_nonzero(on & ~prev) >= 3  # the test saw switching


def test_power_follower_follows_the_demand():
    v = qsim.load_vehicle("series_hev")
    r = qsim.simulate(v, "udds", strategy="power_follower")
    info = r.flows.hybrid.decision.info
    p_on, p_chg = info["on_power_w"], info["charge_power_w"]
    on = r.flows.engine.on
    p = r.flows.hybrid.genset.electric_power_w
    bus = r.flows.hybrid.timeseries["bus_power_w"]
    # running and not charging: the genset covers the demand (within its and the battery's limits)
    follow = on & np.isclose(p, np.clip(bus, 0, v.genset.max_power_w), rtol=0, atol=1.0)
    charge = on & np.isclose(p, np.clip(bus + p_chg, 0, v.genset.max_power_w), rtol=0, atol=1.0)
    limited = (p >= v.genset.max_power_w - 1) | (p >= bus + v.battery.max_charge_power_w - 1)
    assert np.all((follow | charge | limited)[on])
    # off: the demand is below the on-threshold
    assert np.all(bus[~on] < p_on + 1e-9)
    assert np.count_nonzero(charge & ~follow) > 0 and np.count_nonzero(follow) > 0


# ----------------------------------------------------------------------------- min on/off times


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=80), st.integers(0, 6), st.integers(0, 6))
def test_enforce_min_times(want, min_on, min_off):
    want = np.array(want)
    out = enforce_min_times(want, np.ones(want.size), float(min_on), float(min_off))
    # runs of the output (the first off run has lasted 'forever'; the last run may be cut by the end)
    edges = np.flatnonzero(np.diff(out.astype(int))) + 1
    bounds = np.concatenate(([0], edges, [out.size]))
    for k in range(len(bounds) - 1):
        length = bounds[k + 1] - bounds[k]
        state = out[bounds[k]]
        first = k == 0 and not state
        last = k == len(bounds) - 2
        if not (first or last):
            assert length >= (min_on if state else min_off)
    # the output only ever switches to a state that is wanted at that moment
    assert np.all(out[edges] == want[edges])
    if out.size and out[0]:
        assert want[0]
    if min_on == 0 and min_off == 0:
        np.testing.assert_array_equal(out, want)


@pytest.mark.parametrize("strategy", ["thermostat", "power_follower", "ecms"])
def test_min_on_off_times_respected(strategy):
    v = qsim.load_vehicle("series_hev", overrides={"genset.min_on_time_s": 8.0, "genset.min_off_time_s": 5.0})
    r = qsim.simulate(v, "udds", strategy=strategy)
    on = r.flows.engine.on
    bus = r.flows.hybrid.timeseries["bus_power_w"]
    forced = bus > v.battery.max_discharge_power_w
    edges = np.flatnonzero(np.diff(on.astype(int))) + 1
    bounds = np.concatenate(([0], edges, [on.size]))
    for k in range(1, len(bounds) - 2):  # interior runs
        state = on[bounds[k]]
        if forced[bounds[k]:bounds[k + 1]].any():
            continue
        assert bounds[k + 1] - bounds[k] >= (8 if state else 5), (k, state)


# ----------------------------------------------------------------------------- DP with the engine state


def test_dp_with_start_penalty_carries_the_engine_state():
    over = {"genset.start_fuel_g": 0.6, "genset.min_on_time_s": 3.0, "control.dp.soc_grid_points": 300}
    v = qsim.load_vehicle("series_hev", overrides=over)
    free = qsim.load_vehicle("series_hev", overrides={**over, "control.dp.engine_state": False})
    r = qsim.simulate(v, "nycc", strategy="dp").summary()
    r_free = qsim.simulate(free, "nycc", strategy="dp").summary()
    e = qsim.simulate(v, "nycc", strategy="ecms").summary()
    assert r["dp_engine_state"] and not r_free["dp_engine_state"]
    # knowing what a start costs, DP starts less often and burns less than DP or ECMS that ignore it
    assert r["engine_starts"] < min(r_free["engine_starts"], e["engine_starts"])
    assert r["fuel_cs_corrected_g"] <= min(r_free["fuel_cs_corrected_g"], e["fuel_cs_corrected_g"]) * (1 + DP_TOL)
    on = qsim.simulate(v, "nycc", strategy="dp").flows.engine.on
    edges = np.flatnonzero(np.diff(on.astype(int))) + 1
    runs_on = [b - a for a, b in pairwise(edges) if on[a]]
    assert min(runs_on) >= 3


def test_small_pack_where_demand_exceeds_genset_and_battery():
    """10 modules on US06: the bus demand exceeds genset maximum + what the pack can deliver in some
    intervals. Every option is infeasible there; the graded penalty makes DP (and ECMS) run the
    genset at full power, and DP's grid model lets the pack deliver only what the chain's battery
    can (OCV²/4R). DP then misses no more of the trace than ECMS, ends charge-sustaining, and is
    within its grid tolerance of ECMS."""
    n = 10
    v = qsim.load_vehicle("series_hev", overrides={"battery.cells_series": n, "battery.max_discharge_power_w": 1e3 * n,
                                                    "battery.max_charge_power_w": 750.0 * n})
    e = qsim.simulate(v, "us06", strategy="ecms").summary()
    d = qsim.simulate(v, "us06", strategy="dp").summary()
    assert e["trace_miss_s"] > 0 and d["trace_miss_s"] <= e["trace_miss_s"]
    assert abs(d["delta_soc"]) <= v.control.cs_tolerance_soc
    assert d["fuel_cs_corrected_g"] <= e["fuel_cs_corrected_g"] * (1 + DP_TOL)


def test_dp_converges_with_the_grid():
    """The DP optimum moves by less than 0.1 % between 250 and 500 SOC nodes (the grid error)."""
    f = {}
    for n in (250, 500):
        v = qsim.load_vehicle("series_hev", overrides={"control.dp.soc_grid_points": n})
        f[n] = qsim.simulate(v, "us06", strategy="dp").summary()["fuel_cs_corrected_g"]
    assert abs(f[250] - f[500]) <= 1e-3 * f[500]


# ----------------------------------------------------------------------------- ECMS


def test_ecms_fixed_factor_and_penalty(veh):
    base = qsim.simulate(veh, "udds", strategy="ecms").summary()
    s = base["equivalence_factor"]
    lo = qsim.simulate(qsim.load_vehicle(veh, {"control.ecms.equivalence_factor": 0.8 * s}), "udds",
                       strategy="ecms").summary()
    hi = qsim.simulate(qsim.load_vehicle(veh, {"control.ecms.equivalence_factor": 1.2 * s}), "udds",
                       strategy="ecms").summary()
    assert lo["delta_soc"] < base["delta_soc"] < hi["delta_soc"]  # dearer battery energy: more charging
    pen = qsim.simulate(qsim.load_vehicle(veh, {"control.ecms.soc_penalty": 1.0}), "udds", strategy="ecms").summary()
    assert abs(pen["delta_soc"]) <= veh.control.cs_tolerance_soc
    assert pen["fuel_cs_corrected_g"] == pytest.approx(base["fuel_cs_corrected_g"], rel=0.01)


def test_soc_iteration_ends_where_it_started():
    v = qsim.load_vehicle("series_hev", overrides={"control.soc_iteration": True})
    for cyc in ("udds", "nycc"):
        for s in RULES:
            r = qsim.simulate(v, cyc, strategy=s).summary()
            assert abs(r["delta_soc"]) <= 0.002 and r["soc_iterated"], (cyc, s, r["delta_soc"])
