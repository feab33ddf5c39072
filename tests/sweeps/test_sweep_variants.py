"""Vectorised variants (qsim.sweeps.stack, groups, plan): one array pass must give what one run per variant gives.

The reference is always ``qsim.simulate`` on a vehicle built by ``load_vehicle(name, overrides)``
— the path a user takes for a single run. Tolerance 1e-12 relative: the array pass performs the
same floating-point operations per element, and the battery's fixed-point iteration judges each
variant's row on its own and keeps the pass it converges at, as its run alone does
(``tests/battery/test_battery_rint.py`` checks that part bit for bit).
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import qsim
from qsim.core.audit import audit
from qsim.core.chain import evaluate
from qsim.core.cycle import Cycle, discretise, load_cycle
from qsim.io.resources import bundled_names
from qsim.kernels import choice as kernels
from qsim.powertrains import registry
from qsim.sweeps import groups as G
from qsim.sweeps.groups import CHUNK_ELEMENTS, Group, chunk_size, evaluate_group, evaluate_stacked, group_vehicles
from qsim.sweeps.plan import make_plan, section_groups
from qsim.sweeps.stack import NARROW_NEEDS, leaves, narrow, stackable, stacked, unstackable, with_leaves
from qsim.sweeps.summaries import TOTALS

RTOL = 1e-12


@pytest.fixture(scope="module")
def udds():
    return load_cycle("udds")


def _assert_rows_equal(cols, pos, summary, where=""):
    """Columns of variant ``pos`` against one Result.summary()."""
    for k in TOTALS:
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
    plan = make_plan(base, keys, values, codes, direct=direct)
    groups, errors = plan.build(codes)
    out = {}
    for g in groups:
        cols, errs = evaluate_group(g, cycle)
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
    plan = make_plan(base, keys, values, codes)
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
    plan, groups, _errors, out = _run_plan(base, keys, values, codes, udds)
    assert len(groups) == 3 and all(len(g.index) == 4 for g in groups)
    _check_against_simulate(base, plan, codes, out, udds, range(len(codes)))


def test_a_shift_schedule_sweep_evaluates_one_gear_and_equals_per_variant_runs(udds):
    # with a shift schedule the gear is known before the run: the array pass evaluates that gear
    # only (no candidate axis; a variant is one row of T elements, so more of them share a pass),
    # with engine size, mass and drag stacked — including engine-only variants, whose road and
    # driveline flows are the same for every row ((1, T) arrays)
    base = qsim.load_vehicle("midsize_conventional", {"gearbox.shift": "schedule",
                                                      "gearbox.upshift_speeds_mps": [6.7, 11.2, 17.9, 20.1]})
    assert chunk_size(base, udds.time_s.size - 1) == CHUNK_ELEMENTS // (udds.time_s.size - 1)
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
    plan, groups, _errors, out = _run_plan(base, keys, values, codes, udds, direct=True)
    assert sorted(len(g.index) for g in groups) == [2, 2]
    _check_against_simulate(base, plan, codes, out, udds, range(4))


def test_sampled_variants_are_built_each(udds):
    base = qsim.load_vehicle("compact_bev")
    rng = np.random.default_rng(3)
    n = 12
    keys = ("chassis.mass_kg", "road_load.drag_coefficient", "accessories.electrical_power_w")
    values = [list(rng.uniform(1300, 1800, n)), list(rng.uniform(0.25, 0.33, n)), list(rng.uniform(100, 900, n))]
    codes = np.repeat(np.arange(n)[:, None], 3, axis=1)
    plan, groups, _errors, out = _run_plan(base, keys, values, codes, udds)
    assert plan.mode == "direct" and len(groups) == 1
    _check_against_simulate(base, plan, codes, out, udds, range(n))


def test_invalid_variants_record_their_error_like_load_vehicle():
    base = qsim.load_vehicle("compact_bev")
    keys = ("battery.soc_min", "battery.soc_max", "chassis.mass_kg")
    values = [[0.1, 0.5], [0.4, 0.95], [1400.0, -5.0, 1500.0, 1600.0, 1700.0, 1800.0]]
    codes = np.array([(i, j, k) for i in range(2) for j in range(2) for k in range(6)])
    plan = make_plan(base, keys, values, codes)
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
    plan = make_plan(base, keys, values, codes)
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
    # check across two sections (plan.COUPLED_SECTIONS), invalid only in some combinations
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
    assert section_groups(("chassis.mass_kg", "motor.peak_power_w", "road_load.drag_coefficient",
                           "control.thermostat.soc_low", "battery.cells_parallel")) == [[0, 2], [1], [3, 4]]
    assert section_groups(("chassis.mass_kg", "powertrain")) is None  # a file-level key: per variant
    # every file-level check of the schema is one whose coupling COUPLED_SECTIONS lists; a new one
    # must be added there (or the sweep's validation may miss an invalid combination)
    from qsim.io import schema

    decorators = schema.VehicleSpec.__pydantic_decorators__
    assert set(decorators.model_validators) == {"_components"}
    assert not decorators.field_validators


def test_a_variant_failing_in_the_chain_does_not_stop_the_others(udds, monkeypatch):
    base = qsim.load_vehicle("compact_bev")
    g = group_vehicles([qsim.load_vehicle(base, {"chassis.mass_kg": m}) for m in (1400.0, 1500.0, 1600.0)],
                       [0, 1, 2])[0]
    real = G.evaluate

    def flaky(veh, iv, soc):  # the 1500 kg variant raises, alone or in a batch
        if np.any(np.asarray(veh.road.mass_kg) == 1500.0 + 136.0):
            raise qsim.QsimError("boom")
        return real(veh, iv, soc)

    monkeypatch.setattr(G, "evaluate", flaky)
    cols, errors = evaluate_group(g, udds)
    assert errors == {1: "boom"}
    assert np.isnan(cols["battery_j"][1]) and np.isfinite(cols["battery_j"][[0, 2]]).all()


def test_a_stacked_pass_that_raises_is_a_bug_not_a_slower_run(udds, monkeypatch):
    # a stage that no longer broadcasts one of the stacked leaves must fail the sweep, not be
    # remembered as structure (the declaration in qsim.sweeps.stack is knowledge, not a guess)
    base = qsim.load_vehicle("compact_bev")
    vehicles = [qsim.load_vehicle(base, {"road_load.drag_coefficient": c, "chassis.mass_kg": m})
                for c in (0.26, 0.3) for m in (1400.0, 1600.0)]
    g = group_vehicles(vehicles, [0, 1, 2, 3])[0]
    assert "road.drag_coefficient" in g.leaves
    real = G.evaluate

    def picky(veh, iv, soc):  # a chain that only takes a scalar drag coefficient
        if np.ndim(veh.road.drag_coefficient):
            raise ValueError("the truth value of an array is ambiguous")
        return real(veh, iv, soc)

    monkeypatch.setattr(G, "evaluate", picky)
    with pytest.raises(ValueError, match="truth value"):
        evaluate_group(g, udds, compiled=False)


def test_a_declared_unstackable_leaf_splits_the_variants(udds):
    # the engine's idle speed enters a Python max (declared unstackable by the conventional powertrain): one group per
    # idle speed, the mass stacked within each, built from the file or composed from probes alike
    base = qsim.load_vehicle("midsize_conventional")
    assert "engine.idle_speed_radps" in unstackable(base)
    keys = ("engine.idle_speed_radps", "chassis.mass_kg")
    values = [[75.0, 83.8, 95.0], [1200.0, 1400.0, 1600.0]]
    codes = np.array([(i, j) for i in range(3) for j in range(3)])
    for direct in (True, False):
        plan, groups, errors, out = _run_plan(base, keys, values, codes, udds, direct=direct)
        assert not errors and sorted(len(g.index) for g in groups) == [3, 3, 3]
        assert all("engine.idle_speed_radps" not in g.leaves and "road.mass_kg" in g.leaves for g in groups)
        _check_against_simulate(base, plan, codes, out, udds, range(len(codes)))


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


SOLVERS = ["numpy"] + (["numba"] if kernels.available() else [])

#: Every bundled vehicle, and the series hybrid with a rule strategy, whose variants stack when the
#: compiled solver runs it (qsim.powertrains.series_hev.stacks).
STACKING = [pytest.param(name, {}, id=name) for name in bundled_names("vehicles")] + [
    pytest.param("series_hev", {"control.strategy": "thermostat"}, id="series_hev-thermostat")]


def _short_udds() -> Cycle:
    """UDDS's first 400 s (its hill included): long enough for every stage to work, short enough to
    run every leaf of every vehicle."""
    c = load_cycle("udds")
    return Cycle(name="udds_400s", time_s=c.time_s[:401], speed_mps=c.speed_mps[:401])


def _two_values(v) -> list:
    """Two different values of a numeric leaf (counts stay integers; an unbounded limit gets a bound)."""
    if isinstance(v, (int, np.integer)):
        return [int(v), int(v) + 1]
    v = float(v)
    if not np.isfinite(v):
        return [v, 1e6]
    return [v, v * 0.98] if v != 0 else [0.0, 0.01]


def _takes_variants(veh) -> bool:
    return registry.of(veh).stacks(veh)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize(("name", "overrides"), STACKING)
def test_every_declared_stackable_leaf_stacks(name, overrides, solver):
    """Guards the declaration of qsim.sweeps.stack (``unstackable``, ``narrow``): every numeric
    stage parameter of a bundled vehicle that it does not declare unstackable must stack — two
    variants in one pass give what two single runs give, without an exception — alone (on ``(N, T)``
    operating points) and together with the test mass (on the operating points ``narrow`` chooses).
    A leaf named here must be declared there, or its stage made to broadcast."""
    with kernels.using(solver):
        veh = qsim.load_vehicle(name, overrides)
        if not _takes_variants(veh):
            _check_fallback_path(veh)
            return
        iv = discretise(_short_udds())
        lv = leaves(veh)
        declared = unstackable(veh)
        mass = _two_values(lv[NARROW_NEEDS])
        bad, checked = [], 0
        for path, v in lv.items():
            if not stackable(path, v, declared):
                continue
            for changes in ({path: _two_values(v)}, {NARROW_NEEDS: mass, path: _two_values(v)}):
                try:
                    single = []
                    for k in (0, 1):
                        f = evaluate(with_leaves(veh, {p: x[k] for p, x in changes.items()}), iv, None)
                        single.append(audit(f.power_w, iv.dt_s).energy_j)
                except qsim.QsimError:
                    continue  # this perturbation is not a valid vehicle on its own
                batch = with_leaves(veh, {p: stacked(x, p) for p, x in changes.items()})
                on_points = narrow(veh, changes)
                where = f"{path} (with {', '.join(changes)}, narrow={on_points})"
                try:
                    _, au = evaluate_stacked(batch, 2, iv, narrow=on_points)
                except Exception as exc:  # noqa: BLE001 - every failure is listed
                    bad.append(f"{where}: {type(exc).__name__}: {exc}")
                    continue
                checked += 1
                for line in single[0]:
                    got = np.broadcast_to(au.energy_j[line], (2,))
                    exp = np.array([s[line] for s in single])
                    if not np.allclose(got, exp, rtol=RTOL, atol=1e-6):
                        bad.append(f"{where}: line {line} differs ({got} vs {exp})")
                        break
    assert not bad, ("leaves that do not stack (declare them: the powertrain's unstackable or "
                     "unstackable_prefixes, or qsim.sweeps.stack's UNSTACKABLE or NARROW_EXCLUDES):\n"
                     + "\n".join(bad))
    assert checked > 20  # (most leaves perturb into valid vehicles)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize(("name", "overrides"), STACKING)
def test_variants_differing_in_every_stackable_leaf_share_one_pass(name, overrides, solver):
    """Two variants that differ in every declared-stackable leaf at once form one group, and the
    sweep's own evaluation (chunks, compiled totals, the declared operating points) runs it without
    an error: each row is its single run's summary."""
    cyc = _short_udds()
    with kernels.using(solver):
        veh = qsim.load_vehicle(name, overrides)
        declared = unstackable(veh)
        other = with_leaves(veh, {p: _two_values(v)[1] for p, v in leaves(veh).items()
                                  if stackable(p, v, declared)})
        groups = group_vehicles([veh, other], [0, 1])
        assert len(groups) == 1 and len(groups[0].leaves) > 20
        cols, errors = evaluate_group(groups[0], cyc)
        assert not errors
        for pos, v in enumerate((veh, other)):
            _assert_rows_equal(cols, pos, qsim.simulate(v, cyc).summary(), where=(name, solver, pos))


