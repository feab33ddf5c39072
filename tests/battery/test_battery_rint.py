"""qsim.battery.rint (rint): the exact Rint quadratic, charge bookkeeping, the SOC trajectory and limits.

Every test runs with both SOC solvers — the array fixed point and the compiled step-by-step solver
of :mod:`qsim.kernels.rint` (``QSIM_KERNELS=numpy`` / ``numba``) — and the last tests compare the two
with each other and with a plain per-step loop.

Tolerances: ``rel=1e-12…1e-14`` (and ``atol`` of the same order) are round-off — the expected value
is computed by hand from the same inputs in a different order of operations; wider ones are
explained where they are used.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import qsim
from builders import bev_file
from qsim.battery.rint import CellTable, RintParams, rint, rint_soc

NS = 100  # cells in series


@pytest.fixture(autouse=True, params=["numpy", "numba"])
def solver(request, monkeypatch):
    if request.param == "numba":
        pytest.importorskip("numba")
    monkeypatch.setenv("QSIM_KERNELS", request.param)
    return request.param


def pack(ocv=(3.7, 3.7), r_cell=0.002, capacity_ah=50.0, eta_c=1.0, n_p=1, **kw) -> RintParams:
    soc = np.array([0.0, 1.0])
    cell = CellTable(soc=soc, ocv_v=np.array(ocv, dtype=float), r_discharge_ohm=np.full(2, r_cell),
                     r_charge_ohm=np.full(2, r_cell), capacity_ah=capacity_ah, coulombic_efficiency=eta_c)
    return RintParams(cell=cell, cells_series=NS, cells_parallel=n_p, **kw)


def smaller_root(r, ocv, p):
    """Current of R·I² - OCV·I + P = 0 by numpy's polynomial solver (the physical, smaller root)."""
    roots = np.roots([r, -ocv, p])
    return float(np.min(roots.real))


def test_exact_rint_quadratic_by_hand():
    p = pack()
    ocv, r = NS * 3.7, NS * 0.002  # 370 V, 0.2 Ω
    for demand in (50e3, 5.0, -30e3):
        b = rint(p, np.array([demand]), np.array([1.0]), 0.5)
        i = smaller_root(r, ocv, demand)
        assert b.current_a[0] == pytest.approx(i, rel=1e-10)
        # terminal power identity: (OCV - R·I)·I is the demanded power
        assert b.terminal_voltage_v[0] * b.current_a[0] == pytest.approx(demand, rel=1e-10)
        assert b.terminal_power_w[0] == pytest.approx(demand, rel=1e-10)
        assert b.internal_loss_w[0] == pytest.approx(i * i * r, rel=1e-10)
        assert b.chemical_power_w[0] == pytest.approx(ocv * i, rel=1e-10)
    # 50 kW from 370 V and 0.2 Ω: I = (370 - √(370² - 4·0.2·50 000))/0.4 = 146.78 A
    assert rint(p, np.array([50e3]), np.array([1.0]), 0.5).current_a[0] == pytest.approx(146.780, abs=1e-3)


def test_power_beyond_the_maximum_is_unserved():
    p = pack()
    ocv, r = 370.0, 0.2
    p_max = ocv**2 / (4 * r)  # matched load: 171 125 W
    b = rint(p, np.array([200e3]), np.array([1.0]), 0.5)
    assert b.current_a[0] == pytest.approx(ocv / (2 * r))
    assert b.terminal_power_w[0] == pytest.approx(p_max)
    assert b.unserved_w[0] == pytest.approx(200e3 - p_max)
    assert bool(b.over_power[0])


