"""Fitting the rc and kibam models to the ORNL Nissan Leaf HPPC log (25 °C, one 33.1 Ah cell).

The whole log is used (12 872 intervals after the first 1-h rest, no subsampling): one fit takes
well under a second, the module ~3 s.
"""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from qsim.battery.fit import CyclerLog, fit_kibam, fit_rc, ocv_from_rests, ocv_table, read_cycler_csv
from qsim.battery.rc import RCParams, rc_current
from qsim.battery.rint import RintParams

ROOT = Path(__file__).parent.parent.parent
LOG = Path(__file__).parent.parent / "data" / "nissan_leaf_hppc_25C.csv"


@pytest.fixture(scope="module")
def log() -> CyclerLog:
    return read_cycler_csv(LOG)


@pytest.fixture(scope="module")
def fit2(log):
    return fit_rc(log, n_branches=2)


def test_current_sign_is_read_off_the_log(log):
    # In this log CHRG rows carry positive Current(A); qsim wants discharge positive. Check the
    # physics of the converted sign: whenever current starts after a rest, the voltage moves by
    # -R·I, i.e. down for positive (discharge) current and up for negative (charge) current.
    assert np.median(log.current_a[np.array([m == "DCHG" for m in log.mode])]) > 0.0
    start = np.flatnonzero((np.abs(log.current_a[:-1]) < 0.05) & (np.abs(log.current_a[1:]) > 1.0)) + 1
    assert start.size >= 20
    dv = log.voltage_v[start] - log.voltage_v[start - 1]
    assert np.all(np.sign(dv) == -np.sign(log.current_a[start]))
    assert read_cycler_csv(LOG, charge_positive=False).current_a[start[0]] == -log.current_a[start[0]]


def test_ocv_points_from_the_rests(log):
    # Ten points: the rested full cell and the end of each of the nine 1-h rests, 10 % SOC apart,
    # OCV increasing with SOC (Li-ion). The 40-s rests between pulses are too short to count.
    soc, ocv = ocv_from_rests(log)
    assert soc.size == 10 and soc[-1] == 1.0
    np.testing.assert_allclose(np.diff(soc), 0.104, atol=0.002)
    assert np.all(np.diff(ocv) > 0.0)
    assert ocv[-1] == pytest.approx(4.182) and ocv[0] == pytest.approx(3.531)


def test_rc_fit_on_the_real_log_beats_rint(log, fit2):
    # Achieved: 11.79 mV for two branches, 17.81 mV for R0 alone (same samples, same OCV).
    # The residual is dominated by the OCV between rest points 10 % SOC apart: below SOC 0.2 the OCV
    # falls 190 mV between two points and no interpolation follows it (RMSE ≈ 24–29 mV there, both
    # models), above 0.2 the rc residual is 2–8 mV. Threshold 13 mV: 10 % above the achieved value,
    # for optimiser end-point differences, yet far below Rint, so it fails if the branch dynamics are
    # lost or mis-signed. The ratio test fails if rc is not clearly better than Rint on the same data.
    print(f"\nrc 2-branch RMSE {fit2.rmse_v * 1e3:.2f} mV, Rint {fit2.rint_rmse_v * 1e3:.2f} mV")
    assert fit2.n_fitted > 12000
    assert fit2.rmse_v < 0.013
    assert fit2.rmse_v < 0.75 * fit2.rint_rmse_v
    fit1 = fit_rc(log, n_branches=1)
    assert fit2.rmse_v <= fit1.rmse_v + 1e-6 < fit1.rint_rmse_v  # nested models: more branches never worse
    high = fit2.soc >= 0.2
    assert np.sqrt(np.nanmean(fit2.residual_v[high] ** 2)) < 0.008