def test_chunks_bound_the_memory(udds):
    """Peak memory of evaluate_group is set by the chunk, not by the number of variants."""
    base = qsim.load_vehicle("compact_bev")

    def peak(n):
        g = Group(template=base, index=list(range(n)),
                    leaves={"road.mass_kg": list(np.linspace(1400, 1800, n)),
                            "wheel.driven_mass_kg": list(0.58 * np.linspace(1400, 1800, n))})
        tracemalloc.start()
        evaluate_group(g, udds, chunk=32)
        p = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return p

    small, large = peak(32), peak(320)
    assert large < 1.25 * small  # ten times the variants, about the same peak
    assert chunk_size(base, udds.time_s.size - 1) * (udds.time_s.size - 1) <= CHUNK_ELEMENTS


# ----------------------------------------------------------------- sampling designs (scipy.stats.qmc)


def _uniform_spec(design, n, seed=3):
    from qsim.sweeps.spec import SweepSpec, parse_set

    params = tuple(parse_set(s) for s in ("a.b=uniform(0,1)", "c.d=uniform(0,1)", "e.f=uniform(0,1)"))
    return SweepSpec(vehicle="compact_bev", cycles=("udds",), params=params, mode="sample", samples=n, seed=seed,
                     sampler=design)


def _points(design, n, seed=3):
    import numpy as np

    from qsim.sweeps.spec import variant_table

    values, codes = variant_table(_uniform_spec(design, n, seed))
    return np.stack([np.asarray(v)[codes[:, j]] for j, v in enumerate(values)], axis=1)