def test_charge_bookkeeping_with_coulombic_efficiency():
    p = pack(eta_c=0.95)
    q = 50.0 * 3600.0
    b = rint(p, np.array([-20e3, 20e3]), np.array([10.0, 10.0]), 0.5)
    i_c, i_d = b.current_a
    assert i_c < 0 < i_d
    # charging stores η_c of the charge; discharging takes all of it
    assert b.soc[0] == pytest.approx(0.5 - 0.95 * i_c * 10.0 / q, rel=1e-12)
    assert b.soc[1] == pytest.approx(b.soc[0] - i_d * 10.0 / q, rel=1e-12)
    assert b.coulombic_loss_w[0] == pytest.approx(370.0 * 0.05 * -i_c, rel=1e-12)
    assert b.coulombic_loss_w[1] == 0.0
    # stored-energy release = terminal + internal + Coulombic, interval by interval
    np.testing.assert_allclose(b.stored_power_w, b.terminal_power_w + b.internal_loss_w + b.coulombic_loss_w,
                               rtol=1e-12)


def test_pack_of_series_and_parallel_cells():
    p = pack(n_p=3, capacity_ah=10.0)
    assert p.capacity_c == pytest.approx(3 * 10.0 * 3600.0)
    assert float(p.ocv_v(np.array(0.4))) == pytest.approx(NS * 3.7)
    assert float(p.resistance_ohm(np.array(0.4), np.array(False))) == pytest.approx(NS / 3 * 0.002)


def _reference_soc(p: RintParams, power_w, dt_s, soc0, substeps=20):
    """Fine-step reference: classical RK4 on dSOC/dt = -η·I(P, OCV(SOC))/Q, 20 substeps per interval."""
    q = p.capacity_c

    def rate(soc, power):
        ocv = float(p.ocv_v(np.array(soc)))
        r = float(p.resistance_ohm(np.array(soc), np.array(power < 0)))
        i = (ocv - np.sqrt(ocv * ocv - 4 * r * power)) / (2 * r)
        return -(p.eta_c if power < 0 else 1.0) * i / q

    soc, out = soc0, []
    for power, dt in zip(power_w, dt_s):
        h = dt / substeps
        for _ in range(substeps):
            k1 = rate(soc, power)
            k2 = rate(soc + 0.5 * h * k1, power)
            k3 = rate(soc + 0.5 * h * k2, power)
            k4 = rate(soc + h * k3, power)
            soc += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        out.append(soc)
    return np.array(out)


def test_soc_trajectory_matches_a_fine_step_integration():
    # a small, steep pack (3.0 → 4.2 V per cell, 5 Ah) so that OCV changes noticeably within the run
    p = pack(ocv=(3.0, 4.2), capacity_ah=5.0, eta_c=0.97)
    rng = np.random.default_rng(11)
    n = 300
    power = rng.uniform(-25e3, 35e3, n)
    dt = rng.uniform(0.5, 2.0, n)
    b = rint(p, power, dt, 0.8)
    ref = _reference_soc(p, power, dt, 0.8)
    assert 0.05 < ref.min() and ref.max() < 0.95  # stays inside the table: no clamping involved
    # evaluating each interval at its mid-point SOC is a second-order (midpoint) scheme: its error over
    # this run is ~1e-8 (the RK4 reference itself is exact to ~1e-14); 1e-7 allows for that and is
    # 100× below the error of evaluating OCV at the start of each interval (checked below), so the
    # test catches a first-order scheme
    np.testing.assert_allclose(b.soc, ref, atol=1e-7, rtol=0)
    explicit = [0.8]
    for pw, h in zip(power, dt):
        ocv = float(p.ocv_v(np.array(explicit[-1])))
        i = (ocv - np.sqrt(ocv * ocv - 4 * 0.2 * pw)) / 0.4
        explicit.append(explicit[-1] - (0.97 if pw < 0 else 1.0) * i * h / p.capacity_c)
    assert np.max(np.abs(np.array(explicit[1:]) - ref)) > 1e-5


def test_soc_limits_and_current_are_flagged():
    p = pack(capacity_ah=1.0, soc_min=0.2, soc_max=0.95, max_current_a=100.0)
    b = rint(p, np.array([10e3, 40e3, 40e3, 40e3]), np.array([1.0, 1.0, 2.0, 10.0]), 0.5)
    # 1 Ah pack at ~115 A (40 kW at ~350 V): SOC 0.5 → 0.49 → 0.46 → 0.40 → 0.08, below soc_min = 0.2
    # only in the last interval
    assert b.soc_out_of_window.tolist() == [False, False, False, True]
    assert b.over_current.tolist() == [False, True, True, True]


