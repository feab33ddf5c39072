"""The compiled totals of battery-electric variants (:mod:`qsim.kernels.bev`) against the array chain.

The reference is the array chain on the same stacked variants (:func:`qsim.sweeps.groups.evaluate_stacked`
with the battery's compiled SOC solver, which the pass calls itself), and a single run per variant.
The pass calls the stages' own formulas (:mod:`qsim.kernels.compile`) with scalars where the chain calls
them with arrays, so the two agree to round-off. The tolerance, per variant:

* every interval's energy on every line (power × Δt; the audit lines, the regenerated and the traction
  power) within 1e-12 of the run's throughput (:attr:`qsim.core.audit.Audit.throughput_j`, the energy
  that passes through the car): round-off of the stages' sums is ~1e-16 of their terms, and no
  term of a line exceeds the throughput;
* the battery's lines (and the SOC) within 10× the SOC solver's tolerance :data:`SOC_TOL` (the
  solver stops within that share of each interval's current, and a bus demand differing by round-off
  may stop it one iteration apart), relative to the interval's chemical power (the line's scale);
* the totals within 1e-12 of the throughput (the summation order differs: a sequential sum against a
  matrix–vector product);
* which variants miss the trace: the same (the limit checks keep 1e-9 margins, far above round-off).

Checked for both bundled vehicles the pass applies to, on every bundled cycle, with each option it
repeats, on grade and wind, where variants miss the trace, and for random variants.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qsim
from builders import cycle
from qsim.core.cycle import discretise
from qsim.core.maps import Map2D
from qsim.io.resources import bundled_names
from qsim.sweeps import groups as G
from qsim.sweeps.summaries import summary_columns

pytest.importorskip("numba")

from qsim.kernels import bev as bev_kernel

CYCLES = bundled_names("cycles")
AUDIT_LINES = bev_kernel.LINES[:13]
#: lines the battery model computes (held to the SOC solver's tolerance)
BATTERY_LINES = ("battery_internal", "battery_coulombic", "battery_stored", "unserved", "chemical", "terminal",
                 "stored_magnitude")
SOC_TOL = 1e-10  # (the tolerance totals_pass hands qsim.kernels.rint.soc_path)
REL = 1e-12  # of the throughput
pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaIRAssumptionWarning")


def assert_lines_close(got, ref, dt, throughput, chemical, name):
    """``got`` and ``ref`` (M, T) powers of line ``name`` within the module's tolerance."""
    floor = REL * throughput[:, None]
    err = np.abs(got - ref) * dt
    if name in BATTERY_LINES:
        bound = floor + 10 * SOC_TOL * np.abs(chemical) * dt
    else:
        bound = floor
    worst = np.unravel_index(np.argmax(err - bound), err.shape)
    assert np.all(err <= bound), (name, worst, got[worst], ref[worst])


def _group(name, variants, extra=None):
    """The variants (dicts of overrides on ``name``, plus ``extra`` for all) stacked in one group."""
    vehs = [qsim.load_vehicle(name, {**(extra or {}), **v}) for v in variants]
    groups = G.group_vehicles(vehs, list(range(len(vehs))))
    assert len(groups) == 1
    return groups[0]


SIZES = [{"chassis.mass_kg": 1300.0, "motor.peak_power_w": 60e3},
         {"chassis.mass_kg": 1550.0, "motor.peak_power_w": 95e3},
         {"chassis.mass_kg": 1800.0, "motor.peak_power_w": 120e3}]
BOLT_SIZES = [{"chassis.mass_kg": 1500.0, "motor.peak_torque_nm": 280.0},
              {"chassis.mass_kg": 1800.0, "motor.peak_torque_nm": 400.0}]


def _sizes(name):
    return BOLT_SIZES if name == "bolt_ev_coastdown" else SIZES


