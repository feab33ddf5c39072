"""Hand-made test vehicles, maps and cycles written to a temporary folder.

Every number here is chosen so that the tests can compute the expected result by hand:

* a motor map of one flat efficiency ``η_m`` (the loss ``T·ω·(1/η - 1)`` is bilinear in speed and
  torque, so bilinear interpolation reproduces it exactly inside cells whose corners are all at
  non-zero speed and non-zero torque of one sign — the grid below keeps its zero rows thin);
* a battery cell of constant OCV and constant resistance;
* a Willans-line engine, fuel power ``P_f = (T + T_f)·ω / e``, which is bilinear in (ω, T) and hence
  reproduced exactly by the bilinear map (and by its linear extrapolation);
* cycles given sample by sample.

Standard gravity is written here, not imported from qsim, so the tests do not share the code's
constant by construction.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np

G = 9.80665  # standard gravity, m/s² (3rd CGPM, 1901)
GASOLINE_LHV_JPKG = 42.6e6  # the documented default for fuel = "gasoline"


# ------------------------------------------------------------------------------------- TOML


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(type(v))


def toml_dumps(doc: dict[str, Any], prefix: str = "") -> str:
    """A minimal TOML writer for nested dicts of scalars and lists (enough for vehicle files)."""
    lines = [f"{k} = {_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in doc.items():
        if isinstance(v, dict):
            name = f"{prefix}{k}"
            out += f"\n[{name}]\n" + toml_dumps(v, prefix=f"{name}.")
    return out


def write_toml(path: Path, doc: dict[str, Any]) -> Path:
    path.write_text(toml_dumps(doc), encoding="utf-8")
    return path


# ------------------------------------------------------------------------------------- maps

MOTOR_SPEEDS_RADPS = (0.0, 1.0, 600.0, 1200.0)
MOTOR_TORQUES_NM = (-400.0, -1.0, 0.0, 1.0, 400.0)


def flat_motor_map(folder: Path, eta: float, max_torque_nm: float = 400.0, max_speed_radps: float = 1200.0,
                   stem: str = "flat_motor") -> tuple[Path, Path]:
    """An efficiency map of one value ``eta`` and a flat ±``max_torque_nm`` envelope."""
    eff = folder / f"{stem}_eff.csv"
    rows = ["speed_radps,torque_nm,efficiency"]
    for w in MOTOR_SPEEDS_RADPS:
        for t in MOTOR_TORQUES_NM:
            rows.append(f"{w!r},{t!r},{eta!r}")
    eff.write_text("\n".join(rows) + "\n", encoding="utf-8")
    env = folder / f"{stem}_envelope.csv"
    env.write_text("speed_radps,max_torque_nm,min_torque_nm\n"
                   f"0.0,{max_torque_nm!r},{-max_torque_nm!r}\n"
                   f"{max_speed_radps!r},{max_torque_nm!r},{-max_torque_nm!r}\n", encoding="utf-8")
    return eff, env


def cell_table(folder: Path, ocv_v: float | tuple[float, float] = 3.7, r_ohm: float = 0.002,
               capacity_ah: float = 50.0, coulombic_efficiency: float = 1.0, stem: str = "cell",
               r_charge_ohm: float | None = None) -> Path:
    """A one-temperature cell table: constant OCV (or linear from SOC 0 to 1) and resistance."""
    lo, hi = (ocv_v, ocv_v) if np.isscalar(ocv_v) else ocv_v
    rc = r_ohm if r_charge_ohm is None else r_charge_ohm
    path = folder / f"{stem}.csv"
    rows = ["temperature_c,soc,ocv_v,r_discharge_ohm,r_charge_ohm,capacity_ah,coulombic_efficiency"]
    for soc in (0.0, 0.5, 1.0):
        rows.append(f"25.0,{soc!r},{lo + (hi - lo) * soc!r},{r_ohm!r},{rc!r},{capacity_ah!r},"
                    f"{coulombic_efficiency!r}")
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


ENGINE_SPEEDS_RADPS = (50.0, 300.0, 700.0)
ENGINE_TORQUES_NM = (0.0, 100.0, 200.0)


def willans_engine(folder: Path, e: float = 0.4, friction_torque_nm: float = 10.0,
                   max_torque_nm: float = 200.0, drag_torque_nm: float = -20.0,
                   lhv_jpkg: float = GASOLINE_LHV_JPKG, stem: str = "willans") -> tuple[Path, Path]:
    """Fuel map of a Willans-line engine ``ṁ = (T + T_f)·ω / (e·LHV)`` (g/s) and a flat envelope."""
    fuel = folder / f"{stem}_fuel.csv"
    rows = ["speed_radps,torque_nm,fuel_rate_gps"]
    for w in ENGINE_SPEEDS_RADPS:
        for t in ENGINE_TORQUES_NM:
            rows.append(f"{w!r},{t!r},{float(willans_fuel_gps(w, t, e, friction_torque_nm, lhv_jpkg))!r}")
    fuel.write_text("\n".join(rows) + "\n", encoding="utf-8")
    env = folder / f"{stem}_envelope.csv"
    env.write_text("speed_radps,max_torque_nm,closed_throttle_torque_nm\n"
                   f"50.0,{max_torque_nm!r},{drag_torque_nm!r}\n"
                   f"700.0,{max_torque_nm!r},{drag_torque_nm!r}\n", encoding="utf-8")
    return fuel, env


def willans_fuel_gps(w, t, e=0.4, friction_torque_nm=10.0, lhv_jpkg=GASOLINE_LHV_JPKG):
    return (np.asarray(t) + friction_torque_nm) * np.asarray(w) / (e * lhv_jpkg) * 1000.0


# ------------------------------------------------------------------------------------- vehicles

BEV_BASE: dict[str, Any] = {
    "schema_version": 1,
    "name": "test_bev",
    "powertrain": "bev",
    "chassis": {"mass_kg": 1500.0},
    "road_load": {"model": "physical", "drag_coefficient": 0.3, "frontal_area_m2": 2.0,
                  "rolling_coefficient": 0.01, "air_density_kgpm3": 1.2},
    "wheel": {"radius_m": 0.3},
    "final_drive": {"ratio": 8.0, "efficiency": 0.95},
    "motor": {"model": "map", "efficiency_map": "flat_motor_eff.csv",
              "envelope": "flat_motor_envelope.csv"},
    "battery": {"model": "rint", "cell": "cell.csv", "cells_series": 100, "cells_parallel": 1,
                "soc_init": 0.9},
}

CONV_BASE: dict[str, Any] = {
    "schema_version": 1,
    "name": "test_conventional",
    "powertrain": "conventional",
    "chassis": {"mass_kg": 1200.0},
    "road_load": {"model": "physical", "drag_coefficient": 0.3, "frontal_area_m2": 2.0,
                  "rolling_coefficient": 0.01, "air_density_kgpm3": 1.2},
    "wheel": {"radius_m": 0.3},
    "final_drive": {"ratio": 4.0, "efficiency": 0.96},
    "gearbox": {"ratios": [3.5], "efficiency": 0.97},
    "engine": {"model": "map", "fuel_map": "willans_fuel.csv", "envelope": "willans_envelope.csv",
               "idle_speed_radps": 80.0, "fuel": "gasoline", "fuel_cut": True},
}


def merge(base: dict[str, Any], changes: dict[str, Any] | None) -> dict[str, Any]:
    """Deep copy of ``base`` with ``changes`` applied; dotted keys reach into tables, None deletes."""
    doc = copy.deepcopy(base)
    for key, value in (changes or {}).items():
        parts = key.split(".")
        node = doc
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        if value is None:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    return doc


def bev_file(folder: Path, changes: dict[str, Any] | None = None, eta_motor: float = 0.9,
             cell: dict[str, Any] | None = None, name: str = "test_bev.toml") -> Path:
    """Write the test BEV (flat-efficiency motor map, constant-OCV cell) and its data files."""
    flat_motor_map(folder, eta_motor)
    cell_table(folder, **(cell or {}))
    return write_toml(folder / name, merge(BEV_BASE, changes))


def conventional_file(folder: Path, changes: dict[str, Any] | None = None, engine: dict[str, Any] | None = None,
                      name: str = "test_conventional.toml") -> Path:
    """Write the test conventional car (Willans-line engine) and its data files."""
    willans_engine(folder, **(engine or {}))
    return write_toml(folder / name, merge(CONV_BASE, changes))


# ------------------------------------------------------------------------------------- results


def assert_same_run(a, b) -> None:
    """Two :class:`qsim.Result` are the same run to the bit: every time-series column and the summary."""
    ta, tb = a.timeseries_arrays(), b.timeseries_arrays()
    assert ta.keys() == tb.keys()
    for k in ta:
        np.testing.assert_array_equal(np.broadcast_to(ta[k], np.shape(tb[k])), tb[k], err_msg=k)
    assert a.summary() == b.summary()


# ------------------------------------------------------------------------------------- cycles


def cycle(time_s, speed_mps, name: str = "test", **columns):
    """An in-memory :class:`qsim.Cycle` (validated arrays are the caller's job)."""
    from qsim.core.cycle import Cycle

    extra = {k: (None if v is None else np.asarray(v, dtype=float)) for k, v in columns.items()}
    gear = columns.get("gear")
    if gear is not None:
        extra["gear"] = np.asarray(gear, dtype=np.int64)
    return Cycle(name=name, time_s=np.asarray(time_s, dtype=float), speed_mps=np.asarray(speed_mps, dtype=float),
                 **extra)


def write_cycle_csv(path: Path, columns: dict[str, Any]) -> Path:
    """Write columns (name → sequence) as a CSV file."""
    names = list(columns)
    n = len(columns[names[0]])
    rows = [",".join(names)] + [",".join(repr(float(columns[c][k])) if not isinstance(columns[c][k], str)
                                         else columns[c][k] for c in names) for k in range(n)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path