def test_design_variants_on_a_leading_axis():
    p = pack()
    power = np.array([[10e3, 20e3, -5e3], [30e3, 0.0, 1e3]])
    soc0 = np.array([0.9, 0.6])
    b = rint(p, power, np.ones(3), soc0)
    for k in range(2):
        one = rint(p, power[k], np.ones(3), soc0[k])
        np.testing.assert_allclose(b.soc[k], one.soc, rtol=1e-14)
        np.testing.assert_allclose(b.current_a[k], one.current_a, rtol=1e-14)


def test_cell_table_is_interpolated_in_temperature(tmp_path):
    rows = ["temperature_c,soc,ocv_v,r_discharge_ohm,r_charge_ohm,capacity_ah,coulombic_efficiency"]
    for temp, ocv0, r in ((10.0, 3.4, 0.004), (30.0, 3.6, 0.002)):
        for soc in (0.0, 1.0):
            rows.append(f"{temp},{soc},{ocv0 + 0.6 * soc},{r},{r},40.0,0.99")
    (tmp_path / "cell_t.csv").write_text("\n".join(rows) + "\n")
    veh = qsim.load_vehicle(bev_file(tmp_path, {"battery.cell": "cell_t.csv", "battery.temperature_c": 25.0}))
    b = veh.battery
    # 25 °C lies 3/4 of the way from 10 °C to 30 °C
    assert float(b.ocv_v(np.array(0.5))) == pytest.approx(NS * (0.25 * 3.7 + 0.75 * 3.9), rel=1e-12)
    assert float(b.resistance_ohm(np.array(0.5), np.array(False))) == pytest.approx(NS * 0.0025, rel=1e-12)


# --- the two SOC solvers against a plain per-step loop and against each other ---------------------

def steep_pack(**kw) -> RintParams:
    """A pack whose OCV and resistance vary along SOC (five table points, different charge and
    discharge resistance), small enough that SOC moves by tens of percent in a few minutes."""
    soc = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    cell = CellTable(soc=soc, ocv_v=np.array([3.0, 3.4, 3.7, 4.0, 4.2]),
                     r_discharge_ohm=np.array([0.006, 0.004, 0.003, 0.0032, 0.0035]),
                     r_charge_ohm=np.array([0.005, 0.0045, 0.0035, 0.004, 0.006]), capacity_ah=5.0,
                     coulombic_efficiency=0.97)
    return RintParams(cell=cell, cells_series=NS, cells_parallel=1, **kw)


def step_loop(p: RintParams, power_w, dt_s, soc0):
    """The defining equations written as the obvious loop over intervals (reference only): in each
    interval iterate ``I = 2P / (OCV + √(OCV² − 4RP))`` at the mid-point SOC ``SOC₀ − ½·η·I·Δt/Q``
    until the current stops changing; an infeasible interval's SOC follows the current ``OCV/2R``
    while the SOC the next OCV sees follows the iterated current (the array solver's convention)."""
    q = p.capacity_c
    s_seen = s_rep = float(soc0)
    soc, cur = [], []
    for pw, h in zip(power_w, dt_s):
        c = (p.eta_c if pw < 0 else 1.0) * h / q
        i = 0.0
        for _ in range(200):
            sm = s_seen - 0.5 * c * i
            ocv = float(p.ocv_v(np.array(sm)))
            r = float(p.resistance_ohm(np.array(sm), np.array(pw < 0)))
            disc = ocv * ocv - 4 * r * pw
            new = 2 * pw / (ocv + np.sqrt(max(disc, 0.0)))
            if new == i:
                break
            i = new
        s_seen -= c * i
        if disc < 0:
            i = ocv / (2 * r)
        s_rep -= c * i
        soc.append(s_rep)
        cur.append(i)
    return np.array(soc), np.array(cur)


