"""Compiled totals of battery-electric design variants (optional: needs ``numba``, ``qsim-vehicle[fast]``).

A sweep reports one row of totals per variant; the array chain (:func:`qsim.core.chain.evaluate` on
stacked variants, then :func:`qsim.core.audit.audit` and :func:`qsim.sweeps.summaries.summaries`) gets them by
building every flow of every stage as a (variants × intervals) array — some hundred passes over
memory — and integrating the lines. This module computes the same totals in one compiled pass per
variant, interval by interval, with nothing but the totals leaving the loop: road load, wheel,
regeneration limit, brake split, final drive, gearbox, motor map with its envelope and power
limits, bus-fed accessories, the Rint pack (the step-by-step solver :func:`qsim.kernels.rint.soc_path`,
called on each variant's bus demand as the chain calls it) and the battery's energy lines, and the
limit checks of :func:`qsim.core.feasibility.limits_bev`.

The physics is the stages' own: the pass calls their formulas (:mod:`qsim.kernels.compile`), with
scalars, in the order the chain calls them with arrays; it holds only the sequencing and which
formulas an interval needs. Its lines agree with the array chain's within round-off
(``tests/kernels/test_bev_kernel.py`` states the tolerance); the totals differ by summation order too
(a sequential sum here, a matrix–vector product there). The battery's lines (:mod:`qsim.battery.rint`'s
equations, outside this module's formulas) are still written out here.

What it does not do, the array chain still does:

* a variant that misses the trace in any interval is flagged and the caller evaluates it with the
  array chain (the shortfall, its worst interval and the limiting component come from there);
* configurations outside its scope make :func:`totals` return ``None`` and the chunk runs as array
  passes: not a battery-electric car, more than one gear, a torque-loss map on the final drive or
  gearbox, a motor other than a speed–torque map whose envelope shares the map's speed axis, a map
  with the ``raise`` policy, auxiliary subsystems, an RC or kinetic battery model, parameters that
  vary along the cycle.

numba's cache of this pass is keyed on the sources of the formulas and of :mod:`qsim.kernels.rint`
(:func:`qsim.kernels.compile.kernel`): editing a stage compiles the pass anew.
"""

from __future__ import annotations

import numpy as np

from qsim.battery.current import pack_outside, rint_lines, rint_unserved
from qsim.core.feasibility import battery_misses
from qsim.core.maps import bilinear, curve_at, held, locate_cell
from qsim.kernels.compile import formula, kernel
from qsim.kernels.rint import soc_path
from qsim.powertrains import registry
from qsim.stages.accessories import bus_load
from qsim.stages.brakes import drive_torque, friction_brakes, recovers
from qsim.stages.driveline import _direct, _spinless, constant_efficiency_stage, reflected_limit
from qsim.stages.motor import (
    electric_power,
    map_loss,
    over_power,
    over_speed,
    over_torque,
    power_limited,
    regen_torque_limit,
)
from qsim.stages.roadload import (
    aero_force,
    coastdown_rolling_force,
    geared_inertia_power,
    grade_force,
    inertia_force,
    kinetic_power,
    line_power,
    rolling_force,
    tractive_force,
)
from qsim.stages.wheel import adhesion_limit, over_adhesion, wheel_state

#: The per-interval quantities the pass integrates, in the order of its totals: the audit lines of a
#: battery-electric run (:func:`qsim.powertrains.bev.evaluate`), then what the summary integrates besides them.
LINES = ("aero", "rolling", "grade", "kinetic", "friction_brakes", "final_drive", "gearbox", "motor", "accessories",
         "battery_internal", "battery_coulombic", "battery_stored", "unserved",
         "chemical", "terminal", "regen", "traction", "stored_magnitude")
#: Columns of the totals: the integrals of :data:`LINES` (J), then the SOC at the end of the cycle.
TOTALS = tuple(f"{k}_j" for k in LINES) + ("soc_end",)

