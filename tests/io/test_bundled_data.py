"""The bundled data folders (cycles/, maps/) are well formed and match published numbers.

Reads only the shipped files (located relative to this test file), never the reference data set.
The files are produced by ``scripts/convert_shared_data.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parent.parent.parent
CYCLES = ROOT / "cycles"
MAPS = ROOT / "maps"
TEST_DATA = Path(__file__).parent.parent / "data"

EXPECTED_CYCLES = [
    "ece15", "ftp75", "hudds", "hwfet", "im240", "japan_10_15", "la92", "nedc", "nycc", "sc03", "udds",
    "us06", "wltc_class1", "wltc_class2", "wltc_class3a", "wltc_class3b", "tsdc_trip_42648",
]
MACHINES = ["MC_AC75", "MC_PM100_UQM", "MC_PM32", "MC_PM49", "MC_PRIUS_JPN", "GC_PRIUS_JPN"]
ENGINES = ["FC_CI67_emis", "FC_INSIGHT", "FC_PRIUS_JPN", "FC_SI102_emis", "FC_SI41_emis", "FC_SI63_emis", "FC_SI95"]
BATTERIES = ["ESS_LI7_temp_cell", "ESS_NIMH28_OVONIC_cell", "ESS_NIMH6_cell", "ESS_PB25_cell", "nissan_leaf_2013_cell"]

EFF_HEADER = ["speed_radps", "torque_nm", "efficiency"]
FUEL_HEADER = ["speed_radps", "torque_nm", "fuel_rate_gps"]
MACHINE_ENV_HEADER = ["speed_radps", "max_torque_nm", "min_torque_nm"]
ENGINE_ENV_HEADER = ["speed_radps", "max_torque_nm", "closed_throttle_torque_nm"]
CELL_HEADER = ["temperature_c", "soc", "ocv_v", "r_discharge_ohm", "r_charge_ohm", "capacity_ah",
               "coulombic_efficiency"]


def read(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and numeric body of a plain CSV file."""
    lines = path.read_text(encoding="utf-8").splitlines()
    header = [h.strip() for h in lines[0].split(",")]
    body = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:] if ln.strip()], dtype=float)
    assert body.ndim == 2 and body.shape[1] == len(header), f"{path.name}: ragged rows"
    return header, body


def cycle(name: str) -> tuple[np.ndarray, np.ndarray]:
    header, a = read(CYCLES / f"{name}.csv")
    return a[:, header.index("time_s")], a[:, header.index("speed_mps")]


def distance_km(t: np.ndarray, v: np.ndarray) -> float:
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t))) / 1000.0


def stems(pattern: str) -> list[str]:
    return sorted(p.name[: -len(".csv")] for p in MAPS.glob(pattern))


# ------------------------------------------------------------------------------------ cycles


def test_expected_cycles_present():
    present = {p.stem for p in CYCLES.glob("*.csv")}
    assert set(EXPECTED_CYCLES) <= present
    assert "nedc_segment_table" not in present  # a data source, kept in cycles/sources/
    assert (CYCLES / "sources" / "nedc_segment_table.csv").is_file()
    for f in ("SOURCES.md", "LICENSE-ADVISOR.txt", "LICENSE-Apache-2.0.txt"):
        assert (CYCLES / f).is_file(), f


@pytest.mark.parametrize("path", sorted(CYCLES.glob("*.csv")), ids=lambda p: p.stem)
def test_cycle_well_formed(path: Path):
    header, a = read(path)
    assert header[:2] == ["time_s", "speed_mps"]
    assert np.all(np.isfinite(a))
    t, v = a[:, 0], a[:, 1]
    assert len(t) >= 2
    assert np.all(np.diff(t) > 0), "time must be strictly increasing"
    assert np.all(v >= 0), "speed must be non-negative"
    assert t[0] == 0


def test_tsdc_has_grade():
    header, a = read(CYCLES / "tsdc_trip_42648.csv")
    assert header == ["time_s", "speed_mps", "grade"]
    assert np.all(np.abs(a[:, 2]) < 0.2)


def test_udds_published_length_and_distance():
    t, v = cycle("udds")
    assert t[-1] - t[0] == 1369
    assert distance_km(t, v) == pytest.approx(11.99, abs=0.01)


def test_hwfet_published_distance():
    t, v = cycle("hwfet")
    assert distance_km(t, v) == pytest.approx(16.51, abs=0.01)  # EPA: 10.26 mi


@pytest.mark.parametrize("name, checksum", [("wltc_class3b", 83758.6), ("wltc_class3a", 83496.9),
                                            ("wltc_class2", 81536.9)])
def test_wltc_gtr_checksum(name: str, checksum: float):
    t, v = cycle(name)
    assert t[-1] == 1800
    assert float(np.sum(v * 3.6)) == pytest.approx(checksum, abs=0.1)


def test_nedc_is_four_ece15_plus_eudc():
    t, v = cycle("nedc")
    te, ve = cycle("ece15")
    assert t[-1] == 1180 and te[-1] == 195
    for k in range(4):
        np.testing.assert_array_equal(v[195 * k: 195 * k + 196], ve)
    assert v.max() * 3.6 == pytest.approx(120.0)


# -------------------------------------------------------------------------------------- maps