@pytest.mark.parametrize("trace", ["random", "smooth"])
def test_both_solvers_follow_the_per_step_definition(trace):
    # "smooth": a slowly varying power, where the compiled solver's first guess (the previous
    # interval's OCV and resistance) is already close and it may stop after one evaluation
    p = steep_pack()
    rng = np.random.default_rng(5)
    n = 400
    if trace == "random":
        power = rng.uniform(-25e3, 40e3, n)
        power[::37] = 150e3  # beyond OCV²/4R at low SOC: infeasible intervals, whose SOC follows OCV/2R
        dt = rng.uniform(0.5, 2.0, n)
    else:
        power = 30e3 + 12e3 * np.sin(np.arange(n) / 40.0)
        dt = np.ones(n)
    # (the solvers' path itself: with no lower SOC limit, since the random trace drains the pack
    # below SOC 0 where qsim.battery.limits would stop it — tests/battery/test_pack_limits.py)
    p = replace(p, soc_min=-np.inf)
    soc_ref, cur_ref = step_loop(p, power, dt, 0.9)
    b = rint(p, power, dt, 0.9, tol=1e-13)
    assert soc_ref.min() < 0.1  # the steep end of the table is used
    assert b.over_power.any()  # and the infeasible branch (the smooth trace drains the pack to it)
    assert (~b.over_power).sum() > 300  # (mostly feasible intervals, where the early stop can apply)
    # the reference iterates each interval to a fixed point; both solvers converge to it within
    # their tolerance (1e-13 of the largest current), i.e. round-off over 400 intervals
    np.testing.assert_allclose(b.current_a, cur_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.soc, soc_ref, rtol=0, atol=1e-12)
    # the strategies' SOC-only view is the same solve
    np.testing.assert_array_equal(rint_soc(p, power, dt, 0.9, tol=1e-13), b.soc)


def _solve_with(mode, monkeypatch, *args, **kw):
    monkeypatch.setenv("QSIM_KERNELS", mode)
    return rint(*args, **kw)


def test_the_compiled_solver_equals_the_array_solver_on_design_variants(monkeypatch):
    pytest.importorskip("numba")
    # 6 variants with their own pack size (cells in series and parallel on the leading axis, as a
    # sweep stacks them), own initial SOC and power scale; SOC runs past the table's ends (clamped)
    rng = np.random.default_rng(8)
    n_var, n = 6, 500
    # (the solvers' paths themselves, past the table's ends: no SOC window; the window's own
    # agreement between the solvers is tests/battery/test_pack_limits.py's)
    base = steep_pack(capacity_ah=2.0, soc_min=-np.inf, soc_max=np.inf)
    p = replace(base, cells_series=np.array([[80.0], [90.0], [100.0], [110.0], [120.0], [100.0]]),
                cells_parallel=np.array([[1.0], [1.0], [2.0], [1.0], [1.0], [3.0]]))
    power = rng.uniform(-25e3, 45e3, (n_var, n)) * np.linspace(0.6, 1.4, n_var)[:, None]
    dt = rng.uniform(0.5, 1.5, n)
    soc0 = np.array([0.95, 0.9, 0.7, 0.99, 0.5, 0.3])
    a = _solve_with("numpy", monkeypatch, p, power, dt, soc0, tol=1e-13)
    b = _solve_with("numba", monkeypatch, p, power, dt, soc0, tol=1e-13)
    assert (a.soc < 0.0).any() and a.over_power.any()  # the clamped end and infeasible intervals occur
    for name in ("current_a", "ocv_v", "resistance_ohm", "terminal_power_w", "internal_loss_w",
                 "coulombic_loss_w", "stored_power_w", "unserved_w"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-10 * np.abs(x).max(), err_msg=name)
    np.testing.assert_allclose(b.soc, a.soc, rtol=0, atol=1e-12)
    for flag in ("over_power", "over_current", "soc_out_of_window", "voltage_out_of_range"):
        assert np.array_equal(getattr(a, flag), getattr(b, flag)), flag


def test_a_bad_solver_choice_is_an_error(monkeypatch):
    from qsim.core.errors import OptionError

    monkeypatch.setenv("QSIM_KERNELS", "fortran")
    with pytest.raises(OptionError, match="QSIM_KERNELS"):
        rint(pack(), np.array([1e3]), np.array([1.0]), 0.5)


