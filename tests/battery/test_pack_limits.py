"""The pack's limits enforced (qsim.battery.limits): SOC window, current and terminal voltage, lower
and upper, with both SOC solvers, and through every powertrain that has a Rint pack.

The expected values are hand-computed from the pack's constants: a constant-OCV cell (3.7 V, 2 mΩ,
50 Ah, η_c = 1) in 100 series gives OCV 370 V, R 0.2 Ω, Q = 180 000 C, so an interval of 1 s at
current I moves the SOC by I/180 000 and delivers 370·I − 0.2·I² at the terminals.
"""

from __future__ import annotations

import numpy as np
import pytest

import qsim
from builders import bev_file, cycle
from qsim.battery.rint import CellTable, RintParams, rint

NS = 100
OCV, R, Q = 370.0, 0.2, 50.0 * 3600.0


@pytest.fixture(autouse=True, params=["numpy", "numba"])
def solver(request, monkeypatch):
    if request.param == "numba":
        pytest.importorskip("numba")
    monkeypatch.setenv("QSIM_KERNELS", request.param)
    return request.param


def pack(**kw) -> RintParams:
    soc = np.array([0.0, 1.0])
    cell = CellTable(soc=soc, ocv_v=np.full(2, 3.7), r_discharge_ohm=np.full(2, 0.002),
                     r_charge_ohm=np.full(2, 0.002), capacity_ah=50.0, coulombic_efficiency=1.0)
    return RintParams(cell=cell, cells_series=NS, cells_parallel=1, **kw)


def current_for(power_w: float) -> float:
    return (OCV - np.sqrt(OCV * OCV - 4.0 * R * power_w)) / (2.0 * R)


def terminal_of(i: float) -> float:
    return OCV * i - R * i * i


def test_lower_soc_limit_stops_the_discharge_and_the_rest_is_unserved():
    p = pack(soc_min=0.2, soc_max=0.9)
    demand = np.full(10, 37_000.0)  # ~100 A: 1/1800 of SOC a second
    i_full = current_for(37_000.0)
    start = 0.2 + 3.5 * i_full / Q  # three and a half intervals of charge above the limit
    b = rint(p, demand, np.ones(10), start)
    assert b.soc.min() >= 0.2 - 1e-15
    assert b.soc[-1] == pytest.approx(0.2, abs=1e-15)
    np.testing.assert_allclose(b.current_a[:3], i_full, rtol=1e-12)
    assert b.current_a[3] == pytest.approx(0.5 * i_full, rel=1e-9)  # half an interval's charge left
    np.testing.assert_array_equal(b.current_a[4:], 0.0)
    # what it did not deliver is unserved, to round-off of the demand
    np.testing.assert_allclose(b.unserved_w, demand - b.terminal_power_w, rtol=0, atol=1e-9 * 37_000)
    assert b.unserved_w[3] == pytest.approx(37_000.0 - terminal_of(0.5 * i_full), rel=1e-9)
    np.testing.assert_allclose(b.unserved_w[4:], 37_000.0, rtol=1e-12)
    assert b.soc_out_of_window[4:].all()  # the demand asked beyond the limit: a trace miss while driving