def check_grid(path: Path, header_expected: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Long-format speed × torque file: sorted by speed then torque, complete rectangular grid."""
    header, a = read(path)
    assert header == header_expected
    assert np.all(np.isfinite(a))
    x, y, z = a[:, 0], a[:, 1], a[:, 2]
    xs, ys = np.unique(x), np.unique(y)
    assert xs.size >= 2 and ys.size >= 2
    assert len(a) == xs.size * ys.size, "grid is not complete (or has duplicates)"
    X, Y = x.reshape(xs.size, ys.size), y.reshape(xs.size, ys.size)
    assert np.all(X == xs[:, None]), "rows not sorted by speed / grid not rectangular"
    assert np.all(Y == ys[None, :]), "rows not sorted by torque within speed / grid not rectangular"
    assert np.all(np.diff(xs) > 0) and np.all(np.diff(ys) > 0)
    return xs, ys, z.reshape(xs.size, ys.size)


def check_envelope(path: Path, header_expected: list[str]) -> np.ndarray:
    header, a = read(path)
    assert header == header_expected
    assert np.all(np.isfinite(a))
    assert a.shape[0] >= 2
    assert np.all(np.diff(a[:, 0]) > 0), "envelope speed must be strictly increasing"
    assert np.all(a[:, 1] >= 0), "max torque must be >= 0"
    assert np.all(a[:, 2] <= 0), "min / closed-throttle torque must be <= 0"
    return a


def test_expected_maps_present():
    assert set(MACHINES) <= {s[: -len("_eff")] for s in stems("*_eff.csv")}
    assert set(ENGINES) <= {s[: -len("_fuel")] for s in stems("*_fuel.csv")}
    assert set(BATTERIES) <= set(stems("*_cell.csv")) | {"nissan_leaf_2013_cell"}
    assert (MAPS / "nissan_leaf_2013_cell.csv").is_file()
    for f in ("SOURCES.md", "LICENSE-ADVISOR.txt", "LICENSE-nissan-leaf-cell.txt"):
        assert (MAPS / f).is_file(), f


def test_every_map_has_an_envelope():
    grids = {s[: -len("_eff")] for s in stems("*_eff.csv")} | {s[: -len("_fuel")] for s in stems("*_fuel.csv")}
    envelopes = {s[: -len("_envelope")] for s in stems("*_envelope.csv")}
    assert grids == envelopes


@pytest.mark.parametrize("path", sorted(MAPS.glob("*_eff.csv")), ids=lambda p: p.stem)
def test_efficiency_map(path: Path):
    _xs, _ys, eff = check_grid(path, EFF_HEADER)
    assert np.all(eff > 0) and np.all(eff <= 1), "efficiency must be in (0, 1]"


@pytest.mark.parametrize("path", sorted(MAPS.glob("*_fuel.csv")), ids=lambda p: p.stem)
def test_fuel_map(path: Path):
    xs, _ys, fuel = check_grid(path, FUEL_HEADER)
    assert np.all(fuel >= 0)
    assert np.all(xs > 0)


@pytest.mark.parametrize("path", sorted(MAPS.glob("*_envelope.csv")), ids=lambda p: p.stem)
def test_envelope(path: Path):
    name = path.stem[: -len("_envelope")]
    if (MAPS / f"{name}_fuel.csv").is_file():
        a = check_envelope(path, ENGINE_ENV_HEADER)
        xs = np.unique(read(MAPS / f"{name}_fuel.csv")[1][:, 0])
    else:
        a = check_envelope(path, MACHINE_ENV_HEADER)
        xs = np.unique(read(MAPS / f"{name}_eff.csv")[1][:, 0])
    assert a[0, 0] == xs[0] and a[-1, 0] == xs[-1], "envelope should span the map's speed axis"


@pytest.mark.parametrize("path", sorted(MAPS.glob("*_cell.csv")) + [MAPS / "nissan_leaf_2013_cell.csv"],
                         ids=lambda p: p.stem)
def test_battery_table(path: Path):
    header, a = read(path)
    assert header == CELL_HEADER
    assert np.all(np.isfinite(a))
    col = {h: a[:, k] for k, h in enumerate(header)}
    temps = col["temperature_c"]
    assert np.all(np.diff(temps) >= 0), "rows sorted by temperature"
    for t in np.unique(temps):
        m = temps == t
        soc = col["soc"][m]
        assert np.all((soc >= 0) & (soc <= 1))
        assert np.all(np.diff(soc) > 0), f"SOC not strictly increasing at {t} °C"
        assert np.unique(col["capacity_ah"][m]).size == 1
        assert np.unique(col["coulombic_efficiency"][m]).size == 1
    assert np.all(col["ocv_v"] > 0)
    assert np.all(col["r_discharge_ohm"] > 0) and np.all(col["r_charge_ohm"] > 0)
    assert np.all(col["capacity_ah"] > 0)
    ce = col["coulombic_efficiency"]
    assert np.all((ce > 0) & (ce <= 1))


def test_nissan_leaf_cell_values():
    header, a = read(MAPS / "nissan_leaf_2013_cell.csv")
    col = {h: a[:, k] for k, h in enumerate(header)}
    assert sorted(set(col["temperature_c"])) == [10.0, 25.0, 40.0]
    at25 = col["temperature_c"] == 25
    assert col["capacity_ah"][at25][0] == pytest.approx(31.234)  # measured, below the 33.1 Ah rating
    assert np.all((col["ocv_v"] > 3.4) & (col["ocv_v"] < 4.2))
    assert np.all(col["r_discharge_ohm"] < 0.01)


# --------------------------------------------------------------------------------- test data


def test_hppc_log_present():
    path = TEST_DATA / "nissan_leaf_hppc_25C.csv"
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("Exclude,Time(s),")
    assert "Current(A)" in first and "Voltage(V)" in first
    assert (TEST_DATA / "SOURCES.md").is_file()