def test_fitted_pulse_resistances_match_the_ornl_pulse_analysis(fit2):
    # Independent check: ORNL's pulse analysis of the same test (bundled maps/nissan_leaf_2013_cell.csv)
    # gives ΔV/ΔI at the end of the 30-s discharge pulse and of the 10-s charge pulse. The fitted
    # circuit's step response, R0 + Σ r_i·(1 - e^{-t/τ_i}), must reproduce them. Tolerance 10 %: the
    # table values come from 1-mV voltage steps of ~50–75 mV (±2 %) and vary ±8 % over SOC 0.16–0.9.
    with (ROOT / "maps" / "nissan_leaf_2013_cell.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["temperature_c"]) == 25.0 and 0.15 < float(r["soc"]) < 0.95]
    r_dis_30 = np.median([float(r["r_discharge_ohm"]) for r in rows])
    r_chg_10 = np.median([float(r["r_charge_ohm"]) for r in rows])
    p = fit2.params
    r0 = p.rint.cell.r_discharge_ohm[0]

    def step(t):
        return r0 + sum(r * (1.0 - np.exp(-t / tau)) for r, tau in zip(p.r_ohm, p.tau_s))

    assert step(30.0) == pytest.approx(r_dis_30, rel=0.10)
    assert step(10.0) == pytest.approx(r_chg_10, rel=0.10)
    assert step(30.0) > step(10.0) > r0  # the branches add resistance as the pulse goes on


def test_fit_recovers_known_parameters_from_a_synthetic_log(log, fit2):
    # Replace the measured voltage by that of a known rc cell driven by the logged current (same
    # OCV points, capacity and window): the fit must return that cell (1 % on resistances, 2 % on
    # time constants: least_squares' default tolerances) and a near-zero RMSE.
    soc_pts, ocv_pts = ocv_from_rests(log)
    cap = fit2.params.rint.cell.capacity_ah
    true = RCParams(RintParams(ocv_table(soc_pts, ocv_pts, 0.0016, cap), 1, 1), (0.0004, 0.0018), (3.0, 80.0))
    i0 = int(np.flatnonzero(log.time_s == fit2.time_s[0])[0]) - 1
    flow = rc_current(true, log.current_a[i0 + 1:], np.diff(log.time_s[i0:]), 1.0)
    voltage = log.voltage_v.copy()
    voltage[i0] = true.rint.ocv_v(np.asarray(1.0))
    voltage[i0 + 1:] = flow.end_voltage_v
    got = fit_rc(replace(log, voltage_v=voltage), 2, ocv=(soc_pts, ocv_pts), capacity_ah=cap)
    assert got.rmse_v < 1e-4
    assert got.params.rint.cell.r_discharge_ohm[0] == pytest.approx(0.0016, rel=0.01)
    np.testing.assert_allclose(got.params.r_ohm, true.r_ohm, rtol=0.01)
    np.testing.assert_allclose(got.params.tau_s, true.tau_s, rtol=0.02)


def test_kibam_fit_on_the_real_log(log, fit2):
    # KiBaM explains part of the relaxation (achieved 16.74 mV vs Rint 17.81 mV), less than the rc
    # circuit: its single redistribution time constant cannot follow both the seconds-scale and
    # minutes-scale relaxation. c and k must come out physical (0 < c < 1, 1/k within the log's
    # time scales) and the fitted wells must lose little capacity at 1C (Li-ion cell).
    from qsim.battery.kibam import kibam_time_to_empty

    kf = fit_kibam(log)
    print(f"\nkibam RMSE {kf.rmse_v * 1e3:.2f} mV, c = {kf.params.c:.3f}, k = {kf.params.k_per_s:.4g} 1/s")
    assert kf.rmse_v < kf.rint_rmse_v
    assert fit2.rmse_v < kf.rmse_v
    assert 0.05 < kf.params.c < 0.95 and 1.0 < 1.0 / kf.params.k_per_s < 3600.0
    one_c = kf.params.rint.capacity_c / 3600.0
    assert kibam_time_to_empty(kf.params, one_c)[1] > 0.9 * kf.params.rint.capacity_c