def test_upper_soc_limit_rejects_the_charge():
    p = pack(soc_min=0.1, soc_max=0.9)
    demand = np.full(6, -37_000.0)
    i_full = current_for(-37_000.0)  # < 0
    start = 0.9 + 2.25 * i_full / Q  # 2.25 intervals of room
    b = rint(p, demand, np.ones(6), start)
    assert b.soc.max() <= 0.9 + 1e-15
    assert b.soc[-1] == pytest.approx(0.9, abs=1e-15)
    assert b.current_a[2] == pytest.approx(0.25 * i_full, rel=1e-9)
    np.testing.assert_array_equal(b.current_a[3:], 0.0)
    np.testing.assert_allclose(b.rejected_w, b.terminal_power_w - demand, rtol=0, atol=1e-9 * 37_000)
    np.testing.assert_allclose(b.rejected_w[3:], 37_000.0, rtol=1e-12)
    np.testing.assert_array_equal(b.unserved_w, 0.0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_current_limit_both_ways_is_a_flag(sign):
    """(qsim.battery.limits: the current limit is reported, not enforced — the strategies do not plan
    with it yet.) The demand beyond it is flagged; the pack is evaluated at the demanded current."""
    p = pack(max_current_a=50.0)
    b = rint(p, np.array([sign * 37_000.0, sign * 3_700.0]), np.ones(2), 0.5)
    assert b.current_a[0] == pytest.approx(current_for(sign * 37_000.0), rel=1e-12)
    assert b.over_current[0] and not b.over_current[1]


@pytest.mark.parametrize("cell_v, power, flagged", [
    ({"min_cell_voltage_v": 3.5}, 60_000.0, True),  # V = 370 − 0.2·I < 350 V above 100 A
    ({"min_cell_voltage_v": 3.5}, 30_000.0, False),
    ({"max_cell_voltage_v": 3.9}, -60_000.0, True),  # V > 390 V below −100 A
    ({"max_cell_voltage_v": 3.9}, -30_000.0, False),
])
def test_voltage_limits_lower_and_upper_are_flags(cell_v, power, flagged):
    b = rint(pack(**cell_v), np.array([power]), np.ones(1), 0.5)
    assert bool(b.voltage_out_of_range[0]) is flagged
    assert b.terminal_power_w[0] == pytest.approx(power, rel=1e-12)


def test_inside_the_limits_nothing_changes():
    p = pack(soc_min=0.0, soc_max=1.0)
    demand = np.array([10e3, -5e3, 20e3])
    b = rint(p, demand, np.ones(3), 0.5)
    np.testing.assert_allclose(b.terminal_power_w, demand, rtol=1e-12)
    assert not np.any(b.rejected_w) and not b.unserved_w.any()


def test_stacked_rows_each_held_alone():
    p = pack(soc_min=0.2, soc_max=0.9)
    demand = np.full(8, 37_000.0)
    starts = np.array([0.2005, 0.6])
    both = rint(p, np.stack([demand, demand]), np.ones(8), starts)
    for k, s in enumerate(starts):
        one = rint(p, demand, np.ones(8), float(s))
        np.testing.assert_allclose(both.soc[k], one.soc, rtol=0, atol=1e-15)
        np.testing.assert_allclose(both.unserved_w[k], one.unserved_w, rtol=1e-12, atol=1e-9)


# ---------------------------------------------------------------------------- through the powertrains


def _long_cycle(hours: float, speed_mps: float = 25.0):
    t = np.arange(0.0, hours * 3600.0 + 1.0, 10.0)
    v = np.full(t.size, speed_mps)
    v[0] = 0.0
    return cycle(t, v, name="long")


def test_bev_runs_dry_at_its_lower_limit(tmp_path):
    path = bev_file(tmp_path, {"battery.soc_min": 0.1, "battery.soc_max": 0.95, "battery.soc_init": 0.9})
    r = qsim.simulate(qsim.load_vehicle(path), _long_cycle(6.0))
    s = r.summary()
    b = r.flows.battery
    assert b.soc.min() >= 0.1 - 1e-12 and s["soc_end"] == pytest.approx(0.1, abs=1e-12)
    # the pack delivered at most what it stored between the two SOCs (OCV constant: 370 V × ΔQ)
    assert {k: float(v) for k, v in r.audit.energy_j.items()}["battery_stored"] == pytest.approx(OCV * (0.9 - 0.1) * Q, rel=1e-9)
    assert {k: float(v) for k, v in r.audit.energy_j.items()}["unserved"] > 0 and s["trace_miss_s"] > 0
    assert s["trace_miss_limit"].startswith("battery")
    assert abs(s["balance_residual_j"]) <= 1e-9 * sum(abs(v) for v in {k: float(v) for k, v in r.audit.energy_j.items()}.values())


def test_bev_long_descent_brakes_what_a_full_pack_cannot_take(tmp_path):
    path = bev_file(tmp_path, {"battery.soc_min": 0.1, "battery.soc_max": 0.95, "battery.soc_init": 0.94})
    t = np.arange(0.0, 3601.0, 1.0)
    c = cycle(t, np.full(t.size, 15.0), name="descent", grade=np.full(t.size, -0.08))
    r = qsim.simulate(qsim.load_vehicle(path), c)
    b = r.flows.battery
    assert b.soc.max() <= 0.95 + 1e-12
    assert np.sum(b.rejected_w) > 0
    e = {k: float(v) for k, v in r.audit.energy_j.items()}
    # a pack with more room (soc_max 1): the friction brakes' energy differs by the charge the two
    # packs did not accept (each braked what it rejected)
    free = qsim.simulate(qsim.load_vehicle(bev_file(tmp_path, {"battery.soc_max": 1.0, "battery.soc_init": 0.94},
                                                    name="free.toml")), c)
    dt = r.flows.intervals.dt_s
    rejected = float(np.sum(b.rejected_w * dt)) - float(np.sum(np.asarray(free.flows.battery.rejected_w) * dt))
    assert rejected > 0
    assert e["friction_brakes"] - float(free.audit.energy_j["friction_brakes"]) == pytest.approx(rejected, rel=1e-9)
    # and the stored energy is what the window held: OCV constant, 370 V × (0.95 − 0.94)·Q
    assert -e["battery_stored"] == pytest.approx(OCV * 0.01 * Q, rel=1e-9)
    assert abs(r.summary()["balance_residual_j"]) <= 1e-9 * sum(abs(v) for v in e.values())


def test_series_hybrid_limits():
    veh = qsim.load_vehicle("series_hev")
    soc_min = float(veh.battery.soc_min)
    for soc in (soc_min + 1e-4, float(veh.battery.soc_max) - 1e-4):
        r = qsim.simulate(veh, qsim.load_cycle("us06"), soc_init=soc)
        b = r.flows.battery
        assert soc_min - 1e-12 <= b.soc.min() and b.soc.max() <= float(veh.battery.soc_max) + 1e-12
        e = {k: float(v) for k, v in r.audit.energy_j.items()}
        assert abs(r.summary()["balance_residual_j"]) <= 1e-9 * sum(abs(v) for v in e.values())


def test_the_two_solvers_hold_design_variants_inside_the_window_alike(monkeypatch):
    """Six stacked variants (own pack sizes and start SOCs) on a random demand that drives each
    against both ends of a [0.1, 0.9] window: the compiled and the array solver's paths, clamped by
    the same code, agree within the solvers' tolerance (1e-10 of the largest current)."""
    pytest.importorskip("numba")
    from dataclasses import replace

    soc = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    cell = CellTable(soc=soc, ocv_v=np.array([3.0, 3.4, 3.7, 4.0, 4.2]),
                     r_discharge_ohm=np.array([0.006, 0.004, 0.003, 0.0032, 0.0035]),
                     r_charge_ohm=np.array([0.005, 0.0045, 0.0035, 0.004, 0.006]), capacity_ah=2.0,
                     coulombic_efficiency=0.97)
    p = replace(RintParams(cell=cell, cells_series=NS, cells_parallel=1, soc_min=0.1, soc_max=0.9),
                cells_series=np.array([[80.0], [90.0], [100.0], [110.0], [120.0], [100.0]]),
                cells_parallel=np.array([[1.0], [1.0], [2.0], [1.0], [1.0], [3.0]]))
    rng = np.random.default_rng(8)
    power = rng.uniform(-25e3, 45e3, (6, 500)) * np.linspace(0.6, 1.4, 6)[:, None]
    dt = rng.uniform(0.5, 1.5, 500)
    soc0 = np.array([0.85, 0.9, 0.7, 0.89, 0.5, 0.3])
    monkeypatch.setenv("QSIM_KERNELS", "numpy")
    a = rint(p, power, dt, soc0, tol=1e-13)
    monkeypatch.setenv("QSIM_KERNELS", "numba")
    b = rint(p, power, dt, soc0, tol=1e-13)
    assert (a.soc <= 0.1 + 1e-12).any() and np.any(a.unserved_w > 0)  # the lower limit is met
    for x in (a, b):
        assert x.soc.min() >= 0.1 - 1e-12 and x.soc.max() <= 0.9 + 1e-12
    for name in ("current_a", "terminal_power_w", "internal_loss_w", "stored_power_w", "unserved_w", "rejected_w"):
        x, y = np.broadcast_to(getattr(a, name), power.shape), np.broadcast_to(getattr(b, name), power.shape)
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-9 * max(np.abs(x).max(), 1.0), err_msg=name)