def _check_lines(group, cyc, monkeypatch):
    """Every interval's lines from the pass equal the array chain's; returns (pass totals, missed,
    array flows, array audit)."""
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    veh, m = group.vehicle()
    iv = discretise(cyc)
    flows, au = G.evaluate_stacked(veh, m, iv)
    got = bev_kernel.totals(veh, iv, m, trace=True)
    assert got is not None, "the pass does not apply to this vehicle"
    tot, missed, lines = got
    shape = (m, iv.n)
    ref = dict(flows.power_w)
    b = flows.battery
    ref.update(chemical=b.chemical_power_w, terminal=b.terminal_power_w,
               regen=np.maximum(-flows.motor.mech_power_w, 0.0), traction=np.maximum(flows.wheel.power_w, 0.0),
               stored_magnitude=np.abs(b.stored_power_w))
    assert set(flows.power_w) == set(AUDIT_LINES)  # (a line the chain adds must be added to the pass)
    throughput = np.broadcast_to(au.throughput_j, (m,))
    dt = np.asarray(iv.dt_s, dtype=float).reshape(1, -1)
    chemical = np.broadcast_to(b.chemical_power_w, shape)
    # variants whose pack the array chain held at its SOC window (qsim.battery.limits): the pass
    # does not hold it, and hands them to the array chain (flagged, like a trace miss)
    soc = np.broadcast_to(b.soc, shape)
    empty = (np.broadcast_to(b.unserved_w, shape) > 0) & (soc <= veh.battery.soc_min + 1e-12)
    held = (np.broadcast_to(b.rejected_w, shape) > 0).any(axis=-1) | empty.any(axis=-1)
    array_missed = np.broadcast_to(flows.limits.missed, shape).any(axis=-1)
    np.testing.assert_array_equal(missed[~held], array_missed[~held])
    assert missed[held].all()
    keep = ~held
    for k in bev_kernel.LINES if keep.any() else ():
        assert_lines_close(lines[k][keep], np.broadcast_to(ref[k], shape)[keep], dt, throughput[keep], chemical[keep], k)
    np.testing.assert_allclose(tot["soc_end"][keep], soc[keep, -1], rtol=0, atol=10 * SOC_TOL)
    for k in AUDIT_LINES:
        tol = REL * throughput + (10 * SOC_TOL * np.abs(tot["chemical_j"]) if k in BATTERY_LINES else 0.0)
        assert np.all((np.abs(tot[f"{k}_j"] - np.broadcast_to(au.energy_j[k], (m,))) <= tol)[keep]), k
    return tot, missed, flows, au


def _check_sweep(group, cyc, monkeypatch):
    """The group's columns with the pass (and the array chain for variants that miss the trace)
    against the array chain's columns and one single run per variant."""
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    got, got_err = G.evaluate_group(group, cyc)
    ref, ref_err = G.evaluate_group(group, cyc, compiled=False)
    assert got_err == ref_err == {}
    for c in summary_columns():
        a, b = got[c], ref[c]
        if a.dtype == object:
            assert list(a) == list(b), c
        elif c == "balance_residual_j":  # round-off of ~1e7 J, both
            assert np.all(np.abs(a) < REL * got["throughput_j"]), c
        else:  # energies to 1e-12 of the throughput (the battery's to 10× the SOC solver's tolerance of it)
            battery = "battery" in c or c.startswith(("soc", "electric", "source_unserved"))
            if c.endswith("_j"):
                atol = (REL + (10 * SOC_TOL if battery else 0.0)) * ref["throughput_j"]
                assert np.all((np.abs(a - b) <= atol) | (np.isnan(a) & np.isnan(b))), c  # (NaN: not defined, both)
            else:  # (rates, the SOC, the trace-miss figures)
                np.testing.assert_allclose(a, b, rtol=10 * SOC_TOL if battery else REL, atol=10 * SOC_TOL, err_msg=c)
    return got


@pytest.mark.parametrize("cycle_name", CYCLES)
@pytest.mark.parametrize("name", ["compact_bev", "bolt_ev_coastdown"])
def test_lines_equal_the_array_chain_on_every_bundled_cycle(name, cycle_name, monkeypatch):
    group = _group(name, _sizes(name))
    _check_lines(group, qsim.load_cycle(cycle_name), monkeypatch)


