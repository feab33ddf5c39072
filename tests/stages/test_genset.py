"""Genset operating line (qsim.stages.genset): least fuel per electric power, identities, envelope, starts."""

from __future__ import annotations

import numpy as np
import pytest

import qsim
from qsim.core.errors import VehicleError
from qsim.io.resources import data_dir
from qsim.stages import engine as engine_stage
from qsim.stages import motor as motor_stage
from qsim.stages.genset import genset_flow, operating_line, starts_of, willans_above_curve


@pytest.fixture(scope="module")
def veh():
    return qsim.load_vehicle("series_hev")


def test_line_identities_and_envelope(veh):
    g = veh.genset
    L = g.line
    assert L.power_w[0] == 0.0 and np.all(np.diff(L.power_w) > 0)
    # P_fuel = P_el + generator loss + engine loss at every node (definition of the two audit lines)
    np.testing.assert_allclose(L.fuel_power_w, L.power_w + L.generator_loss_w + L.engine_loss_w, rtol=1e-12)
    assert np.all(L.generator_loss_w > 0) and np.all(L.engine_loss_w > 0)
    # inside the engine's torque curve and speed range, and the generator's generating limit
    t_max = g.engine.max_torque(L.engine_speed_radps) * g.engine.torque_scale
    assert np.all(L.engine_torque_nm <= t_max * (1 + 1e-9))
    assert np.all((L.engine_speed_radps >= g.engine.idle_speed_radps - 1e-9)
                  & (L.engine_speed_radps <= g.engine.max_speed_radps + 1e-9))
    _, t_gmin = motor_stage.torque_limits(g.generator, g.speed_ratio * L.engine_speed_radps)
    assert np.all(L.engine_torque_nm / g.speed_ratio <= -t_gmin * (1 + 1e-9))
    # the fuel map (continued above the curve, see below) at the line's points is the line's fuel
    np.testing.assert_allclose(engine_stage.fuel_rate(willans_above_curve(g.engine), L.engine_speed_radps,
                                                      L.engine_torque_nm),
                               L.fuel_rate_gps, rtol=1e-12)


def _brute_force(g, engine, n=400):
    """Electric power and fuel over a fine (n × n) grid of the joint envelope."""
    w = np.linspace(g.engine.idle_speed_radps, g.engine.max_speed_radps, n)
    t_top = np.minimum(g.engine.max_torque(w) * g.engine.torque_scale,
                       -motor_stage.torque_limits(g.generator, g.speed_ratio * w)[1] * g.speed_ratio)
    frac = np.linspace(0, 1, n)
    T = t_top[:, None] * frac[None, :]
    W = np.broadcast_to(w[:, None], T.shape)
    p_el = T * W - motor_stage.loss_power(g.generator, g.speed_ratio * W, -T / g.speed_ratio)
    return p_el, engine_stage.fuel_rate(engine, W, T)


def test_line_is_least_fuel(veh):
    """No point of the joint envelope delivers a power for less fuel than the line: a brute force over
    a finer grid (400 × 400) than the line's own (160 × 160), on the fuel map the line uses (the
    ADVISOR map with its rows above the torque curve continued as a Willans line, see below).

    Tolerance 0.3 %: the line's grid resolution (measured 0.14 % for the pointwise least fuel) plus
    the monotone-speed constraint (at most 0.12 %, next test). The last segment (the top 85 W) is
    left out: it spans the jump to the generator-limited top speed (last test), where the linear
    interpolation between two far-apart points overestimates the fuel by up to 0.5 %.
    """
    g = veh.genset
    L = g.line
    p_el, fuel = _brute_force(g, willans_above_curve(g.engine))
    line_fuel = np.interp(p_el, L.power_w, L.fuel_rate_gps)
    inside = (p_el >= 0) & (p_el <= L.power_w[-2])
    assert np.all(fuel[inside] >= line_fuel[inside] * (1 - 0.003))
    # and the line is not trivially high: the brute force comes within 0.2 % of it somewhere
    assert np.any(fuel[inside] <= line_fuel[inside] * 1.002)


def test_map_artefact_above_the_torque_curve(veh):
    """FC_PRIUS_JPN fills its rows above the torque curve with (nearly) the last attainable row's fuel:
    bilinear interpolation then reads an almost free band of torque just below the curve, which the
    pointwise least-fuel line on the raw map chases (it zig-zags in speed between 1100 and 1300 rpm).
    The Willans continuation removes it: below the curve the map is untouched, above it the fuel
    rises at the measured slope and never falls below the shipped value."""
    e = veh.genset.engine
    fixed = willans_above_curve(e)
    t_curve = e.max_torque(e.fuel_map.x)
    below = e.fuel_map.y[None, :] <= t_curve[:, None] * (1 + 1e-9)
    np.testing.assert_array_equal(fixed.fuel_map.z[below], e.fuel_map.z[below])
    assert np.all(fixed.fuel_map.z >= e.fuel_map.z)
    # at 1000 rpm the shipped map repeats 0.5279 g/s above the curve; the continuation rises by the
    # measured 0.0471 g/s per 8.5 N·m row
    assert e.fuel_map.z[0, -1] == pytest.approx(e.fuel_map.z[0, 8])
    assert fixed.fuel_map.z[0, 9] - fixed.fuel_map.z[0, 8] == pytest.approx(e.fuel_map.z[0, 8] - e.fuel_map.z[0, 7])
    # the raw map's pointwise line goes back down in speed by > 50 rpm somewhere below 8 kW
    raw = operating_line(e, veh.genset.generator, veh.genset.speed_ratio, willans_top=False, monotone_speed=False)
    rpm = raw.engine_speed_radps * 30 / np.pi
    low = raw.power_w[1:] < 8e3
    assert np.min(np.diff(rpm)[low]) < -50


