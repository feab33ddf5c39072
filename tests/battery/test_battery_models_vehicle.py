"""The rc and kibam battery models inside a vehicle: the audit closes, and the limiting cases hold.

The polarisation line (energy into the RC capacitors, or into the imbalance of the KiBaM wells) is
its own audit line, so the balance must still close to round-off.
"""

import pytest

import qsim

RC = {"battery.model": "rc", "battery.rc_r_ohm": [0.000244, 0.002016], "battery.rc_tau_s": [2.23, 55.5]}
KIBAM = {"battery.model": "kibam", "battery.kibam_c": 0.395, "battery.kibam_k_per_s": 0.0158}


@pytest.mark.parametrize("overrides", [RC, KIBAM], ids=["rc", "kibam"])
@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_audit_closes_with_battery_model(overrides, cycle):
    s = qsim.simulate(qsim.load_vehicle("compact_bev", overrides=overrides), cycle).summary()
    assert abs(s["balance_residual_j"]) < 1e-9 * s["throughput_j"]
    assert "battery_polarisation" in s["losses_j"]


def test_rc_branch_adds_loss_over_rint():
    # an RC branch in series adds resistance: the pack dissipates more, so more energy is drawn
    base = qsim.simulate("compact_bev", "us06").summary()
    rc = qsim.simulate(qsim.load_vehicle("compact_bev", overrides=RC), "us06").summary()
    assert rc["losses_j"]["battery_internal"] > base["losses_j"]["battery_internal"]
    assert rc["battery_j"] > base["battery_j"]


def test_kibam_with_fast_rate_constant_is_rint():
    # with a very fast k the two wells stay level: KiBaM is an ideal charge bucket, i.e. rint
    fast = {**KIBAM, "battery.kibam_k_per_s": 1e6}
    base = qsim.simulate("compact_bev", "udds").summary()
    kb = qsim.simulate(qsim.load_vehicle("compact_bev", overrides=fast), "udds").summary()
    assert kb["battery_j"] == pytest.approx(base["battery_j"], rel=1e-6)
    assert kb["soc_end"] == pytest.approx(base["soc_end"], abs=1e-8)


def test_rc_needs_its_parameters():
    with pytest.raises(qsim.QsimError, match="rc_r_ohm"):
        qsim.load_vehicle("compact_bev", overrides={"battery.model": "rc"})