OPTIONS = {
    "geared (one gear, losses)": {"gearbox": {"ratios": [1.4], "efficiency": 0.975, "spin_loss_w": 40.0}},
    "final drive spin loss": {"final_drive.spin_loss_w": 60.0},
    "direct final drive": {"final_drive.ratio": 1.0, "final_drive.efficiency": 1.0,
                           "gearbox": {"ratios": [7.9], "efficiency": 0.97}},
    "motor power and speed limits": {"motor.max_power_w": 55e3, "motor.max_regen_power_w": 30e3,
                                     "motor.max_speed_radps": 700.0},
    "extrapolating motor map": {"motor.out_of_range": "extrapolate"},
    "regeneration limits": {"brakes.regen_max_torque_nm": 90.0, "brakes.regen_max_power_w": 20e3,
                            "brakes.regen_min_speed_mps": 0.0, "brakes.regen_share": 0.8},
    "battery limits": {"battery.max_current_a": 120.0, "battery.min_cell_voltage_v": 3.55,
                       "battery.max_cell_voltage_v": 4.1, "battery.max_charge_power_w": 8e3,
                       "battery.max_discharge_power_w": 40e3},
    "nearly empty pack": {"battery.soc_init": 0.12, "battery.soc_min": 0.1},
    "coulombic efficiency": {"battery.coulombic_efficiency": 0.97},
    "no adhesion limit": {"wheel.adhesion_coefficient": None},
    "adhesion limited": {"wheel.adhesion_coefficient": 0.2},
    "mechanical accessories": {"accessories.mechanical_power_w": 400.0},
    "no accessories": {"accessories.electrical_power_w": 0.0},
    "rolling resistance growing with speed": {"road_load.rolling_coefficient_spm": 4e-5},
}


@pytest.mark.parametrize("option", OPTIONS)
def test_lines_and_columns_equal_the_array_chain_with_each_option(option, monkeypatch):
    group = _group("compact_bev", SIZES, OPTIONS[option])
    misses = 0
    for name in ("udds", "us06"):
        cyc = qsim.load_cycle(name)
        _, missed, _, _ = _check_lines(group, cyc, monkeypatch)
        misses += missed.sum()
        _check_sweep(group, cyc, monkeypatch)
    if option in ("motor power and speed limits", "battery limits", "nearly empty pack", "adhesion limited"):
        assert misses > 0  # (limits that bind: the variants the array chain then evaluates)


def test_variants_of_the_pack_and_its_state(monkeypatch):
    """Per-variant pack size, initial SOC and coulombic efficiency (the pack rows of the SOC solver)."""
    group = _group("compact_bev", [{"battery.cells_series": 88, "battery.cells_parallel": 2, "battery.soc_init": 0.9,
                                    "battery.coulombic_efficiency": 0.99},
                                   {"battery.cells_series": 96, "battery.cells_parallel": 2, "battery.soc_init": 0.6,
                                    "battery.coulombic_efficiency": 0.98},
                                   {"battery.cells_series": 104, "battery.cells_parallel": 3,
                                    "battery.soc_init": 0.3, "battery.coulombic_efficiency": 0.97}])
    assert {"battery.cells_series", "soc_init"} <= set(group.leaves), group.leaves.keys()
    for name in ("udds", "hwfet"):
        _check_lines(group, qsim.load_cycle(name), monkeypatch)
        _check_sweep(group, qsim.load_cycle(name), monkeypatch)


def test_grade_and_wind(monkeypatch):
    base = qsim.load_cycle("us06")
    t = base.time_s
    hilly = replace(base, grade=0.06 * np.sin(t / 40.0), wind_mps=4.0 * np.cos(t / 25.0))
    for name in ("compact_bev", "bolt_ev_coastdown"):
        group = _group(name, _sizes(name))
        _check_lines(group, hilly, monkeypatch)
        _check_sweep(group, hilly, monkeypatch)


def test_variants_that_miss_the_trace_get_the_array_chains_figures(monkeypatch):
    """A motor too small for UDDS: those variants' trace-miss columns (shortfall, worst interval,
    limiting component) come from the array chain; each row equals its single run."""
    sizes = [{"motor.peak_power_w": p, "chassis.mass_kg": m} for p, m in ((20e3, 1700.0), (120e3, 1300.0),
                                                                           (25e3, 1500.0), (90e3, 1400.0))]
    group = _group("compact_bev", sizes)
    cyc = qsim.load_cycle("udds")
    _, missed, _, _ = _check_lines(group, cyc, monkeypatch)
    assert missed.tolist() == [True, False, True, False]
    cols = _check_sweep(group, cyc, monkeypatch)
    for k, v in enumerate(sizes):
        s = qsim.simulate(qsim.load_vehicle("compact_bev", v), cyc).summary()
        assert cols["trace_miss_limit"][k] == s["trace_miss_limit"]
        for c in ("trace_miss_s", "trace_miss_worst_shortfall_w", "battery_j", "soc_end", "loss_motor_j"):
            exp = s[c] if c in s else s["losses_j"]["motor"]
            assert cols[c][k] == pytest.approx(exp, rel=1e-12, abs=1e-6), (k, c)


