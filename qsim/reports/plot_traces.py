"""Plots over time: speed (with trace misses), power flows, battery state of charge.

Presentation units: km/h, kW, % (the data stay SI).
"""

from __future__ import annotations

import numpy as np

from qsim.core.errors import QsimError
from qsim.reports.plot_common import COLORS, figure_title, footnote, new_figure
from qsim.studies.compare import ResultData


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start and end index (exclusive) of each run of True in ``mask``."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2], edges[1::2]))


def _shade_misses(ax, data: ResultData, label: bool = True) -> bool:
    cols = data.columns
    miss = np.asarray(cols["trace_miss"], dtype=bool)
    if not miss.any():
        return False
    t_end = cols["time_s"]
    t_start = t_end - cols["dt_s"]
    limit = data.summary.get("trace_miss_limit")
    text = f"trace missed ({data.summary['trace_miss_s']:.0f} s" + (f", limited by {limit})" if limit else ")")
    for n, (a, b) in enumerate(_runs(miss)):
        ax.axvspan(t_start[a], t_end[b - 1], color=COLORS["miss"], alpha=0.15, linewidth=0, zorder=0,
                   label=text if (label and n == 0) else None)
    return True


def _steps(data: ResultData, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-interval values as a step line over each interval [t - dt, t]."""
    t_end = data.columns["time_s"]
    t_start = t_end - data.columns["dt_s"]
    x = np.column_stack((t_start, t_end)).ravel()
    y = np.repeat(np.asarray(values, dtype=float), 2)
    return x, y


def _prescribed_trace(data: ResultData):
    """Prescribed speed samples of the cycle when it can be reloaded unchanged, else ``None``."""
    from qsim.core.cycle import load_cycle

    try:
        cyc = load_cycle(data.summary["cycle"])
    except QsimError:
        return None
    if cyc.sha256 != data.summary.get("cycle_sha256"):
        return None
    return cyc


def _kw(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=float) / 1000.0


def plot_speed(data: ResultData):
    """Speed trace: prescribed (cycle samples), achieved (follow mode) and shaded trace misses."""
    fig, (ax,) = new_figure(11, 4.2)
    cols, s = data.columns, data.summary
    follow = s.get("trace_miss_mode") == "follow"
    cyc = _prescribed_trace(data)
    if cyc is not None:
        ax.plot(cyc.time_s, cyc.speed_mps * 3.6, color=COLORS["prescribed"], linewidth=1.2,
                label=f"prescribed ({s['cycle']})")
    else:  # the cycle file is not at hand: its interval means are in the result
        ax.plot(*_steps(data, cols.get("prescribed_speed_mps", cols["speed_mps"]) * 3.6),
                color=COLORS["prescribed"], linewidth=1.2, label=f"prescribed ({s['cycle']}, interval means)")
    if follow or "achieved_speed_mps" in cols:
        v = cols.get("achieved_speed_mps", cols["speed_mps"])
        ax.plot(*_steps(data, v * 3.6), color=COLORS["achieved"], linewidth=1.1, label="achieved (interval means)")
    shaded = _shade_misses(ax, data)
    if shaded and not follow and "achieved_speed_mps" not in cols:
        # flag mode evaluates the prescribed trace: the achievable speed is not known in the misses
        miss = np.asarray(cols["trace_miss"], dtype=bool)
        x, y = _steps(data, np.where(miss, cols["speed_mps"] * 3.6, np.nan))
        ax.plot(x, y, color=COLORS["miss"], linewidth=2.2, label="not achievable (achieved speed not evaluated)")
        footnote(fig, "flag mode: the prescribed trace was evaluated and its misses flagged; "
                  "run with --trace-miss follow to see the achievable speed")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [km/h]")
    ax.set_xlim(0.0, float(cols["time_s"][-1]))
    ax.set_ylim(bottom=0.0)
    _headroom(ax, 0.22)
    ax.legend(loc="upper right", fontsize=8.5, framealpha=0.9, ncols=2)
    km = s["distance_m"] / 1000.0
    figure_title(fig, data, f"speed ({km:.2f} km in {s['duration_s']:.0f} s)")
    return fig


def plot_power(data: ResultData):
    """Power flows over time: at the wheels (traction, braking) and in the powertrain."""
    fig, (top, bottom) = new_figure(11, 6.6, rows=2, sharex=True)
    cols = data.columns
    t = cols["time_s"]
    top.plot(*_steps(data, _kw(cols["wheel_power_w"])), color=COLORS["wheel"], linewidth=0.9,
             label="wheel power (+ traction, − braking)")
    # braking, stacked below zero: regenerated (motor shaft) first, then the friction brakes
    regen = np.zeros_like(t, dtype=float)
    if "motor_mech_power_w" in cols:
        regen = np.minimum(_kw(cols["motor_mech_power_w"]), 0.0)
        if regen.any():
            x, y = _steps(data, regen)
            top.fill_between(x, y, 0.0, color=COLORS["motor"], alpha=0.5, linewidth=0,
                             label="regenerated (at the motor shaft)")
    if "loss_friction_brakes_w" in cols:
        x, y0 = _steps(data, regen)
        _, y1 = _steps(data, regen - _kw(cols["loss_friction_brakes_w"]))
        top.fill_between(x, y1, y0, color=COLORS["brakes"], alpha=0.5, linewidth=0,
                         label="friction brakes (absorbed)")
    top.set_ylabel("power at the wheels [kW]")
    top.set_title("at the wheels", fontsize=10, loc="left")
    if "battery_power_w" in cols:
        x, y = _steps(data, _kw(cols["battery_power_w"]))
        bottom.fill_between(x, y, 0.0, color=COLORS["battery"], alpha=0.45, linewidth=0,
                            label="battery terminals (+ discharge, − charge)")
    if "motor_elec_power_w" in cols:
        bottom.plot(*_steps(data, _kw(cols["motor_elec_power_w"])), color=COLORS["motor"], linewidth=0.9,
                    label="motor + inverter, electric")
    if "source_fuel_w" in cols:
        bottom.plot(*_steps(data, _kw(cols["source_fuel_w"])), color=COLORS["fuel"], linewidth=0.8,
                    label="fuel power (LHV)")
    if "genset_power_w" in cols:
        bottom.plot(*_steps(data, _kw(cols["genset_power_w"])), color=COLORS["engine"], linewidth=0.9,
                    label="genset, electric")
    elif "engine_torque_nm" in cols:
        shaft = cols["engine_torque_nm"] * cols["engine_speed_radps"]
        bottom.plot(*_steps(data, _kw(shaft)), color=COLORS["engine"], linewidth=0.9, label="engine shaft power")
    bottom.set_ylabel("powertrain power [kW]")
    bottom.set_title("in the powertrain", fontsize=10, loc="left")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.axhline(0.0, color="#333333", linewidth=0.6)
        _shade_misses(ax, data, label=ax is top)
        ax.legend(loc="upper right", fontsize=8.5, framealpha=0.9, ncols=2)
        ax.set_xlim(0.0, float(t[-1]))
        _headroom(ax)
    figure_title(fig, data, "power flows")
    return fig


def _headroom(ax, share: float = 0.3) -> None:
    """Leave room above the data for the legend."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + share * (hi - lo))


def plot_soc(data: ResultData):
    """Battery state of charge over time, with the pack's usable window when the vehicle is at hand."""
    fig, (ax,) = new_figure(11, 3.8)
    cols, s = data.columns, data.summary
    t = np.concatenate(([cols["time_s"][0] - cols["dt_s"][0]], cols["time_s"]))
    soc = np.concatenate(([s["soc_start"]], cols["soc"])) * 100.0
    ax.plot(t, soc, color=COLORS["battery"], linewidth=1.4, label="state of charge")
    try:
        bat = data.vehicle.battery
    except QsimError:
        bat = None
    if bat is not None:
        lo, hi = 100.0 * bat.soc_min, 100.0 * bat.soc_max
        span = max(soc.max() - soc.min(), 2.0)
        for lim, name in ((lo, "soc_min"), (hi, "soc_max")):
            if soc.min() - span <= lim <= soc.max() + span:
                ax.axhline(lim, color="#888888", linestyle="--", linewidth=0.9)
                ax.annotate(f"{name} {lim:.0f} %", (0.995, lim), xycoords=("axes fraction", "data"),
                            ha="right", va="bottom", fontsize=8, color="#555555")
    _shade_misses(ax, data)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("state of charge [%]")
    ax.set_xlim(0.0, float(cols["time_s"][-1]))
    lo, hi = ax.get_ylim()
    pad = max(0.5, 0.15 * (hi - lo))
    ax.set_ylim(lo - pad, hi + pad)
    ax.legend(loc="lower left", fontsize=8.5, framealpha=0.9)
    d = 100.0 * (s["soc_end"] - s["soc_start"])
    figure_title(fig, data, f"state of charge ({100 * s['soc_start']:.1f} % → {100 * s['soc_end']:.1f} %, {d:+.2f} points)")
    return fig
