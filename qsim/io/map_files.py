"""Map and table files that vehicles reference: read once per file version, shared read-only.

Each reader is cached by resolved path and modification time. The cached arrays are shared by every
vehicle that uses the file, so they are made read-only: a stage that wrote into one would silently
change every later run.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from qsim.battery.rint import CellTable
from qsim.core.errors import MapError, QsimError, VehicleError
from qsim.core.maps import Curve, Map2D, check_increasing, distinct, efficiency_to_loss, grid_from_long, read_table
from qsim.io.resources import locate


def frozen(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    for a in arrays:
        a.flags.writeable = False
    return arrays


@lru_cache(maxsize=128)
def motor_map(path: str, mtime: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cols = read_table(Path(path), ("speed_radps", "torque_nm", "efficiency"))
    w, t, eta = grid_from_long(cols["speed_radps"], cols["torque_nm"], cols["efficiency"],
                               ("speed_radps", "torque_nm", "efficiency"), path)
    bad = ~((eta > 0.0) & (eta <= 1.0))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise MapError(f"efficiency {eta[i, j]:g} at speed_radps={w[i]:g}, torque_nm={t[j]:g} is outside (0, 1]",
                       file=path, fix="efficiencies must be in (0, 1]")
    return frozen(w, t, efficiency_to_loss(w, t, eta))


@lru_cache(maxsize=128)
def envelope(path: str, mtime: float, second: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cols = read_table(Path(path), ("speed_radps", "max_torque_nm", second))
    check_increasing(cols["speed_radps"], "speed_radps", path)
    return frozen(cols["speed_radps"], cols["max_torque_nm"], cols[second])


@lru_cache(maxsize=128)
def power_fraction_curve(path: str, mtime: float) -> Curve:
    """An efficiency curve over the output-power fraction ``P/P_max`` (FASTSim's 1-D curves):
    columns ``power_fraction,efficiency``, fractions increasing from 0 to 1, efficiencies in (0, 1]."""
    cols = read_table(Path(path), ("power_fraction", "efficiency"))
    x, eta = cols["power_fraction"], cols["efficiency"]
    check_increasing(x, "power_fraction", path)
    if x[0] != 0.0 or x[-1] != 1.0:
        raise MapError(f"power_fraction runs from {x[0]:g} to {x[-1]:g}", file=path,
                       fix="give fractions of the maximum power from 0 to 1")
    bad = ~((eta > 0.0) & (eta <= 1.0))
    if bad.any():
        k = int(np.argmax(bad))
        raise MapError(f"efficiency {eta[k]:g} at power_fraction={x[k]:g} is outside (0, 1]", file=path,
                       fix="efficiencies must be in (0, 1]")
    x, eta = frozen(np.array(x, dtype=float), np.array(eta, dtype=float))
    return Curve(x, eta, x_name="power_fraction", y_name="efficiency", source=path)


@lru_cache(maxsize=128)
def fuel_map(path: str, mtime: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fuel-rate grid in g/s, from a ``fuel_rate_gps`` map or a ``bsfc_gpkwh`` (BSFC) map.

    A BSFC map gives ``ṁ = BSFC·T·ω / 3.6e6``; it says nothing at zero power, so its torque and speed
    axes must start above zero (the engine stage continues the fuel rate linearly below the lowest
    torque).
    """
    lines = Path(path).read_text(encoding="utf-8", errors="replace").lstrip().splitlines()
    header = lines[0] if lines else ""  # (an empty file: read_table names it)
    if "fuel_rate_gps" not in header and "bsfc_gpkwh" in header:
        cols = read_table(Path(path), ("speed_radps", "torque_nm", "bsfc_gpkwh"))
        w, t, bsfc = grid_from_long(cols["speed_radps"], cols["torque_nm"], cols["bsfc_gpkwh"],
                                    ("speed_radps", "torque_nm", "bsfc_gpkwh"), path)
        if w[0] <= 0 or t[0] <= 0:
            raise MapError("a BSFC map needs speed_radps and torque_nm above 0", file=path,
                           fix="drop the zero-speed and zero-torque rows, or give fuel_rate_gps instead")
        if np.any(bsfc <= 0):
            raise MapError("bsfc_gpkwh must be > 0", file=path, fix="correct the map")
        return frozen(w, t, bsfc * w[:, None] * t[None, :] / 3.6e6)
    cols = read_table(Path(path), ("speed_radps", "torque_nm", "fuel_rate_gps"))
    w, t, f = grid_from_long(cols["speed_radps"], cols["torque_nm"], cols["fuel_rate_gps"],
                             ("speed_radps", "torque_nm", "fuel_rate_gps"), path)
    if np.any(f < 0):
        raise MapError("negative fuel rate", file=path, fix="fuel rates must be >= 0")
    return frozen(w, t, f)


@lru_cache(maxsize=128)
def loss_torque_map(path: str, mtime: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cols = read_table(Path(path), ("speed_radps", "torque_nm", "loss_torque_nm"))
    return frozen(*grid_from_long(cols["speed_radps"], cols["torque_nm"], cols["loss_torque_nm"],
                                   ("speed_radps", "torque_nm", "loss_torque_nm"), path))


@lru_cache(maxsize=32)
def converter_curves(path: str, mtime: float, k_scale: float = 1.0):  # -> qsim.stages.converter.ConverterCurves
    """A torque converter's characteristic (speed_ratio, torque_ratio, k_factor_radps_per_sqrtnm)."""
    from qsim.stages.converter import CurveError, curves

    cols = read_table(Path(path), ("speed_ratio", "torque_ratio", "k_factor_radps_per_sqrtnm"))
    try:
        return curves(cols["speed_ratio"], cols["torque_ratio"], cols["k_factor_radps_per_sqrtnm"], k_scale,
                      source=Path(path).stem)
    except CurveError as exc:
        raise MapError(f"torque_converter.curve: {exc}", file=path,
                       fix="correct the converter characteristic") from None


@lru_cache(maxsize=32)
def cvt_efficiency(path: str, mtime: float) -> Map2D:
    """A CVT's efficiency over ratio × input torque (ratio, torque_nm, efficiency), in (0, 1]."""
    cols = read_table(Path(path), ("ratio", "torque_nm", "efficiency"))
    r, t, eta = grid_from_long(cols["ratio"], cols["torque_nm"], cols["efficiency"], ("ratio", "torque_nm", "efficiency"),
                               path)
    bad = ~((eta > 0.0) & (eta <= 1.0))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise MapError(f"gearbox.efficiency_map: efficiency {eta[i, j]:g} at ratio={r[i]:g}, torque_nm={t[j]:g} "
                       f"is outside (0, 1]", file=path, fix="efficiencies must be in (0, 1]")
    frozen(r, t, eta)
    return Map2D(r, t, eta, x_name="ratio", y_name="torque_nm", z_name="efficiency", source=path)


BATTERY_COLUMNS = ("temperature_c", "soc", "ocv_v", "r_discharge_ohm", "r_charge_ohm", "capacity_ah",
                   "coulombic_efficiency")


@lru_cache(maxsize=128)
def cell_table(path: str, mtime: float, temperature_c: float) -> CellTable:
    cols = read_table(Path(path), BATTERY_COLUMNS)
    temps = distinct(cols["temperature_c"])
    per_t = []
    for temp in temps:
        sel = cols["temperature_c"] == temp
        order = np.argsort(cols["soc"][sel])
        rows = {k: v[sel][order] for k, v in cols.items()}
        check_increasing(rows["soc"], f"soc (at temperature_c={temp:g})", path)
        if np.any(rows["soc"] < 0) or np.any(rows["soc"] > 1):
            raise MapError(f"soc outside [0, 1] at temperature_c={temp:g}", file=path, fix="give SOC as a fraction")
        for k in ("ocv_v", "r_discharge_ohm", "r_charge_ohm", "capacity_ah"):
            if np.any(rows[k] <= 0):
                raise MapError(f"{k} must be > 0 (at temperature_c={temp:g})", file=path, fix="correct the table")
        ce = rows["coulombic_efficiency"]
        if np.any((ce <= 0) | (ce > 1)):
            raise MapError("coulombic_efficiency must be in (0, 1]", file=path, fix="correct the table")
        per_t.append(rows)
    # interpolate linearly between the two table temperatures around the requested one (clamped)
    if temperature_c <= temps[0] or temps.size == 1:
        i0 = i1 = 0 if temperature_c <= temps[0] else temps.size - 1
        w = 0.0
    elif temperature_c >= temps[-1]:
        i0 = i1 = temps.size - 1
        w = 0.0
    else:
        i1 = int(np.searchsorted(temps, temperature_c))
        i0 = i1 - 1
        w = (temperature_c - temps[i0]) / (temps[i1] - temps[i0])
    a, b = per_t[i0], per_t[i1]
    soc = distinct(np.concatenate((a["soc"], b["soc"])))  # (np.union1d)
    lo, hi = max(a["soc"][0], b["soc"][0]), min(a["soc"][-1], b["soc"][-1])
    soc = soc[(soc >= lo) & (soc <= hi)]

    def mix(key: str) -> np.ndarray:
        return (1 - w) * np.interp(soc, a["soc"], a[key]) + w * np.interp(soc, b["soc"], b[key])

    soc, ocv, r_dis, r_chg = frozen(soc, mix("ocv_v"), mix("r_discharge_ohm"), mix("r_charge_ohm"))
    return CellTable(soc=soc, ocv_v=ocv, r_discharge_ohm=r_dis, r_charge_ohm=r_chg, capacity_ah=float(mix("capacity_ah").mean()),
                     coulombic_efficiency=float(mix("coulombic_efficiency").mean()), source=path)


#: The last part of every vehicle-file key that names a map or table file (each ``file_ref`` call's key).
FILE_KEYS = ("efficiency_map", "envelope", "loss_map", "fuel_map", "cell")


def file_ref(ref: str, base: Path, key: str) -> tuple[str, float]:
    try:
        return locate(ref, "maps", base_dir=base)
    except QsimError as exc:
        raise VehicleError(f"{key}: {exc.what}", fix=exc.fix) from None


@lru_cache(maxsize=128)
def motor_maps(path: str, mtime: float, env_path: str, env_mtime: float, policy: str) -> tuple[Map2D, Curve, Curve]:
    """A map machine's loss map and envelope curves (immutable: shared by every vehicle built from
    the same files, e.g. a sweep's probe vehicles)."""
    w, t, loss = motor_map(path, mtime)
    ew, tmax, tmin = envelope(env_path, env_mtime, "min_torque_nm")
    return (Map2D(w, t, loss, z_name="loss_w", source=path, policy=policy),
            Curve(ew, tmax, y_name="max_torque_nm", source=env_path),
            Curve(ew, tmin, y_name="min_torque_nm", source=env_path))


@lru_cache(maxsize=128)
def envelope_peaks(path: str, mtime: float) -> tuple[float, float, bool]:
    """A motor envelope's peak torque and peak power on its table points, and whether its signs
    are right (max ≥ 0, min ≤ 0): per file, not per vehicle built."""
    ew, tmax, tmin = envelope(path, mtime, "min_torque_nm")
    return tmax.max(), (tmax * ew).max(), not (np.any(tmax < 0) or np.any(tmin > 0))


@lru_cache(maxsize=128)
def engine_maps(path: str, mtime: float, env_path: str, env_mtime: float) -> tuple[Map2D, Curve, Curve]:
    """An engine's fuel map, full-load and closed-throttle curves (immutable: shared by every vehicle
    built from the same files)."""
    w, t, f = fuel_map(path, mtime)
    ew, tmax, tct = envelope(env_path, env_mtime, "closed_throttle_torque_nm")
    return (Map2D(w, t, f, z_name="fuel_rate_gps", source=path, policy="extrapolate"),
            Curve(ew, tmax, y_name="max_torque_nm", source=env_path),
            Curve(ew, np.minimum(tct, 0.0), y_name="closed_throttle_torque_nm", source=env_path))