def test_monotone_speed_costs_little(veh):
    """The line's engine speed never falls as the power rises; the constraint costs at most 0.15 %
    fuel at any power against the pointwise least fuel on the same map (measured 0.12 %, mean 0.003 %)."""
    g = veh.genset
    L = g.line
    free = operating_line(g.engine, g.generator, g.speed_ratio, monotone_speed=False)
    assert np.all(np.diff(L.engine_speed_radps) >= 0)
    assert np.all(L.fuel_rate_gps >= free.fuel_rate_gps * (1 - 1e-12))
    assert np.max(L.fuel_rate_gps / free.fuel_rate_gps - 1) < 1.5e-3


def test_top_of_the_line_is_the_generator_limit(veh):
    """The line's last nodes leave the engine's torque curve (the 'hook' near 3900 rpm): there the
    40 kW generator's constant-power limit, not the engine, caps the torque. A real constraint."""
    g = veh.genset
    L = g.line
    w, t = L.engine_speed_radps[-1], L.engine_torque_nm[-1]
    _, t_gmin = motor_stage.torque_limits(g.generator, g.speed_ratio * w)
    assert t < g.engine.max_torque(w) * 0.97
    assert t == pytest.approx(-t_gmin * g.speed_ratio, rel=2e-3)
    assert 38e3 < t * w < 41e3  # the generator's 40 kW shaft rating


def test_best_point_and_monotone_fuel(veh):
    L = veh.genset.line
    assert 0.25 < L.best_efficiency < 0.40  # engine ≈ 38 % × generator ≈ 85 %
    assert L.best_efficiency == pytest.approx(L.efficiency.max())
    # more power never costs less fuel
    assert np.all(np.diff(L.fuel_rate_gps) >= 0) and L.fuel_rate_gps[-1] > 10 * L.fuel_rate_gps[0]


def test_genset_flow_start_fuel(veh):
    from dataclasses import replace

    g = replace(veh.genset, start_fuel_g=0.5)
    on = np.array([0, 1, 1, 0, 1, 0], dtype=bool)
    np.testing.assert_array_equal(starts_of(on), [0, 1, 0, 0, 1, 0])
    dt = np.full(6, 2.0)
    f0 = genset_flow(veh.genset, np.full(6, 10e3), on, dt)
    f1 = genset_flow(g, np.full(6, 10e3), on, dt)
    assert np.sum((f1.fuel_rate_gps - f0.fuel_rate_gps) * dt) == pytest.approx(1.0)  # two starts × 0.5 g
    # start fuel is heat: it goes to the engine line, the balance still closes per interval
    np.testing.assert_allclose(f1.fuel_power_w, f1.electric_power_w + f1.generator_loss_w + f1.engine_loss_w)
    assert np.all(f1.fuel_rate_gps[~on] == 0)


def variant(tmp_path, **replace: str):
    """The bundled series_hev.toml with ``old=new`` text replacements (keys: any label)."""
    text = (data_dir("vehicles") / "series_hev.toml").read_text()
    for old, new in replace.values():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    p = tmp_path / "v.toml"
    p.write_text(text)
    return p


def test_empty_envelope_is_an_error(tmp_path):
    p = variant(tmp_path, a=("speed_ratio = 1.0", "speed_ratio = 20.0"))
    with pytest.raises(VehicleError, match=r"genset: empty operating envelope"):
        qsim.load_vehicle(p)
    p = variant(tmp_path, a=("min_power_w = 0.0", "min_power_w = 50000.0"))
    with pytest.raises(VehicleError, match=r"genset.min_power_w"):
        qsim.load_vehicle(p)


def test_the_operating_line_is_shared_only_between_identical_gensets():
    """Building a vehicle reuses the line of an identical genset (sweeps over the chassis or the motor
    build many vehicles) and derives a new one as soon as anything the line depends on changes."""
    base = qsim.load_vehicle("series_hev")
    heavier = qsim.load_vehicle("series_hev", overrides={"chassis.mass_kg": 1600.0, "motor.peak_power_w": 90000.0})
    assert heavier.genset.line is base.genset.line
    assert not base.genset.line.power_w.flags.writeable  # shared, so read-only
    bigger = qsim.load_vehicle("series_hev", overrides={"generator.peak_power_w": 30000.0})
    assert bigger.genset.line is not base.genset.line
    assert bigger.genset.line.max_power_w < base.genset.line.max_power_w  # a smaller generator caps it
    direct = operating_line(bigger.genset.engine, bigger.genset.generator, bigger.genset.speed_ratio,
                            max_power_w=None)
    np.testing.assert_array_equal(bigger.genset.line.power_w, direct.power_w)
