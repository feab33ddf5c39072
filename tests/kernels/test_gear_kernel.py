"""The compiled ``min_fuel`` gear choice (:mod:`qsim.kernels.gear`, ``QSIM_KERNELS=numba``) against the
array pass over every gear (``QSIM_KERNELS=numpy``), which is the reference.

The compiled pass only chooses the gears; the chain then evaluates them with its array stages. It
calls the stages' formulas (:mod:`qsim.kernels.compile`) with scalars, so its costs are the array
pass's to round-off. The tolerances:

* each cost within ``TIE·(1 + |cost|)`` of the array pass's (:data:`qsim.stages.gearbox.TIE`, 1e-12:
  round-off is ~1e-16 of it), the feasibility flags the same;
* the gear the same in every interval but where the array pass's costs of the two gears chosen tie
  (within ``TIE``, where round-off may tip the choice either way): there the fuel rates may differ
  only as much as tying costs allow (``TIE·(1 + |cost|)`` plus 1e-9 g/s per rad/s of engine speed,
  the cost's speed term);
* in the other intervals every audit line's energy (power × Δt) within 1e-12 of the run's throughput,
  and the summary's energies within 1e-12 of it (its other figures to 1e-12 relative).

Checked on every bundled cycle, with every bundled engine map (uniform and non-uniform axes,
envelopes on the fuel map's speed axis or not), with each engine, driveline and road-load option,
where no gear is feasible (the second, complete pass), and for random vehicles.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qsim
from builders import assert_same_run, cycle
from qsim.core.cycle import discretise
from qsim.io.resources import bundled_names
from qsim.stages.gearbox import TIE

pytest.importorskip("numba")

from qsim.kernels import gear as gear_kernel
from qsim.powertrains import conventional as chain

CYCLES = bundled_names("cycles")


REL = 1e-12  # of the throughput
pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaIRAssumptionWarning")


def assert_close_run(ref, got, cost):
    """``got`` is ``ref`` within the module's tolerances (``cost``: the array pass's costs, (G, T))."""
    g_ref, g_got = np.asarray(ref.flows.gear), np.asarray(got.flows.gear)
    differ = g_ref != g_got
    k = np.flatnonzero(differ)
    if k.size:
        a, b = cost[g_ref[k] - 1, k], cost[g_got[k] - 1, k]
        assert np.all(np.abs(a - b) <= TIE * (1.0 + np.abs(a))), "a gear differs where the costs do not tie"
        ea, eb = ref.flows.engine, got.flows.engine
        dw = np.abs(np.asarray(ea.speed_radps)[k] - np.asarray(eb.speed_radps)[k])
        drate = np.abs(np.asarray(ea.fuel_rate_gps)[k] - np.asarray(eb.fuel_rate_gps)[k])
        assert np.all(drate <= TIE * (1.0 + np.abs(a)) + 1e-9 * dw)
    floor = REL * ref.audit.throughput_j
    dt = np.asarray(ref.flows.intervals.dt_s, dtype=float)
    assert ref.flows.power_w.keys() == got.flows.power_w.keys()
    for line, p in ref.flows.power_w.items():
        err = np.abs(np.broadcast_to(p, dt.shape) - np.broadcast_to(got.flows.power_w[line], dt.shape)) * dt
        assert np.all(err[~differ] <= floor), line
    sa, sb = ref.summary(), got.summary()
    _close_summary(sa, sb, floor)


def _close_summary(a, b, floor, key=""):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), key
        for k in a:
            _close_summary(a[k], b[k], floor, key if key.endswith("_j") else k)  # (a dict of energies: theirs)
    elif isinstance(a, float) and isinstance(b, float):
        tol = floor if key.endswith("_j") else REL * abs(a) + 1e-300
        assert abs(a - b) <= tol or a == b or (np.isnan(a) and np.isnan(b)), (key, a, b)
    else:
        assert a == b, key


def _both(veh, cyc, monkeypatch):
    """(array run, compiled run, the array pass's costs); the compiled run must not fall back to the
    candidate pass, and its costs must be the array pass's (the arguments of its ``choose``) within
    the tolerance."""
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    seen = {}
    choose = chain.gearbox_stage.choose

    def spy(cost, infeasible, shape):
        seen["cost"], seen["bad"] = np.broadcast_to(cost, shape), np.broadcast_to(infeasible, shape)
        return choose(cost=cost, infeasible=infeasible, shape=shape)

    with monkeypatch.context() as m:
        m.setattr(chain.gearbox_stage, "choose", spy)
        ref = qsim.simulate(veh, cyc)
    args = gear_kernel.arguments(veh, discretise(cyc))
    cost, bad = np.empty(seen["cost"].shape), np.empty(seen["cost"].shape, dtype=bool)
    gear_kernel.min_fuel(*args, cost, bad, np.empty(cost.shape[1], dtype=np.intp))
    np.testing.assert_array_equal(bad, seen["bad"])
    computed = np.isfinite(cost)  # (+inf: a gear infeasible anyway, its fuel skipped)
    assert np.all(bad[~computed])
    assert computed.any(axis=0).all()  # (a cost in every interval: where none was, the complete pass ran)
    ref_cost = seen["cost"][computed]
    assert np.all(np.abs(cost[computed] - ref_cost) <= TIE * (1.0 + np.abs(ref_cost)))
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    assert gear_kernel.arguments(veh, discretise(cyc)) is not None  # (the pass applies to this car)

    def no_candidates(*_):
        raise AssertionError("the candidate pass ran although the compiled choice was on")

    with monkeypatch.context() as m:
        m.setattr(chain, "take", no_candidates)
        got = qsim.simulate(veh, cyc)
    return ref, got, np.array(seen["cost"])


@pytest.mark.parametrize("cycle_name", CYCLES)
def test_compiled_choice_is_the_array_choice_on_every_bundled_cycle(cycle_name, monkeypatch):
    veh = qsim.load_vehicle("midsize_conventional")
    ref, got, cost = _both(veh, qsim.load_cycle(cycle_name), monkeypatch)
    assert np.unique(np.asarray(ref.flows.gear)).size > 1 or cycle_name == "tsdc_trip_42648"
    assert_close_run(ref, got, cost)


def _engine_pairs():
    names = [n for n in bundled_names("maps") if n.startswith("FC_") and n.endswith("_fuel")]
    assert len(names) >= 5
    return [(n, n[: -len("_fuel")] + "_envelope") for n in names]


@pytest.mark.parametrize("fuel_map,envelope", _engine_pairs())
def test_compiled_choice_with_every_bundled_engine_map(fuel_map, envelope, monkeypatch):
    """Other grids: uniform and non-uniform axes, envelopes off the fuel map's speed axis; a small
    engine also misses the trace where no gear is feasible (the complete second pass)."""
    veh = qsim.load_vehicle("midsize_conventional", {"engine.fuel_map": fuel_map, "engine.envelope": envelope,
                                                     "engine.idle_speed_radps": 80.0})
    for name in ("udds", "us06"):
        ref, got, cost = _both(veh, qsim.load_cycle(name), monkeypatch)
        assert_close_run(ref, got, cost)


OPTIONS = {
    "no fuel cut": {"engine.fuel_cut": False},
    "idle fuel rate": {"engine.idle_fuel_rate_gps": 0.25},
    "start-stop": {"engine.stop_at_standstill": True},
    "launch speed": {"engine.launch_speed_radps": 120.0},
    "scaled engine": {"engine.peak_power_w": 60e3},
    "engine too small for the cycle": {"engine.peak_power_w": 25e3},
    "no adhesion limit": {"wheel.adhesion_coefficient": None},
    "adhesion limited": {"wheel.adhesion_coefficient": 0.25},
    "spin losses": {"gearbox.spin_loss_w": 150.0, "final_drive.spin_loss_w": 80.0},
    "efficiency per gear": {"gearbox.efficiency": [0.95, 0.96, 0.97, 0.98, 0.975]},
    "direct final drive": {"final_drive.ratio": 1.0, "final_drive.efficiency": 1.0,
                           "gearbox.ratios": [12.5, 7.0, 4.7, 3.5, 2.7]},
    "regeneration from a speed": {"brakes.regen_min_speed_mps": 3.0},
    "coast-down road load": {"road_load": {"model": "coastdown", "a_n": 130.0,
                                           "b_nspm": 2.5, "c_ns2pm2": 0.42}},
    "no accessories": {"accessories.electrical_power_w": 0.0, "accessories.mechanical_power_w": 0.0},
}


@pytest.mark.parametrize("option", OPTIONS)
def test_compiled_choice_with_each_option(option, monkeypatch):
    veh = qsim.load_vehicle("midsize_conventional", OPTIONS[option])
    for name in ("udds", "us06", "nycc"):
        ref, got, cost = _both(veh, qsim.load_cycle(name), monkeypatch)
        assert_close_run(ref, got, cost)
    if option == "engine too small for the cycle":
        assert ref.summary()["trace_miss_s"] > 0  # (the case the complete pass is for)


def test_compiled_choice_on_grade_and_wind(monkeypatch):
    base = qsim.load_cycle("us06")
    t = base.time_s
    hilly = replace(base, grade=0.06 * np.sin(t / 40.0), wind_mps=4.0 * np.cos(t / 25.0))
    veh = qsim.load_vehicle("midsize_conventional")
    ref, got, cost = _both(veh, hilly, monkeypatch)
    assert_close_run(ref, got, cost)


def test_compiled_choice_with_a_clipping_fuel_map(monkeypatch):
    """Engine maps extrapolate; a map that clips (the other policy the pass repeats) as well."""
    veh = qsim.load_vehicle("midsize_conventional")
    e = veh.engine
    clipping = replace(veh, engine=replace(e, fuel_map=e.fuel_map.with_policy("clip")))
    ref, got, cost = _both(clipping, qsim.load_cycle("us06"), monkeypatch)
    assert_close_run(ref, got, cost)


def test_compiled_choice_falls_back_where_it_does_not_apply(monkeypatch):
    """An alternator power net, auxiliaries or stacked variants: the array pass runs (and the same run)."""
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    net = qsim.load_vehicle("midsize_conventional_powernet")
    iv = discretise(qsim.load_cycle("udds"))
    stacked = replace(iv, speed_mps=iv.speed_mps[None, :])
    assert gear_kernel.arguments(qsim.load_vehicle("midsize_conventional"), stacked) is None
    compiled = qsim.simulate(net, "udds")
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    assert_same_run(qsim.simulate(net, "udds"), compiled)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mass=st.floats(900.0, 2600.0), cd=st.floats(0.22, 0.45), scale=st.floats(0.5, 1.6),
       top=st.floats(0.6, 0.9), start=st.integers(0, 1000), length=st.integers(2, 369))
def test_compiled_choice_for_random_vehicles(mass, cd, scale, top, start, length, monkeypatch):
    veh = qsim.load_vehicle("midsize_conventional", {
        "chassis.mass_kg": mass, "road_load.drag_coefficient": cd, "engine.peak_power_w": 95e3 * scale,
        "gearbox.ratios": [3.45, 1.94, 1.29, 0.97, top]})
    udds = qsim.load_cycle("udds")
    piece = cycle(udds.time_s[start:start + length], udds.speed_mps[start:start + length], name="piece")
    ref, got, cost = _both(veh, piece, monkeypatch)
    assert_close_run(ref, got, cost)