def test_designs_are_stratified_seeded_and_beat_random_points():
    import numpy as np
    import pytest
    from scipy.stats import qmc

    from qsim.sweeps.spec import SweepError

    n = 64
    for design in ("lhs", "sobol", "halton"):
        x = _points(design, n)
        assert x.shape == (n, 3) and ((x >= 0) & (x < 1)).all()
        assert (x == _points(design, n)).all() and not (x == _points(design, n, seed=4)).all()
        # one point in each 1/64 of every axis (Latin hypercube by construction; Sobol' and the
        # base-2 axis of Halton as (0, m, s)-nets / van der Corput points of 2^6 points)
        axes = range(3) if design != "halton" else range(1)
        for j in axes:
            assert sorted(np.floor(x[:, j] * n).astype(int)) == list(range(n)), (design, j)
        # lower discrepancy than independent uniform points (the mean over 20 random sets)
        rng = np.random.default_rng(0)
        random_cd = np.mean([qmc.discrepancy(rng.random((n, 3))) for _ in range(20)])
        assert qmc.discrepancy(x) < random_cd, design
    with pytest.raises(SweepError, match="unknown sampling design"):
        _uniform_spec("latin", 8)


def test_cli_design_option(tmp_path):
    import json

    from click.testing import CliRunner

    from qsim.cli.app import cli

    out = tmp_path / "s.parquet"
    args = ["sweep", "compact_bev", "nycc", "--set", "chassis.mass_kg=uniform(1300,1700)", "-o", str(out), "--quiet"]
    res = CliRunner().invoke(cli, [*args, "--design", "sobol"])
    assert res.exit_code == 1 and "--design applies to --sample N" in res.stderr
    res = CliRunner().invoke(cli, [*args, "--sample", "4", "--design", "sobol", "--workers", "1"])
    assert res.exit_code == 0, res.output
    rows = json.loads(CliRunner().invoke(cli, ["sweep", "--summary", str(out), "--format", "json"]).stdout)
    masses = sorted(b["chassis.mass_kg"] for b in rows["best"])
    x = sorted(_sobol_masses())
    assert masses == x


def _sobol_masses():
    from scipy.stats import qmc

    return [1300 + 400 * float(u) for u in qmc.Sobol(d=1, rng=0).random_base2(2)[:, 0]]
