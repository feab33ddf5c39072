"""Compiled gear choice of ``min_fuel`` for a conventional car (optional: needs ``numba``, ``qsim-vehicle[fast]``).

``gearbox.shift = "min_fuel"`` keeps, per interval, the feasible gear of least fuel. The array chain
(:func:`qsim.powertrains.conventional.driveline`) finds it by evaluating every stage for every gear on a leading
candidate axis, choosing (:func:`qsim.stages.gearbox.choose`) and then gathering the chosen gear's row of
every flow (:func:`qsim.core.select.take`): five gears cost about twice one gear. This module only
*chooses*: one compiled pass over intervals × gears computes what the choice needs — the engine's
fuel rate, its torque and speed limits, a stalling clutch, the adhesion limit — and returns the gear
index per interval. The chain then evaluates that gear alone with its array stages, as it does for a
gear column or a shift schedule (:func:`qsim.powertrains.common.in_gear`), so every reported number still comes
from the array stages; this pass decides nothing else.

The physics is the stages' own: the pass calls their formulas (:mod:`qsim.kernels.compile`) with
scalars (road load, wheel, engine-braking limit, brake split, final drive, gearbox, clutch, fuel map
with cut-off, envelope, the cost and the tie rule of :func:`qsim.stages.gearbox.choose`), so its
costs agree with the array pass's to round-off, and gears whose costs tie within
:data:`qsim.stages.gearbox.TIE` go to the lower gear in both. ``tests/kernels/test_gear_kernel.py``
checks it on every bundled cycle, with each engine and driveline option and with random vehicles.
Its numba cache is keyed on the formulas' sources (:func:`qsim.kernels.compile.kernel`).

Configurations outside its scope return ``None`` from :func:`choose` and the array pass runs:
stacked design variants (operating points or parameters with more than one row), a gearbox or final
drive with a torque-loss map, a map with the ``raise`` out-of-range policy, auxiliary subsystems, an
alternator power net (:mod:`qsim.powertrains.power_net`).
"""

from __future__ import annotations

import math

import numpy as np

from qsim.core.maps import _uniform_step, along, bilinear, curve_at, held, locate_cell
from qsim.kernels.compile import formula, kernel
from qsim.stages.accessories import engine_load
from qsim.stages.brakes import ENGINE_BRAKING, drive_torque, recovers
from qsim.stages.clutch import clutch_closes, clutch_state
from qsim.stages.driveline import _direct, braking_limit, constant_efficiency_stage
from qsim.stages.engine import (
    engine_braking,
    engine_over_speed,
    engine_over_torque,
    fuel_cut_off,
    scaled_fuel_rate,
    shared_firing,
    torque_tolerance,
)
from qsim.stages.gearbox import fuel_cost, penalised, tie
from qsim.stages.roadload import (
    aero_force,
    coastdown_rolling_force,
    grade_force,
    inertia_force,
    rolling_force,
    tractive_force,
)
from qsim.stages.wheel import adhesion_limit, over_adhesion, wheel_state


@formula
def _interp(x, xp, fp, step):
    """``numpy.interp(x, xp, fp)`` for one ``x``, the operations of numpy's C loop; the segment is
    found from a guess ``(x − xp[0])/step`` (``step``: the axis's, if uniform, else 0: a search)."""
    n = xp.shape[0]
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if step > 0.0:  # the last j with xp[j] <= x, from the guess
        j = int(min((x - xp[0]) * (1.0 / step), n - 1))
        while j < n - 1 and xp[j + 1] <= x:
            j += 1
        while j > 0 and xp[j] > x:
            j -= 1
    else:
        lo, hi = 0, n - 1
        while hi - lo > 1:
            mid = (lo + hi) >> 1
            if xp[mid] <= x:
                lo = mid
            else:
                hi = mid
        j = hi if xp[hi] <= x else lo
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    y = slope * (x - xp[j]) + fp[j]
    if math.isnan(y):
        y = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(y) and fp[j] == fp[j + 1]:
            y = fp[j]
    return y