# columns of the per-variant parameter table (``par``)
(K_AERO, CD_A, CD_B, MG, CR0, CR1, MASS, ROT, GEARED, RADIUS, ADHESION_N, FD_RATIO, FD_ETA, FD_SPIN, GB_RATIO,
 GB_ETA, GB_SPIN, SHARE, V_MIN, SCALE, P_MAX, P_REGEN, W_MAX, T_REGEN, P_CHARGE, ACC_W, ETA_C, P_DIS, P_CHG, I_MAX,
 SOC_MIN, SOC_MAX, V_LOW, V_HIGH) = range(34)
N_PAR = 34


@formula
def _gear_stage(t_out, w_out, ratio, eta, spin, direct, spinless):
    """:func:`qsim.stages.driveline.gear_stage` for one interval: (input torque, input speed, loss)."""
    if spinless and direct:  # (the array stage's shortcut: what the formula gives, without its work)
        return t_out, w_out, 0.0
    return constant_efficiency_stage(t_out, w_out, ratio, eta, spin, spinless)


@kernel("qsim.kernels.rint", nogil=True, error_model="numpy")
def totals_pass(speed, accel, cos_g, sin_g, wind, dt, flags, par, mx, mx_step, my, my_step, flat, dflat, hi_y,
                hi_dy, lo_y, lo_dy, soc0, rows, tol, xs, ocv_t, ocv_s, xr, r_t, r_s, out, miss, trace, keep):
    """Totals of each variant (row of ``par``, (M, N_PAR), or one row for all) into ``out`` (M, len(TOTALS)),
    and whether it misses the trace in any interval into ``miss`` (M,); with ``keep``, every
    interval's value of each of :data:`LINES` into ``trace`` (len(LINES), M, T).

    ``speed, accel, cos_g, sin_g, wind`` (T,) the operating points (``cos_g`` 1 and ``sin_g`` 0 on a
    level cycle); ``dt`` (1, T); ``flags``: (coast-down road load, level, geared inertia subtracted,
    adhesion checked, final drive direct, spinless, gearbox direct, spinless, clipped map, envelope
    held beyond its ends); ``mx, my, flat, dflat`` the motor's loss map (:class:`qsim.core.maps.Map2D`'s
    axes and flat values and steps, ``mx_step``/``my_step`` 0 where not uniform); ``hi_y, hi_dy,
    lo_y, lo_dy`` its torque envelope on the map's speed axis; ``soc0`` (M or 1,), ``rows`` (M or 1, 4),
    ``tol`` and the tables: the pack as :func:`qsim.kernels.rint.soc_path` takes it.
    """
    m = out.shape[0]  # (a parameter the same for every variant has one row: it serves them all)
    t_n = speed.shape[0]
    coastdown, level, sub_geared, adhesion, fd_direct, fd_spinless, gb_direct, gb_spinless, clipped, hold = flags
    ny = my.shape[0]
    bus = np.empty((1, t_n))
    shaft_t = np.empty(t_n)
    shaft_w = np.empty(t_n)
    driving = np.empty(t_n, dtype=np.bool_)
    miss_drive = np.empty(t_n, dtype=np.bool_)
    path = np.empty((4, 1, t_n))
    infeasible = np.empty((1, t_n), dtype=np.bool_)
    no_par, no_gen = np.zeros((1, 11)), np.zeros((1, 1))  # (soc_path's controller: none here)
    no_on, no_events = np.zeros((1, 1), dtype=np.bool_), np.zeros(1, dtype=np.int64)
    for i in range(m):
        p = par[i if par.shape[0] > 1 else 0]
        # (scalars, not an array: the sums stay in registers)
        e_aero = e_rolling = e_grade = e_kinetic = e_friction = e_fd = e_gb = e_motor = e_acc = 0.0
        e_internal = e_coulombic = e_stored = e_unserved = e_chem = e_terminal = e_regen = e_traction = 0.0
        e_magnitude = 0.0
        # --- road load → wheel → brakes → final drive → gearbox, interval by interval. (Three short loops
        # per variant — this one, the motor's, the pack's — rather than one: with one long chain of
        # dependent operations per interval the processor overlaps fewer intervals.)
        for k in range(t_n):
            v = speed[k]
            aero = aero_force(p[K_AERO], v + wind[k])
            if coastdown:
                rolling = coastdown_rolling_force(p[CD_A], p[CD_B], cos_g[k], v)
            else:
                rolling = rolling_force(p[MG], cos_g[k], p[CR0], p[CR1], v)
            inertia = inertia_force(p[MASS], p[ROT], accel[k])
            if level:
                grade_power = 0.0
                force = tractive_force(aero, rolling, 0.0, inertia)
            else:
                grade = grade_force(p[MG], sin_g[k])
                grade_power = line_power(grade, v)
                force = tractive_force(aero, rolling, grade, inertia)
            inertia_power = line_power(inertia, v)
            if sub_geared:
                inertia_power = kinetic_power(inertia, v, geared_inertia_power(p[GEARED], accel[k], v))
            t_wheel, w_wheel, wheel_power = wheel_state(force, v, p[RADIUS])
            # brakes: the powertrain's share of a braking torque, down to the regeneration limit (the
            # machine's generating envelope and power limit, the charge power, the maximum regen torque)
            lim = 0.0  # (needed only where recovering)
            if recovers(t_wheel, v, p[V_MIN]):
                w_motor = w_wheel * p[FD_RATIO] * p[GB_RATIO]
                ci, cf = locate_cell(mx, mx_step, clipped, w_motor)
                fc = held(cf) if hold else cf
                _, t_min = power_limited(curve_at(hi_y, hi_dy, ci, fc) * p[SCALE],
                                         curve_at(lo_y, lo_dy, ci, fc) * p[SCALE], abs(w_motor), p[P_MAX],
                                         p[P_REGEN])
                lim = regen_torque_limit(t_min, w_motor, p[T_REGEN], p[P_CHARGE])
                if not gb_direct:
                    lim = reflected_limit(lim, p[GB_RATIO], p[GB_ETA])
                if not fd_direct:
                    lim = reflected_limit(lim, p[FD_RATIO], p[FD_ETA])
            drive = drive_torque(t_wheel, v, p[SHARE], p[V_MIN], lim)
            _, friction = friction_brakes(t_wheel, drive, w_wheel)
            t_fd, w_fd, fd_loss = _gear_stage(drive, w_wheel, p[FD_RATIO], p[FD_ETA], p[FD_SPIN], fd_direct,
                                              fd_spinless)
            t_gb, w_gb, gb_loss = _gear_stage(t_fd, w_fd, p[GB_RATIO], p[GB_ETA], p[GB_SPIN], gb_direct,
                                              gb_spinless)
            shaft_t[k] = t_gb
            shaft_w[k] = w_gb
            drv = t_wheel > 0.0
            driving[k] = drv
            miss_drive[k] = drv and adhesion and over_adhesion(force, p[ADHESION_N])
            d = dt[0, k]
            traction = max(wheel_power, 0.0)
            aero_power = line_power(aero, v)
            rolling_power = line_power(rolling, v)
            e_aero += aero_power * d
            e_rolling += rolling_power * d
            e_grade += grade_power * d
            e_kinetic += inertia_power * d
            e_friction += friction * d
            e_fd += fd_loss * d
            e_gb += gb_loss * d
            e_traction += traction * d
            if keep:
                trace[0, i, k] = aero_power
                trace[1, i, k] = rolling_power
                trace[2, i, k] = grade_power
                trace[3, i, k] = inertia_power
                trace[4, i, k] = friction
                trace[5, i, k] = fd_loss
                trace[6, i, k] = gb_loss
                trace[16, i, k] = traction
        # --- the motor (qsim.stages.motor.motor with a speed–torque loss map; the speed is the gearbox input's,
        # the same number as the chain's w_wheel·i_fd·i_gb) and the bus demand
        s = p[SCALE]
        for k in range(t_n):
            t_gb = shaft_t[k]
            w_gb = shaft_w[k]
            ci, cf = locate_cell(mx, mx_step, clipped, w_gb)
            cj, cg = locate_cell(my, my_step, clipped, t_gb / s)
            loss = map_loss(s, bilinear(flat, dflat, ny, ci, cf, cj, cg), t_gb, w_gb)
            mech, elec = electric_power(t_gb, w_gb, loss)
            bus[0, k] = elec + p[ACC_W]  # (the auxiliaries' bus power: none in this pass)
            if driving[k]:  # the envelope and the limits: only a shortfall in traction misses the trace
                fc = held(cf) if hold else cf
                t_max, t_min = power_limited(curve_at(hi_y, hi_dy, ci, fc) * s, curve_at(lo_y, lo_dy, ci, fc) * s,
                                             abs(w_gb), p[P_MAX], p[P_REGEN])
                miss_drive[k] = (miss_drive[k] or over_power(mech, p[P_MAX], p[P_REGEN])
                                 or over_torque(t_gb, t_max, t_min) or over_speed(w_gb, p[W_MAX]))
            d = dt[0, k]
            regen = max(-mech, 0.0)
            e_motor += loss * d
            e_acc += p[ACC_W] * d
            e_regen += regen * d
            if keep:
                trace[7, i, k] = loss
                trace[8, i, k] = p[ACC_W]
                trace[15, i, k] = regen
        # --- the pack: its SOC path for this variant's bus demand, then its energy lines
        j = i if rows.shape[0] > 1 else 0
        q = i if soc0.shape[0] > 1 else 0
        soc_path(bus, dt, soc0[q:q + 1], rows[j:j + 1], tol, xs, ocv_t, ocv_s, xr, r_t, r_s, path, infeasible,
                 0, no_par, no_gen, no_on, no_events)
        eta_c = p[ETA_C]
        missed = False
        outside = False  # the path leaves the SOC window: the array passes hold it inside (qsim.battery.limits)
        for k in range(t_n):
            power = bus[0, k]
            ocv = path[0, 0, k]
            r = path[1, 0, k]
            cur = path[2, 0, k]
            soc = path[3, 0, k]
            bad = infeasible[0, k]
            d = dt[0, k]
            charging = power < 0.0
            eff = eta_c if charging else 1.0
            chem, internal, terminal, coulombic, stored, v_term = rint_lines(ocv, r, cur, d, eff, charging, eta_c)
            unserved = rint_unserved(power, terminal, bad)
            outside = outside or pack_outside(soc, p[SOC_MIN], p[SOC_MAX])
            if driving[k] and not missed:
                # (the pack's flags as qsim.battery.rint.rint sets them)
                b_power, b_current, b_voltage, b_soc = battery_misses(
                    bad or power > p[P_DIS] or power < -p[P_CHG], unserved, abs(cur) > p[I_MAX],
                    (v_term < p[V_LOW]) or (v_term > p[V_HIGH]),
                    (soc < p[SOC_MIN] - 1e-12) or (soc > p[SOC_MAX] + 1e-12), terminal)
                missed = miss_drive[k] or b_power or b_current or b_voltage or b_soc
            e_internal += internal * d
            e_coulombic += coulombic * d
            e_stored += stored * d
            e_unserved += unserved * d
            e_chem += chem * d
            e_terminal += terminal * d
            e_magnitude += abs(stored) * d
            if keep:
                trace[9, i, k] = internal
                trace[10, i, k] = coulombic
                trace[11, i, k] = stored
                trace[12, i, k] = unserved
                trace[13, i, k] = chem
                trace[14, i, k] = terminal
                trace[17, i, k] = abs(stored)
        sums = (e_aero, e_rolling, e_grade, e_kinetic, e_friction, e_fd, e_gb, e_motor, e_acc, e_internal, e_coulombic,
                e_stored, e_unserved, e_chem, e_terminal, e_regen, e_traction, e_magnitude)
        for c in range(len(sums)):
            out[i, c] = sums[c]
        out[i, len(sums)] = path[3, 0, t_n - 1]
        miss[i] = missed or outside  # (re-run by the array passes: qsim.sweeps.groups)


