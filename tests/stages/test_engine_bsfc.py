"""A BSFC map and the equivalent fuel-rate map give the same fuel (ṁ = BSFC·T·ω / 3.6e6)."""

import shutil
from pathlib import Path

import numpy as np
import pytest

import qsim
from qsim.core.errors import QsimError

ROOT = Path(__file__).resolve().parent.parent.parent


def _bsfc_copy(tmp_path: Path) -> Path:
    rows = np.genfromtxt(ROOT / "maps" / "FC_SI95_fuel.csv", delimiter=",", names=True)
    power_kw = rows["speed_radps"] * rows["torque_nm"] / 1000.0
    bsfc = rows["fuel_rate_gps"] * 3600.0 / power_kw  # g/kWh, exact inverse of the conversion
    out = tmp_path / "bsfc.csv"
    with out.open("w") as fh:
        fh.write("speed_radps,torque_nm,bsfc_gpkwh\n")
        for w, t, b in zip(rows["speed_radps"], rows["torque_nm"], bsfc):
            fh.write(f"{float(w)!r},{float(t)!r},{float(b)!r}\n")
    return out


def test_bsfc_map_matches_fuel_rate_map(tmp_path):
    bsfc = _bsfc_copy(tmp_path)
    shutil.copy(ROOT / "maps" / "FC_SI95_envelope.csv", tmp_path / "env.csv")
    base = qsim.load_vehicle("midsize_conventional")
    alt = qsim.load_vehicle(base, overrides={"engine.fuel_map": str(bsfc), "engine.envelope": str(tmp_path / "env.csv")})
    a = qsim.simulate(base, "udds").summary()["fuel_g"]
    b = qsim.simulate(alt, "udds").summary()["fuel_g"]
    assert b == pytest.approx(a, rel=1e-12)


def test_bsfc_map_with_zero_torque_is_rejected(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("speed_radps,torque_nm,bsfc_gpkwh\n100,0,300\n100,50,250\n200,0,300\n200,50,250\n")
    with pytest.raises(QsimError, match="above 0"):
        qsim.load_vehicle("midsize_conventional", overrides={"engine.fuel_map": str(bad)})