@kernel(nogil=True, error_model="numpy")
def min_fuel(speed, accel, grade_cos, grade_sin, level, wind, road, rot_mass, wheel, fd, ratios, gb_eff, gb, brake,
             eng, fx, fx_step, fy, fy_step, flat, dflat, col0, tq_x, tq_y, tq_dy, tq_step, dr_x, dr_y, dr_dy, dr_step,
             cost, bad, out):
    """The ``min_fuel`` gear index of each interval into ``out`` (T,) (see the module text), the
    costs (:func:`qsim.stages.gearbox.fuel_cost`) and infeasibility per gear and interval into ``cost`` and
    ``bad`` (G, T): the array pass's ``choose`` arguments (a cost not computed, of a gear infeasible
    anyway, is +∞).

    ``level``: no grade anywhere; ``road``: (coastdown?, aero factor ½ρC_dA or C, A, B, m·g, c_r0, c_r1, m);
    ``wheel``: (r, adhesion?, adhesion limit); ``fd``: (ratio, η, spin W, direct?); ``gb_eff``: η per
    gear, or one for all; ``gb``: (η of the first gear, spin W); ``brake``: (share, v_min); ``eng``: (idle, launch,
    accessory shaft W on, off, torque scale, idle fuel?, idle fuel g/s, fuel cut?, stop at standstill?, max speed,
    clipped map?, shared axis?, curves held (extrapolating map)?).
    """
    t_n = speed.shape[0]
    g_n = ratios.shape[0]
    coastdown, k_aero, cd_a, cd_b, mg, cr0, cr1, mass = road
    radius, has_adhesion, adhesion_n = wheel
    fd_ratio, fd_eta, fd_spin, fd_direct = fd
    gb_eta0, gb_spin = gb
    share, v_min = brake
    idle, w_launch, acc_on, acc_off, scale, has_idle_rate, idle_rate, fuel_cut, stop, w_max, clipped, shared, hold, t_tol = eng
    unscaled = scale == 1.0
    fd_spinless, gb_spinless = fd_spin == 0.0, gb_spin == 0.0
    ny = fy.shape[0]
    # what every gear shares: the road load but for the inertia, the wheel speed, the accessories
    aero = np.empty(t_n)
    rolling = np.empty(t_n)
    grade = np.zeros(t_n)
    w_wheel = np.empty(t_n)
    p_acc = np.empty(t_n)
    rest = np.empty(t_n, dtype=np.bool_)
    for k in range(t_n):
        v = speed[k]
        aero[k] = aero_force(k_aero, v + wind[k])
        if coastdown:
            rolling[k] = coastdown_rolling_force(cd_a, cd_b, grade_cos[k], v)
        else:
            rolling[k] = rolling_force(mg, grade_cos[k], cr0, cr1, v)
        if not level:
            grade[k] = grade_force(mg, grade_sin[k])
        _, w_wheel[k], _ = wheel_state(0.0, v, radius)
        standstill = v <= 0.0
        p_acc[k] = acc_off if standstill and stop else acc_on
        # at rest (v̄ = 0, so a = 0) the gears differ in nothing the choice sees (open clutch, idle):
        # first gear's numbers are every gear's
        rest[k] = standstill and accel[k] == 0.0
    # First pass: the fuel of gears infeasible anyway (over speed, stalling, wheel spin) is skipped;
    # it matters only where no gear is feasible (choose keeps the least cost of all there, through a
    # penalty that depends on every cost), and then a second pass computes every cost.
    for attempt in range(2):
        skip = attempt == 0
        span = 0.0
        # gear by gear (the branches of one gear follow the cycle, which the processor predicts well)
        for g in range(g_n):
            ratio = ratios[g]
            eta = gb_eff[g] if gb_eff.shape[0] > 1 else gb_eta0
            for k in range(t_n):
                if g > 0 and rest[k]:
                    cost[g, k] = cost[0, k]
                    bad[g, k] = bad[0, k]
                    continue
                v = speed[k]
                standstill = v <= 0.0
                force = tractive_force(aero[k], rolling[k], grade[k], inertia_force(mass, rot_mass[g], accel[k]))
                t_wheel, _, _ = wheel_state(force, v, radius)
                # brakes: the powertrain's share of a braking torque, down to the engine-braking limit at
                # the wheel (clutch closed: the drag less the accessories' torque; needed only where recovering)
                lim = 0.0
                if recovers(t_wheel, v, v_min):
                    w_gb = w_wheel[k] * fd_ratio * ratio
                    closed = clutch_closes(w_gb, False, idle, w_launch)
                    drag = _interp(w_gb, dr_x, dr_y, dr_step) * scale if closed else 0.0
                    lim = braking_limit(min(engine_braking(drag, p_acc[k], w_gb, closed), 0.0), w_gb, ratio, eta,
                                        gb_spin, gb_spinless)
                    if not (fd_direct and fd_spinless):
                        lim = braking_limit(lim, w_wheel[k] * fd_ratio, fd_ratio, fd_eta, fd_spin, fd_spinless)
                drive = drive_torque(t_wheel, v, share, v_min, lim)
                # final drive, gearbox
                if fd_direct and fd_spinless:
                    t_fd, w_fd = drive, w_wheel[k]
                else:
                    t_fd, w_fd, _ = constant_efficiency_stage(drive, w_wheel[k], fd_ratio, fd_eta, fd_spin,
                                                              fd_spinless)
                t_in, w_in, _ = constant_efficiency_stage(t_fd, w_fd, ratio, eta, gb_spin, gb_spinless)
                # clutch (never in neutral here: a gear column fixes the gears before the run), engine
                w_e, t_clutch, opened, slipping = clutch_state(t_in, w_in, False, idle, w_launch)
                t_e = t_clutch + p_acc[k] / w_e
                if stop and standstill:
                    t_e = 0.0
                    w_e = 0.0
                # infeasible whatever the fuel: over speed, stalling, wheel spin
                early = (engine_over_speed(w_e, w_max) or (slipping and g > 0)
                         or (has_adhesion and over_adhesion(force, adhesion_n)))
                if skip and early:
                    cost[g, k] = np.inf
                    bad[g, k] = True
                    continue
                i, f = locate_cell(fx, fx_step, clipped, w_e)
                j, h = locate_cell(fy, fy_step, clipped, t_e if unscaled else t_e / scale)
                rate = scaled_fuel_rate(scale, bilinear(flat, dflat, ny, i, f, j, h))
                if has_idle_rate and opened:
                    rate = idle_rate
                fc = held(f) if hold else f  # (Curve.at: the curves held beyond their ends)
                if fuel_cut and t_e <= t_tol and not opened:  # (overrun: the cut-off needs the drag only here)
                    drag = (curve_at(dr_y, dr_dy, i, fc) if shared else _interp(w_e, dr_x, dr_y, dr_step)) * scale
                    rate, band = fuel_cut_off(rate, t_e, drag, opened, t_tol)
                    if band:
                        rate = shared_firing(rate, t_e, drag, scaled_fuel_rate(scale, along(col0, i, f)))
                if stop and standstill:
                    rate = 0.0
                t_max = (curve_at(tq_y, tq_dy, i, fc) if shared else _interp(w_e, tq_x, tq_y, tq_step)) * scale
                c = fuel_cost(rate, w_e)
                cost[g, k] = c
                bad[g, k] = early or engine_over_torque(t_e, t_max)
                span = max(span, abs(c))
        if not skip:
            break
        every = True  # a feasible gear in every interval?
        for k in range(t_n):
            found = False
            for g in range(g_n):
                if not bad[g, k]:
                    found = True
                    break
            if not found:
                every = False
                break
        if every:
            break
    span = span + 1.0
    for k in range(t_n):  # qsim.stages.gearbox.choose: the first gear of least (penalised) cost, ties included
        low = penalised(cost[0, k], bad[0, k], span)
        for g in range(1, g_n):
            low = min(low, penalised(cost[g, k], bad[g, k], span))
        top = tie(low)
        best = 0
        while penalised(cost[best, k], bad[best, k], span) > top:
            best += 1
        out[k] = best