def test_the_array_solver_iterates_to_convergence_on_a_strongly_coupled_pack(monkeypatch):
    """A pack small for its demand (40 modules of 0.5 Ah at ±20 kW, some intervals beyond what it can
    deliver) couples current and SOC strongly: the array fixed point needs ~40 passes there. It must
    reach the step-by-step solution; its earlier cap of 30 passes returned a path 1.7e-6 off."""
    pytest.importorskip("numba")
    from dataclasses import replace

    # (the solver's own convergence: without the pack's limits — SOC window, current, voltage —
    # which qsim.battery.limits would hold this small pack to, tests/battery/test_pack_limits.py)
    bat = replace(qsim.load_vehicle("series_hev").battery, cells_parallel=1.0, capacity_ah=0.5,
                  soc_min=-np.inf, soc_max=np.inf, max_current_a=np.inf, min_cell_voltage_v=0.0,
                  max_cell_voltage_v=np.inf)
    rng = np.random.default_rng(2)
    p = 20e3 * np.sin(np.arange(200) / 9.0) + rng.normal(0.0, 3e3, 200)
    dt = np.ones(200)
    monkeypatch.setenv("QSIM_KERNELS", "numba")  # both solvers here, whichever the fixture set
    ref = rint(bat, p, dt, 0.6)
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    got = rint(bat, p, dt, 0.6)
    capped = rint(bat, p, dt, 0.6, max_iter=30)
    assert ref.unserved_w.any()
    assert np.abs(capped.soc - ref.soc).max() > 1e-7  # the case needs more than 30 passes
    np.testing.assert_allclose(got.soc, ref.soc, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.current_a, ref.current_a, rtol=1e-8, atol=1e-6)


@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_the_stopping_rule_keeps_the_tolerance_on_a_car_pack(cycle):
    """Whatever its stopping rule, the solver's currents must be within ``tol`` (1e-10 of the
    largest current) of the converged trajectory: here the array solve iterated 15 passes with
    ``tol = 0`` (a car pack contracts by some 300× per pass, so that is round-off). Fails for a rule
    that stops a pass or two early (checked: stopping where the error estimated from the last two
    passes' contraction is below 1e4·tol)."""
    from qsim.core.cycle import discretise
    from qsim.powertrains.common import electric_drive

    v = qsim.load_vehicle("compact_bev")
    iv = discretise(qsim.load_cycle(cycle))
    power = electric_drive(v, iv).bus_power_w
    got = rint(v.battery, power, iv.dt_s, v.soc_init)
    ref = rint(v.battery, power, iv.dt_s, v.soc_init, tol=0.0, max_iter=15)
    scale = 1.0 + np.abs(ref.current_a).max()
    assert np.abs(got.current_a - ref.current_a).max() <= 1e-10 * scale
    np.testing.assert_allclose(got.soc, ref.soc, rtol=0, atol=1e-12)


def test_stacked_rows_get_exactly_the_solution_each_gets_alone():
    """A sweep stacks its variants as rows of one solve. Each row is judged converged on its own and
    keeps the pass it converges at, so its numbers are bit for bit those of its own run (a shared
    stopping decision would iterate some rows once more than alone: 1e-13 apart)."""
    from qsim.core.cycle import discretise
    from qsim.powertrains.common import electric_drive

    v = qsim.load_vehicle("compact_bev")
    iv = discretise(qsim.load_cycle("us06"))
    power = electric_drive(v, iv).bus_power_w * np.linspace(0.5, 1.6, 8)[:, None]
    soc0 = np.linspace(0.5, 0.95, 8)
    stacked = rint(v.battery, power, iv.dt_s, soc0)
    for k in range(len(soc0)):
        alone = rint(v.battery, power[k], iv.dt_s, float(soc0[k]))
        for name in ("current_a", "soc", "ocv_v", "resistance_ohm", "internal_loss_w", "stored_power_w"):
            np.testing.assert_array_equal(getattr(stacked, name)[k], getattr(alone, name), err_msg=name)