def test_the_pass_is_used_by_a_sweep_and_only_when_the_compiled_solvers_are_on(monkeypatch):
    group = _group("compact_bev", SIZES)
    cyc = qsim.load_cycle("udds")
    calls = []
    real = bev_kernel.totals

    def spy(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(bev_kernel, "totals", spy)
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    G.evaluate_group(group, cyc)
    assert calls == []
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    G.evaluate_group(group, cyc)
    assert calls == [1]


@pytest.mark.parametrize("name,changes", [
    ("lev_trike", {}),  # a DC-machine model
    ("compact_bev", {"gearbox": {"ratios": [2.2, 1.0]}}),  # two gears (a choice per interval)
    ("compact_bev", {"battery.model": "rc", "battery.rc_r_ohm": [0.001], "battery.rc_tau_s": [30.0]}),
    ("compact_bev", {"auxiliaries.other.power_w": 50.0}),
])
def test_configurations_outside_the_pass_run_as_array_passes(name, changes, monkeypatch):
    group = _group(name, [{"chassis.mass_kg": m} for m in (40.0, 60.0)] if name == "lev_trike" else SIZES[:2],
                   changes)
    veh, m = group.vehicle()
    iv = discretise(qsim.load_cycle("udds"))
    assert bev_kernel.arguments(veh, iv, m) is None
    _check_sweep(group, qsim.load_cycle("udds"), monkeypatch)


def test_a_raising_map_a_loss_map_and_stacked_operating_points_are_outside_the_pass():
    veh, m = _group("compact_bev", SIZES).vehicle()
    iv = discretise(qsim.load_cycle("udds"))
    raising = replace(veh, motor=replace(veh.motor, loss_map=veh.motor.loss_map.with_policy("raise")))
    assert bev_kernel.arguments(raising, iv, m) is None
    torque_loss = Map2D(np.array([0.0, 1000.0]), np.array([-500.0, 500.0]), np.full((2, 2), 2.0), z_name="loss_torque_nm")
    assert bev_kernel.arguments(replace(veh, final_drive=replace(veh.final_drive, loss_map=torque_loss)), iv, m) is None
    assert bev_kernel.arguments(veh, replace(iv, speed_mps=iv.speed_mps[None, :]), m) is None
    assert bev_kernel.arguments(veh, iv, m) is not None


def test_variants_that_differ_in_nothing_the_pass_sees_each_get_their_totals(monkeypatch):
    """Every parameter the same for all variants (one row of parameters): each variant still gets
    the totals of its run."""
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    veh = qsim.load_vehicle("compact_bev")
    iv = discretise(qsim.load_cycle("udds"))
    one, _, _ = bev_kernel.totals(veh, iv, 1)
    three, missed, _ = bev_kernel.totals(veh, iv, 3)
    assert not missed.any()
    for k in bev_kernel.TOTALS:
        assert three[k].tolist() == [one[k][0]] * 3, k
    s = qsim.simulate(veh, "udds").summary()
    assert one["soc_end"][0] == s["soc_end"]
    assert one["motor_j"][0] == pytest.approx(s["losses_j"]["motor"], rel=1e-12)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(masses=st.lists(st.floats(900.0, 2600.0), min_size=2, max_size=4), cd=st.floats(0.2, 0.45),
       crr=st.floats(0.005, 0.015), ratio=st.floats(5.0, 11.0), eta=st.floats(0.9, 1.0),
       power=st.floats(30e3, 160e3), share=st.floats(0.3, 1.0), soc=st.floats(0.15, 0.95),
       start=st.integers(0, 1000), length=st.integers(2, 369))
def test_random_variants(masses, cd, crr, ratio, eta, power, share, soc, start, length, monkeypatch):
    extra = {"road_load.drag_coefficient": cd, "road_load.rolling_coefficient": crr, "final_drive.ratio": ratio,
             "final_drive.efficiency": eta, "brakes.regen_share": share, "battery.soc_init": soc}
    variants = [{"chassis.mass_kg": m, "motor.peak_power_w": power * (1.0 + 0.1 * k)} for k, m in enumerate(masses)]
    group = _group("compact_bev", variants, extra)
    src = qsim.load_cycle("us06" if start % 2 else "udds")
    a = min(start, src.time_s.size - 2)
    piece = cycle(src.time_s[a:a + length], src.speed_mps[a:a + length], name="piece")
    _check_lines(group, piece, monkeypatch)