def _step(axis) -> float:
    """A curve axis's step if uniform (a guess for the segment search; exactness does not depend on it), else 0."""
    return float(_uniform_step(np.asarray(axis, dtype=float)) or 0.0) if np.size(axis) > 1 else 0.0


def _scalar(*values) -> bool:
    return all(np.ndim(x) == 0 for x in values)


def arguments(veh, iv):
    """The arguments of :func:`min_fuel` for ``veh`` over ``iv``, or ``None`` where the pass does not
    apply (see the module text)."""
    if np.ndim(iv.speed_mps) != 1:
        return None
    memo = veh.__dict__  # (an immutable vehicle: its part of the arguments is the same every run)
    if "_gear_kernel" not in memo:
        memo["_gear_kernel"] = _vehicle_arguments(veh)
    fixed = memo["_gear_kernel"]
    if fixed is None:
        return None
    shape = iv.speed_mps.shape
    grade = np.broadcast_to(np.asarray(iv.grade_rad, dtype=float), shape)
    level = not grade.any()
    ones = np.ones(shape) if level else None
    return (_f64(iv.speed_mps), _f64(iv.accel_mps2), ones if level else np.cos(grade),
            ones if level else np.sin(grade), level, _f64(np.broadcast_to(iv.wind_mps, shape)), *fixed)


def _f64(a):
    return np.ascontiguousarray(a, dtype=float)