def _rows(x, m: int):
    """``x`` (a scalar, or one value per variant shaped ``(m,)``, ``(m, 1)``, ``(1,)``…) as ``(m,)`` or
    ``(1,)``; ``None`` if it has another shape (a value along the cycle)."""
    a = np.asarray(x, dtype=float)
    if a.size == 1:
        return a.reshape(1)
    if a.size == m and (a.ndim == 1 or a.shape[-1] == 1):
        return a.reshape(m)
    return None


def arguments(veh, iv, m: int):
    """The vehicle's part of :func:`totals_pass`'s arguments for ``m`` stacked variants over ``iv``,
    or ``None`` where the pass does not apply (see the module text)."""
    mo, b, road, fd, gb = veh.motor, veh.battery, veh.road, veh.final_drive, veh.gearbox
    if (not registry.of(veh).compiled_totals or veh.battery_model is not None or veh.auxiliaries is not None
            or np.size(veh.gear_ratios) != 1 or fd.loss_map is not None or gb.loss_map is not None
            or mo.model != "map" or not mo._shared_speed_axis or mo.loss_map.policy == "raise"
            or np.ndim(iv.speed_mps) != 1):
        return None
    gr = np.reshape(veh.gear_ratios, ())
    moving_rot = road.rotating_mass_kg
    fixed = road.fixed_rotating_mass_kg
    if fixed is None:
        sub_geared, geared = False, 0.0
    else:
        geared = np.subtract(moving_rot, fixed)
        sub_geared = bool(np.ndim(geared) or geared != 0.0)
    coastdown = road.model == "coastdown"
    k_aero = (road.coastdown_c_ns2pm2 if coastdown
              else 0.5 * road.air_density_kgpm3 * road.drag_coefficient * road.frontal_area_m2)
    wh = veh.wheel
    adhesion = wh.adhesion_coefficient is not None
    ns = b.cells_series
    acc = veh.accessories
    cols = [None] * N_PAR
    cols[K_AERO], cols[CD_A], cols[CD_B] = k_aero, road.coastdown_a_n, road.coastdown_b_nspm
    cols[MG] = road.mass_kg * road.gravity_mps2
    cols[CR0], cols[CR1] = road.rolling_coefficient, road.rolling_coefficient_spm
    cols[MASS], cols[ROT], cols[GEARED] = road.mass_kg, moving_rot, geared
    cols[RADIUS] = wh.radius_m
    cols[ADHESION_N] = adhesion_limit(wh.adhesion_coefficient, wh.driven_mass_kg, wh.gravity_mps2) if adhesion else 0.0
    cols[FD_RATIO], cols[FD_ETA], cols[FD_SPIN] = veh.final_drive_ratio, fd.efficiency, fd.spin_loss_w
    cols[GB_RATIO], cols[GB_ETA], cols[GB_SPIN] = gr, gb.efficiency, gb.spin_loss_w
    cols[SHARE], cols[V_MIN] = veh.brakes.regen_share, veh.brakes.regen_min_speed_mps
    cols[SCALE], cols[P_MAX], cols[P_REGEN] = mo.torque_scale, mo.max_power_w, mo.max_regen_power_w
    cols[W_MAX], cols[T_REGEN] = mo.max_speed_radps, veh.regen_max_torque_nm
    cols[P_CHARGE] = b.max_charge_power_w + acc.electrical_power_w
    cols[ACC_W] = bus_load(acc.electrical_power_w, acc.mechanical_power_w)
    cols[ETA_C], cols[P_DIS], cols[P_CHG], cols[I_MAX] = b.eta_c, b.max_discharge_power_w, b.max_charge_power_w, \
        b.max_current_a
    cols[SOC_MIN], cols[SOC_MAX] = b.soc_min, b.soc_max
    cols[V_LOW], cols[V_HIGH] = ns * b.min_cell_voltage_v, ns * b.max_cell_voltage_v
    per = [_rows(c, m) for c in cols]
    soc0 = _rows(veh.soc_init, m)
    if any(c is None for c in per) or soc0 is None:
        return None
    k = max(c.size for c in per)
    par = np.ascontiguousarray(np.stack([np.broadcast_to(c, (k,)) for c in per], axis=-1))
    rows = b._kernel_rows
    if rows.shape[0] not in (1, m):
        return None
    lm, hi, lo = mo.loss_map, mo.max_torque, mo.min_torque
    # (the flags of totals_pass but the level one, which is the cycle's)
    flags = tuple(bool(f) for f in (coastdown, sub_geared, adhesion, _direct(fd, veh.final_drive_ratio), _spinless(fd),
                                    _direct(gb, gr), _spinless(gb), lm.policy == "clip", lm.policy == "extrapolate"))
    return (flags, par, _f64(lm.x), float(lm._x_step or 0.0), _f64(lm.y), float(lm._y_step or 0.0), _f64(lm._flat),
            _f64(lm._dflat), _f64(hi.y), _f64(hi._dy), _f64(lo.y), _f64(lo._dy), _f64(soc0), rows)


