"""Vectorised variants (qsim.sweeps.variants): one array pass must give what one run per variant gives.

The reference is always ``qsim.simulate`` on a vehicle built by ``load_vehicle(name, overrides)``
— the path a user takes for a single run. Tolerance 1e-12 relative: the array pass performs the
same floating-point operations per element, and the battery's fixed-point iteration judges each
variant's row on its own and keeps the pass it converges at, as its run alone does
(``tests/test_battery_rint.py`` checks that part bit for bit).
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import qsim
from qsim.sweeps import variants as V
from qsim.core.audit import audit
from qsim.core.chain import evaluate
from qsim.core.cycle import discretise, load_cycle
from qsim.io.resources import bundled_names

RTOL = 1e-12


@pytest.fixture(scope="module")
def udds():
    return load_cycle("udds")


def _assert_rows_equal(cols, pos, summary, where=""):
    """Columns of variant ``pos`` against one Result.summary()."""
    for k in V.TOTALS:
        exp = summary[k]
        got = cols[k][pos]
        if exp is None:
            assert np.isnan(got), (where, k)
            continue
        if k == "balance_residual_j":
            # the residual is the round-off left after summing ~1e7 J (a few ulp of the throughput):
            # both must be round-off, but a batch and a single run may round differently
            assert abs(got) < 1e-12 * summary["throughput_j"] and abs(exp) < 1e-12 * summary["throughput_j"], where
            continue
        assert got == pytest.approx(exp, rel=RTOL, abs=1e-9), (where, k, got, exp)
    assert (cols["trace_miss_limit"][pos] or None) == summary["trace_miss_limit"], where
    for k, exp in summary["losses_j"].items():
        assert cols[f"loss_{k}_j"][pos] == pytest.approx(exp, rel=RTOL, abs=1e-6), (where, k)
    for k, exp in summary["sources_j"].items():
        assert cols[f"source_{k}_j"][pos] == pytest.approx(exp, rel=RTOL, abs=1e-6), (where, k)
    for g, exp in summary["loss_groups_j"].items():
        assert cols[f"loss_group_{g}_j"][pos] == pytest.approx(exp, rel=RTOL, abs=1e-6), (where, g)


def _run_plan(base, keys, values, codes, cycle, direct=False):
    plan = V.make_plan(base, keys, values, codes, direct=direct)
    groups, errors = plan.build(codes)
    out = {}
    for g in groups:
        cols, errs = V.evaluate_group(g, cycle)
        assert not errs
        for pos, i in enumerate(g.index):
            out[i] = (cols, pos)
    return plan, groups, errors, out


def _check_against_simulate(base, plan, codes, out, cycle, rows):
    for r in rows:
        veh = qsim.load_vehicle(base, plan.overrides(codes[r]))
        cols, pos = out[r]
        _assert_rows_equal(cols, pos, qsim.simulate(veh, cycle).summary(), where=(r, plan.overrides(codes[r])))


def test_mass_and_motor_size_grid_equals_per_variant_runs(udds):
    # the benchmark's sweep: mass and motor size together, so no stage's work is shared
    base = qsim.load_vehicle("compact_bev")
    keys = ("chassis.mass_kg", "motor.peak_power_w")
    values = [list(np.linspace(1300.0, 2050.0, 10)), list(np.linspace(40e3, 140e3, 10))]
    codes = np.array([(i, j) for i in range(10) for j in range(10)])
    plan, groups, errors, out = _run_plan(base, keys, values, codes, udds)
    assert plan.mode == "table", plan.reason  # built from one probe per value, composition verified
    assert len(groups) == 1 and not errors  # one array pass
    assert set(plan.touched_by) >= {"road.mass_kg", "wheel.driven_mass_kg", "motor.torque_scale"}
    _check_against_simulate(base, plan, codes, out, udds, range(len(codes)))
    # the small motors miss the trace: the vectorised trace-miss columns are exercised too
    assert any(out[r][0]["trace_miss_s"][out[r][1]] > 0 for r in range(len(codes)))


def test_battery_size_changes_ocv_resistance_and_mass(udds):
    # cells_series scales OCV and resistance, cells_parallel capacity and resistance; with a cell
    # mass both change the test mass (bilinearly: composing it additively would be wrong)
    base = qsim.load_vehicle("compact_bev", {"battery.cell_mass_kg": 0.8})
    keys = ("battery.cells_series", "battery.cells_parallel", "battery.soc_init")
    values = [[80, 96, 112], [1, 2, 3], [0.9, 0.6]]
    codes = np.array([(i, j, k) for i in range(3) for j in range(3) for k in range(2)])
    plan, groups, errors, out = _run_plan(base, keys, values, codes, udds)
    assert len(groups) == 1 and not errors
    _check_against_simulate(base, plan, codes, out, udds, range(len(codes)))


def test_bilinear_leaf_is_caught_by_the_verification(udds):
    base = qsim.load_vehicle("compact_bev", {"battery.cell_mass_kg": 0.8})
    keys = ("battery.cells_series", "battery.cells_parallel")
    values = [list(range(80, 120, 2)), [1, 2, 3, 4, 5, 6]]
    codes = np.array([(i, j) for i in range(len(values[0])) for j in range(6)])
    plan = V.make_plan(base, keys, values, codes)
    # road.mass_kg = chassis + m_cell·n_s·n_p: the sampled variants built from the file disagree
    # with the additive composition, so the plan builds every variant
    assert plan.mode == "direct" and "road.mass_kg" in plan.reason


def test_conventional_and_structure_changes(udds):
    # final_drive.ratio changes the per-gear rotating mass (an array): one group per ratio;
    # the drag coefficient is stacked within each group
    base = qsim.load_vehicle("midsize_conventional")
    keys = ("final_drive.ratio", "road_load.drag_coefficient", "chassis.mass_kg")
    values = [[3.2, 3.63, 4.1], [0.28, 0.34], [1200.0, 1500.0]]
    codes = np.array([(i, j, k) for i in range(3) for j in range(2) for k in range(2)])
    plan, groups, errors, out = _run_plan(base, keys, values, codes, udds)
    assert len(groups) == 3 and all(len(g.index) == 4 for g in groups)
    _check_against_simulate(base, plan, codes, out, udds, range(len(codes)))


def test_a_shift_schedule_sweep_evaluates_one_gear_and_equals_per_variant_runs(udds):
    # with a shift schedule the gear is known before the run: the array pass evaluates that gear
    # only (no candidate axis; a variant is one row of T elements, so more of them share a pass),
    # with engine size, mass and drag stacked — including engine-only variants, whose road and
    # driveline flows are the same for every row ((1, T) arrays)
    base = qsim.load_vehicle("midsize_conventional", {"gearbox.shift": "schedule",
                                                      "gearbox.upshift_speeds_mps": [6.7, 11.2, 17.9, 20.1]})
    assert V.chunk_size(base, udds.time_s.size - 1) == V.CHUNK_ELEMENTS // (udds.time_s.size - 1)
    keys = ("engine.peak_power_w", "chassis.mass_kg", "road_load.drag_coefficient")
    values = [[70e3, 95e3, 120e3], [1200.0, 1500.0], [0.28, 0.34]]
    codes = np.array([(i, j, k) for i in range(3) for j in range(2) for k in range(2)])
    plan, groups, errors, out = _run_plan(base, keys, values, codes, udds)
    assert len(groups) == 1 and not errors
    _check_against_simulate(base, plan, codes, out, udds, range(len(codes)))
    plan, groups, errors, out = _run_plan(base, keys[:1], values[:1], codes[:3, :1], udds)
    _check_against_simulate(base, plan, codes[:3, :1], out, udds, range(3))


def test_other_map_file_is_a_separate_group(udds):
    base = qsim.load_vehicle("compact_bev")
    keys = ("motor.efficiency_map", "motor.envelope", "chassis.mass_kg")
    values = [["MC_AC75_eff", "MC_PM100_UQM_eff"], ["MC_AC75_envelope", "MC_PM100_UQM_envelope"], [1400.0, 1600.0]]
    codes = np.array([(0, 0, 0), (0, 0, 1), (1, 1, 0), (1, 1, 1)])  # maps zipped, mass crossed
    plan, groups, errors, out = _run_plan(base, keys, values, codes, udds, direct=True)
    assert sorted(len(g.index) for g in groups) == [2, 2]
    _check_against_simulate(base, plan, codes, out, udds, range(4))


def test_sampled_variants_are_built_each(udds):
    base = qsim.load_vehicle("compact_bev")
    rng = np.random.default_rng(3)
    n = 12
    keys = ("chassis.mass_kg", "road_load.drag_coefficient", "accessories.electrical_power_w")
    values = [list(rng.uniform(1300, 1800, n)), list(rng.uniform(0.25, 0.33, n)), list(rng.uniform(100, 900, n))]
    codes = np.repeat(np.arange(n)[:, None], 3, axis=1)
    plan, groups, errors, out = _run_plan(base, keys, values, codes, udds)
    assert plan.mode == "direct" and len(groups) == 1
    _check_against_simulate(base, plan, codes, out, udds, range(n))


def test_invalid_variants_record_their_error_like_load_vehicle():
    base = qsim.load_vehicle("compact_bev")
    keys = ("battery.soc_min", "battery.soc_max", "chassis.mass_kg")
    values = [[0.1, 0.5], [0.4, 0.95], [1400.0, -5.0, 1500.0, 1600.0, 1700.0, 1800.0]]
    codes = np.array([(i, j, k) for i in range(2) for j in range(2) for k in range(6)])
    plan = V.make_plan(base, keys, values, codes)
    groups, errors = plan.build(codes)
    for r, code in enumerate(codes):
        try:
            qsim.load_vehicle(base, plan.overrides(code))
            assert r not in errors
        except qsim.QsimError as exc:
            assert errors[r] == exc.message  # the same message as a single run
    assert sum(len(g.index) for g in groups) + len(errors) == len(codes)
    assert any("soc_min" in e for e in errors.values()) and any("mass_kg" in e for e in errors.values())


def _errors_like_load_vehicle(base, keys, values, codes):
    plan = V.make_plan(base, keys, values, codes)
    assert plan.mode == "table", plan.reason
    groups, errors = plan.build(codes)
    for r, code in enumerate(codes):
        try:
            qsim.load_vehicle(base, plan.overrides(code))
            assert r not in errors, (r, errors.get(r))
        except qsim.QsimError as exc:
            assert errors.get(r) == exc.message, r  # the same message as a single run
    assert sum(len(g.index) for g in groups) + len(errors) == len(codes)
    return errors


def test_schema_checks_that_couple_sections_are_validated_together():
    # the series hybrid's thermostat thresholds must lie in the battery's SOC window: a file-level
    # check across two sections (variants.COUPLED_SECTIONS), invalid only in some combinations
    base = qsim.load_vehicle("series_hev")
    keys = ("battery.soc_min", "control.thermostat.soc_low", "chassis.mass_kg")
    # (the reference variant, the first, has the lowest soc_min and the highest soc_low: each section
    # alone with the reference's other one is valid, so only a joint check finds the bad ones)
    values = [[0.2, 0.3, 0.45, 0.48], [0.6, 0.35, 0.5], [1150.0 + 25.0 * k for k in range(12)]]  # (≤ 0.5 = PF soc_low)
    codes = np.array([(i, j, k) for i in range(4) for j in range(3) for k in range(12)])
    errors = _errors_like_load_vehicle(base, keys, values, codes)
    assert errors and all("soc_low" in e for e in errors.values())
    bad = {r for r, c in enumerate(codes) if values[0][c[0]] > values[1][c[1]]}
    assert set(errors) == bad  # exactly the combinations with soc_low below soc_min
    # a coast-down car may leave chassis.mass_kg out only with a road_load.test_mass_kg
    base = qsim.load_vehicle("bolt_ev_coastdown")
    keys = ("road_load.test_mass_kg", "chassis.cargo_mass_kg", "motor.peak_torque_nm")
    values = [[1757.67, -1.0, 1800.0, 1850.0], [0.0, 50.0, 100.0, 150.0, 200.0], [300.0 + 10.0 * k for k in range(8)]]
    codes = np.array([(i, j, k) for i in range(4) for j in range(5) for k in range(8)])
    errors = _errors_like_load_vehicle(base, keys, values, codes)
    assert set(errors) == {r for r, c in enumerate(codes) if c[0] == 1}


def test_validation_factorises_over_sections_only_where_the_schema_allows():
    assert V.section_groups(("chassis.mass_kg", "motor.peak_power_w", "road_load.drag_coefficient",
                             "control.thermostat.soc_low", "battery.cells_parallel")) == [[0, 2], [1], [3, 4]]
    assert V.section_groups(("chassis.mass_kg", "powertrain")) is None  # a file-level key: per variant
    # every file-level check of the schema is one whose coupling COUPLED_SECTIONS lists; a new one
    # must be added there (or the sweep's validation may miss an invalid combination)
    from qsim.io import schema

    decorators = schema.VehicleSpec.__pydantic_decorators__
    assert set(decorators.model_validators) == {"_components"}
    assert not decorators.field_validators


def test_a_variant_failing_in_the_chain_does_not_stop_the_others(udds, monkeypatch):
    base = qsim.load_vehicle("compact_bev")
    g = V.group_vehicles([qsim.load_vehicle(base, {"chassis.mass_kg": m}) for m in (1400.0, 1500.0, 1600.0)],
                         [0, 1, 2])[0]
    real = V.evaluate

    def flaky(veh, iv, soc):  # the 1500 kg variant raises, alone or in a batch
        if np.any(np.asarray(veh.road.mass_kg) == 1500.0 + 136.0):
            raise qsim.QsimError("boom")
        return real(veh, iv, soc)

    monkeypatch.setattr(V, "evaluate", flaky)
    cols, errors = V.evaluate_group(g, udds)
    assert errors == {1: "boom"}
    assert np.isnan(cols["battery_j"][1]) and np.isfinite(cols["battery_j"][[0, 2]]).all()


def test_a_leaf_the_chain_cannot_stack_is_found_and_split(udds, monkeypatch):
    base = qsim.load_vehicle("compact_bev")
    vehicles = [qsim.load_vehicle(base, {"road_load.drag_coefficient": c, "chassis.mass_kg": m})
                for c in (0.26, 0.3) for m in (1400.0, 1600.0)]
    g = V.group_vehicles(vehicles, [0, 1, 2, 3])[0]
    real = V.evaluate

    def picky(veh, iv, soc):  # a chain that only takes a scalar drag coefficient
        if np.ndim(veh.road.drag_coefficient):
            raise ValueError("the truth value of an array is ambiguous")
        return real(veh, iv, soc)

    monkeypatch.setattr(V, "evaluate", picky)
    monkeypatch.setattr(V, "_learned_unstackable", set())
    cols, errors = V.evaluate_group(g, udds)
    assert not errors and "road.drag_coefficient" in V._learned_unstackable
    monkeypatch.setattr(V, "evaluate", real)
    for pos, veh in enumerate(vehicles):
        _assert_rows_equal(cols, pos, qsim.simulate(veh, udds).summary())


def _check_fallback_path(base):
    """A powertrain whose chain takes no variant axis (the series hybrid's strategies decide
    sequentially along the trace) is evaluated one variant at a time: the plan still groups the
    variants, evaluate_group runs them in chunks of one, and each row must equal simulate()."""
    udds = load_cycle("udds")
    keys = ("chassis.mass_kg", "motor.peak_power_w")
    values = [[base.raw["chassis"]["mass_kg"] * f for f in (0.9, 1.1)],
              [base.raw["motor"]["peak_power_w"] * f for f in (0.9, 1.2)]]
    codes = np.array([(i, j) for i in range(2) for j in range(2)])
    plan, groups, errors, out = _run_plan(base, keys, values, codes, udds)
    assert not errors and sorted(i for g in groups for i in g.index) == list(range(len(codes)))
    _check_against_simulate(base, plan, codes, out, udds, range(len(codes)))
    fuel = [out[r][0]["fuel_g"][out[r][1]] for r in range(len(codes))]
    assert all(f > 0 for f in fuel) and len(set(fuel)) == len(fuel)  # the variants really differ


def _numeric_leaves(veh):
    for path, v in V.leaves(veh).items():
        if V.stackable(path, v) and np.isfinite(float(v)):
            yield path, v


@pytest.mark.parametrize("name", bundled_names("vehicles"))
def test_every_numeric_leaf_broadcasts(name):
    """Guards UNSTACKABLE: every numeric stage parameter not listed there must give, stacked over
    three variants, what three separate evaluations give (when the chain changes, this test names
    the parameter that no longer broadcasts)."""
    veh = qsim.load_vehicle(name)
    if veh.powertrain not in V.VECTORISED_POWERTRAINS:
        _check_fallback_path(veh)
        return
    iv = discretise(load_cycle("udds"))
    bad = []
    for path, v in _numeric_leaves(veh):
        if isinstance(v, (int, np.integer)):  # counts (cells in series …) stay integers
            vals = [int(v), int(v) + 1, int(v) + 2]
        else:
            vals = [v, v * 0.98, v * 0.96] if v != 0 else [0.0, 0.01, 0.02]
        try:
            single = []
            for x in vals:
                f = evaluate(V.with_leaves(veh, {path: x}), iv, None)
                single.append(audit(f.power_w, iv.dt_s).energy_j)
        except qsim.QsimError:
            continue  # this perturbation is not a valid vehicle on its own
        batch = V.with_leaves(veh, {path: V.stacked(vals, path)})
        for narrow in (False, True):
            try:
                flows, au = V.evaluate_stacked(batch, 3, iv, narrow=narrow)
            except (ValueError, TypeError, IndexError) as exc:
                if not narrow:  # (1, T) operating points may raise: evaluate_group then broadcasts
                    bad.append(f"{path}: {type(exc).__name__}: {exc}")
                continue
            for line in single[0]:  # but whatever runs must be right
                got = np.broadcast_to(au.energy_j[line], (3,))
                exp = np.array([s[line] for s in single])
                if not np.allclose(got, exp, rtol=RTOL, atol=1e-6):
                    bad.append(f"{path} (narrow={narrow}): line {line} differs ({got} vs {exp})")
                    break
    assert not bad, "leaves that no longer broadcast (add them to qsim.sweeps.variants.UNSTACKABLE or UNSTACKABLE_PREFIXES):\n" + "\n".join(bad)


def test_chunks_bound_the_memory(udds):
    """Peak memory of evaluate_group is set by the chunk, not by the number of variants."""
    base = qsim.load_vehicle("compact_bev")

    def peak(n):
        g = V.Group(template=base, index=list(range(n)),
                    leaves={"road.mass_kg": list(np.linspace(1400, 1800, n)),
                            "wheel.driven_mass_kg": list(0.58 * np.linspace(1400, 1800, n))})
        tracemalloc.start()
        V.evaluate_group(g, udds, chunk=32)
        p = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return p

    small, large = peak(32), peak(320)
    assert large < 1.25 * small  # ten times the variants, about the same peak
    assert V.chunk_size(base, udds.time_s.size - 1) * (udds.time_s.size - 1) <= V.CHUNK_ELEMENTS