def _vehicle_arguments(veh):
    e, road, wh, fd, gb = veh.engine, veh.road, veh.wheel, veh.final_drive, veh.gearbox
    acc, br = veh.accessories, veh.brakes
    m = e.fuel_map
    if (veh.auxiliaries is not None or gb.loss_map is not None or e.efficiency_curve is not None
            or e.cut_torque_nm is not None or np.any(e.extra_fuel_power_w)
            or not acc.braking_drives or fd.loss_map is not None or m.policy == "raise"
            or not _scalar(road.mass_kg, road.drag_coefficient, road.frontal_area_m2, road.rolling_coefficient,
                           road.rolling_coefficient_spm, road.coastdown_a_n, road.coastdown_b_nspm,
                           road.coastdown_c_ns2pm2, wh.radius_m, wh.driven_mass_kg, fd.efficiency,
                           fd.spin_loss_w, gb.spin_loss_w, veh.final_drive_ratio, br.regen_share,
                           acc.electrical_power_w, acc.mechanical_power_w, e.torque_scale)
            or np.ndim(road.rotating_mass_kg) > 1 or np.ndim(gb.efficiency) > 1):
        return None
    n_g = veh.gear_ratios.size
    coastdown = road.model == "coastdown"
    k_aero = (road.coastdown_c_ns2pm2 if coastdown
              else 0.5 * road.air_density_kgpm3 * road.drag_coefficient * road.frontal_area_m2)
    road_args = (coastdown, float(k_aero), float(road.coastdown_a_n), float(road.coastdown_b_nspm),
                 float(road.mass_kg * road.gravity_mps2), float(road.rolling_coefficient),
                 float(road.rolling_coefficient_spm), float(road.mass_kg))
    rot = np.broadcast_to(np.asarray(road.rotating_mass_kg, dtype=float), (n_g,)).copy()
    adhesion = wh.adhesion_coefficient is not None
    wheel_args = (float(wh.radius_m), adhesion,
                  float(adhesion_limit(wh.adhesion_coefficient, wh.driven_mass_kg, wh.gravity_mps2)) if adhesion else 0.0)
    fd_args = (float(veh.final_drive_ratio), float(fd.efficiency), float(fd.spin_loss_w),
               bool(_direct(fd, veh.final_drive_ratio)))
    gb_eff = np.atleast_1d(np.asarray(gb.efficiency, dtype=float))
    if gb_eff.size not in (1, n_g):
        return None
    gb_args = (float(gb_eff[0]), float(gb.spin_loss_w))
    el, mech, eta_alt = acc.electrical_power_w, acc.mechanical_power_w, acc.alternator_efficiency
    acc_on = engine_load(el, mech, eta_alt)[2]  # the accessories' shaft power, engine on and off
    acc_off = engine_load(0.0, 0.0, eta_alt)[2]
    w_launch = e.idle_speed_radps if e.launch_speed_radps is None else e.launch_speed_radps
    eng_args = (float(e.idle_speed_radps), float(w_launch), float(acc_on), float(acc_off), float(e.torque_scale),
                e.idle_fuel_rate_gps is not None, float(e.idle_fuel_rate_gps or 0.0), bool(e.fuel_cut),
                bool(e.stop_at_standstill), float(e.max_speed_radps), m.policy == "clip",
                bool(e._shared_speed_axis), m.policy == "extrapolate",
                float(torque_tolerance(e)))
    col0 = m.__dict__.get("_along", {}).get(0.0)
    if col0 is None:  # ṁ(ω, 0) over the speed axis, as Map2D.at_x_along computes and keeps it
        m.at_x_along(m.locate_x(m.x[:1]), 0.0)
        col0 = m.__dict__["_along"][0.0]
    tq, dr = e.max_torque, e.closed_throttle_torque
    return (road_args, rot, wheel_args, fd_args, _f64(veh.gear_ratios), gb_eff, gb_args,
            (float(ENGINE_BRAKING.regen_share), float(ENGINE_BRAKING.regen_min_speed_mps)), eng_args, _f64(m.x), float(m._x_step or 0.0),
            _f64(m.y), float(m._y_step or 0.0), m._flat, m._dflat, _f64(col0), _f64(tq.x), _f64(tq.y),
            _f64(tq._dy), _step(tq.x), _f64(dr.x), _f64(dr.y), _f64(dr._dy), _step(dr.x))


def choose(veh, iv):
    """The ``min_fuel`` gear index per interval (``None`` where this pass does not apply)."""
    args = arguments(veh, iv)
    if args is None:
        return None
    n_g, n_t = veh.gear_ratios.size, iv.speed_mps.shape[0]
    out = np.empty(n_t, dtype=np.intp)
    min_fuel(*args, np.empty((n_g, n_t)), np.empty((n_g, n_t), dtype=np.bool_), out)
    return out