def _f64(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def totals(veh, iv, m: int, trace: bool = False):
    """Totals of the ``m`` stacked variants of ``veh`` over ``iv``: ``(columns, missed, lines)`` —
    ``columns`` a dict of :data:`TOTALS` → (m,), ``missed`` (m,) the variants that miss the trace in some
    interval (their totals are not to be used), ``lines`` with ``trace`` the per-interval values of
    :data:`LINES` as a dict of (m, T) arrays (else ``None``); ``None`` where this pass does not apply."""
    args = arguments(veh, iv, m)
    if args is None:
        return None
    flags, par, *rest = args
    shape = iv.speed_mps.shape
    grade = np.broadcast_to(np.asarray(iv.grade_rad, dtype=float), shape)
    level = not grade.any()
    flags = (flags[0], bool(level), *flags[1:])
    cos_g = np.ones(shape) if level else np.cos(grade)
    sin_g = np.zeros(shape) if level else np.sin(grade)
    t_n = shape[0]
    out = np.empty((m, len(TOTALS)))
    miss = np.empty(m, dtype=np.bool_)
    lines = np.empty((len(LINES), m, t_n) if trace else (len(LINES), 1, 1))
    dt = _f64(np.asarray(iv.dt_s, dtype=float).reshape(1, t_n))
    tab = veh.battery._kernel_tables
    totals_pass(_f64(iv.speed_mps), _f64(iv.accel_mps2), cos_g, sin_g, _f64(np.broadcast_to(iv.wind_mps, shape)),
                dt, flags, par, *rest, 1e-10, *tab, out, miss, lines, trace)
    cols = {c: out[:, n] for n, c in enumerate(TOTALS)}
    return cols, miss, ({k: lines[n] for n, k in enumerate(LINES)} if trace else None)


def _warm() -> None:
    """Load (or compile, the first time) the pass now, at import, with arguments of the types a
    sweep passes: a sweep's worker server imports this module before it forks its workers."""
    from qsim.kernels.rint import row_params, tables

    one, t = np.ones(2), np.zeros(1)
    flags = (False,) * 10
    tab = tables(np.array([0.0, 1.0]), np.array([3.0, 4.0]), np.array([0.0, 1.0, 2.0, 3.0]), np.full(4, 0.01))
    grid = np.zeros(4)
    totals_pass(one, t.repeat(2), one, t.repeat(2), t.repeat(2), np.ones((1, 2)), flags, np.ones((1, N_PAR)),
                np.array([0.0, 1.0]), 1.0, np.array([-1.0, 1.0]), 2.0, grid, grid.copy(), np.ones(2), t.repeat(2),
                -np.ones(2), t.repeat(2), np.full(1, 0.5), row_params(3600.0, 1.0, 1.0, 1.0), 1e-10, *tab,
                np.empty((1, len(TOTALS))), np.empty(1, dtype=np.bool_), np.empty((len(LINES), 1, 1)), False)


_warm()
