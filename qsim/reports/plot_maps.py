"""Operating points over machine maps: the engine's BSFC map, the motor's and generator's efficiency maps.

Presentation units: rpm, N·m, kW, g/kWh, % (the data stay SI). The maps are the vehicle's, reloaded
from the file the result names (``vehicle_source``) when the result is a saved one.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from qsim.core.errors import QsimError
from qsim.reports.plot_common import COLORS, figure_title, footnote, new_figure, vehicle_note
from qsim.studies.compare import ResultData

RPM_PER_RADPS = 60.0 / (2.0 * np.pi)


def _nice_levels(lo: float, hi: float, candidates: tuple[float, ...]) -> list[float]:
    return [c for c in candidates if lo < c < hi]


def _power_lines(ax, w_env: np.ndarray, t_env: np.ndarray) -> None:
    """Dotted lines of constant power inside the envelope ``t_env(w_env)``, labelled where they meet it."""
    peak_w = float((t_env * w_env).max())
    steps = np.array([5, 10, 20, 25, 50, 100]) * 1e3
    step = steps[np.argmin(np.abs(peak_w / steps - 5))]
    w = np.linspace(max(float(w_env[-1]) * 0.01, 1e-3), float(w_env[-1]), 400)
    env = np.interp(w, w_env, t_env)
    for p in np.arange(step, peak_w * 0.999, step):
        t = p / w
        keep = t <= env
        if keep.sum() < 2:
            continue
        ax.plot(w[keep] * RPM_PER_RADPS, t[keep], color="#666666", linestyle=":", linewidth=0.8)
        i = np.flatnonzero(keep)[0]
        ax.annotate(f"{p / 1e3:.0f} kW", (w[i] * RPM_PER_RADPS, t[i]), fontsize=7, color="#444444",
                    ha="left", va="bottom", xytext=(2, 2), textcoords="offset points")


def _points(ax, w_radps: np.ndarray, t_nm: np.ndarray, missed: np.ndarray, what: str) -> None:
    """Operating points, one per interval; those of trace-miss intervals in red (outside the envelope)."""
    ok = ~missed
    ax.scatter(w_radps[ok] * RPM_PER_RADPS, t_nm[ok], s=12, color=COLORS["points"], alpha=0.55, linewidths=0.3,
               edgecolors="white", zorder=4, label=f"operating points ({what}, {int(ok.sum())} intervals)")
    if missed.any():
        ax.scatter(w_radps[missed] * RPM_PER_RADPS, t_nm[missed], s=16, color=COLORS["miss"], marker="x",
                   linewidths=1.2, zorder=5, label=f"demanded in trace-miss intervals ({int(missed.sum())})")


def _operating_line(data: ResultData) -> dict[str, np.ndarray] | None:
    """The engine's optimal operating line: the result's own (``extra["operating_line"]``), else the
    least-fuel line of the vehicle's genset (series hybrid), else ``None``."""
    line = data.extra.get("operating_line")
    if line is not None:
        return line
    genset = getattr(data.vehicle, "genset", None)
    ool = getattr(genset, "line", None)
    if ool is None:
        return None
    return {"speed_radps": np.asarray(ool.engine_speed_radps, dtype=float),
            "torque_nm": np.asarray(ool.engine_torque_nm, dtype=float)}


def plot_engine_map(data: ResultData):
    """Engine operating points over the BSFC map with the max-torque and closed-throttle curves.

    BSFC [g/kWh] = ṁ_f [g/s] · 3.6e6 / (T·ω) [W], from the vehicle's (scaled) fuel map; shown where
    0 < T ≤ T_max(ω). A hybrid's optimal operating line is drawn when the result provides
    ``extra["operating_line"]`` (see :class:`qsim.studies.compare.ResultData`).
    """
    from qsim.stages.engine import drag_torque, fuel_rate

    veh = data.vehicle
    e = veh.engine
    if e is None:
        raise QsimError(f"the vehicle file {veh.source} has no engine, but the result has engine data",
                        file=data.origin, fix="check that the result matches the vehicle file")
    cols = data.columns
    fig, (ax,) = new_figure(9.5, 6.2)
    w_lo = max(float(e.fuel_map.x[0]), 0.6 * e.idle_speed_radps)
    w = np.linspace(w_lo, e.max_speed_radps, 160)
    t_max = e.max_torque(w) * e.torque_scale
    t_drag = drag_torque(e, w)
    top = float(t_max.max())
    t = np.linspace(top * 0.01, top * 1.02, 140)
    W, T = np.meshgrid(w, t, indexing="xy")
    bsfc = fuel_rate(e, W, T) * 3.6e6 / (W * T)
    valid = (T <= np.interp(W, w, t_max) * 1.0001) & np.isfinite(bsfc) & (bsfc > 0)
    z = np.ma.masked_where(~valid, bsfc)
    b_min = float(z.min())
    levels = [np.floor(b_min / 5) * 5] + _nice_levels(b_min, 1e9, (220, 230, 240, 250, 260, 270, 280, 290, 300,
                                                                  320, 350, 400, 500, 600))
    x_rpm = W * RPM_PER_RADPS
    cf = ax.contourf(x_rpm, T, z, levels=levels, cmap="viridis_r", extend="max", alpha=0.85)
    cs = ax.contour(x_rpm, T, z, levels=levels[1:], colors="white", linewidths=0.6, alpha=0.9)
    ax.clabel(cs, levels=[v for v in levels[1:] if v <= 400], fmt="%.0f", fontsize=7, inline=True)
    cbar = fig.colorbar(cf, ax=ax, pad=0.01)
    cbar.set_label("brake-specific fuel consumption [g/kWh]")
    ax.plot(w * RPM_PER_RADPS, t_max, color="black", linewidth=2.0, label="max torque")
    ax.plot(w * RPM_PER_RADPS, t_drag, color="black", linewidth=1.2, linestyle="--",
            label="closed-throttle (drag) torque")
    _power_lines(ax, w, t_max)
    on = np.asarray(cols.get("engine_on", np.ones_like(cols["time_s"], dtype=bool)), dtype=bool)
    ws = cols["engine_speed_radps"][on]
    ts = cols["engine_torque_nm"][on]
    _points(ax, ws, ts, np.asarray(cols["trace_miss"], dtype=bool)[on], "engine on")
    if "converter_locked" in cols:  # an automatic: the points with the converter open (slipping) apart
        open_ = ~np.asarray(cols["converter_locked"], dtype=bool)[on]
        ax.scatter(ws[open_] * RPM_PER_RADPS, ts[open_], s=22, facecolors="none", edgecolors=COLORS["line"],
                   linewidths=0.9, zorder=5, label=f"converter open ({int(open_.sum())} intervals; else locked)")
    line = _operating_line(data)
    if line is not None:
        ax.plot(line["speed_radps"] * RPM_PER_RADPS, line["torque_nm"], color=COLORS["line"], linewidth=3.0,
                alpha=0.8, zorder=3, label="optimal operating line")
    ax.axhline(0.0, color="#333333", linewidth=0.6)
    ax.set_xlim(w[0] * RPM_PER_RADPS, w[-1] * RPM_PER_RADPS)
    # the drag curve reaches far below the points at high speed: show the points' range
    lowest = float(ts.min()) if ts.size else 0.0
    highest = min(float(ts.max()) * 1.06, 2.0 * top) if ts.size else 0.0
    ax.set_ylim(max(float(t_drag.min()) * 1.05, min(lowest, -0.1 * top) * 1.3), max(top * 1.12, highest))
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("engine torque [N·m]")
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    name = Path(e.fuel_map.source).stem
    figure_title(fig, data, f"engine operating points on {name} (min BSFC {b_min:.0f} g/kWh)")
    footnote(fig, vehicle_note(data))
    return fig


def plot_motor_map(data: ResultData):
    """Traction-motor operating points over its efficiency map (both quadrants) with the envelope."""
    return _machine_map(data, "motor")


def plot_generator_map(data: ResultData):
    """A series hybrid's generator operating points over its efficiency map with the envelope."""
    return _machine_map(data, "generator")


def _machine_map(data: ResultData, machine: str):
    """Operating points of ``machine`` (``motor`` or ``generator``) over its efficiency map.

    Efficiency: motoring ``η = T·ω / (T·ω + P_loss)``, generating ``η = (|T·ω| - P_loss) / |T·ω|``, with
    ``P_loss`` from the vehicle's (scaled) loss model of that machine; shown inside its torque envelope.
    """
    from qsim.stages.motor import loss_power, torque_limits

    veh = data.vehicle
    m = getattr(veh, machine, None)
    if m is None:
        raise QsimError(f"the vehicle file {veh.source} has no {machine}, but the result has {machine} data",
                        file=data.origin, fix="check that the result matches the vehicle file")
    if m.loss_map is not None:  # the map's own out-of-range policy could raise at the grid edge
        m = replace(m, loss_map=m.loss_map.with_policy("clip"))
    cols = data.columns
    ws, ts = cols[f"{machine}_speed_radps"], cols[f"{machine}_torque_nm"]
    w_top = m.max_speed_radps if np.isfinite(m.max_speed_radps) else float(np.abs(ws).max()) * 1.2
    w = np.linspace(0.0, w_top, 170)
    t_max, t_min = torque_limits(m, w)
    t_hi, t_lo = float(t_max.max()), float(t_min.min())
    t = np.linspace(t_lo * 1.02, t_hi * 1.02, 180)
    W, T = np.meshgrid(w, t, indexing="xy")
    loss = loss_power(m, W, T)
    p = W * T
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(p > 0, p / (p + loss), (np.abs(p) - loss) / np.abs(p))
    inside = (T <= np.interp(W, w, t_max) * 1.0001) & (T >= np.interp(W, w, t_min) * 1.0001)
    valid = inside & (np.abs(p) > 1e-3 * max(float(np.abs(p).max()), 1.0)) & np.isfinite(eta) & (eta > 0)
    z = np.ma.masked_where(~valid, 100.0 * eta)
    eta_max = float(z.max())
    fine = (30, 40, 50, 55, 60, 65, 70, 72, 74, 76, 78, 80, 82, 84, 86, 88, 90, 91, 92, 93, 94, 95, 96, 97, 98)
    upper = _nice_levels(eta_max - 40.0, eta_max, fine)[-10:]  # ten contour steps below the best point
    levels = [max(upper[0] - 10.0, 0.0)] + upper if upper else [0.0, eta_max]
    x_rpm = W * RPM_PER_RADPS
    fig, (ax,) = new_figure(9.5, 6.2)
    cf = ax.contourf(x_rpm, T, z, levels=levels, cmap="viridis", extend="both", alpha=0.85)
    cs = ax.contour(x_rpm, T, z, levels=levels[1:], colors="white", linewidths=0.6, alpha=0.9)
    ax.clabel(cs, levels=levels[-5:], fmt="%.0f", fontsize=7, inline=True)
    cbar = fig.colorbar(cf, ax=ax, pad=0.01)
    cbar.set_label(f"{machine} + inverter efficiency [%]")
    ax.plot(w * RPM_PER_RADPS, t_max, color="black", linewidth=2.0, label="torque envelope")
    ax.plot(w * RPM_PER_RADPS, t_min, color="black", linewidth=2.0)
    _power_lines(ax, w, t_max)
    active = (ts != 0.0) & (ws != 0.0)
    _points(ax, ws[active], ts[active], np.asarray(cols["trace_miss"], dtype=bool)[active], "machine active")
    ax.axhline(0.0, color="#333333", linewidth=0.6)
    ax.set_xlim(0.0, w[-1] * RPM_PER_RADPS)
    # room for demanded points beyond the envelope (trace misses), up to twice the envelope
    hi = max(t_hi * 1.12, min(float(ts.max()) * 1.06, 2.0 * t_hi)) if ts.size else t_hi * 1.12
    lo = min(t_lo * 1.1, max(float(ts.min()) * 1.06, 2.0 * t_lo)) if ts.size else t_lo * 1.1
    ax.set_ylim(lo, hi)
    ax.set_xlabel(f"{machine} speed [rpm]")
    ax.set_ylabel(f"{machine} torque [N·m]  (+ motoring, − generating)")
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    name = (Path(m.loss_map.source).stem if m.loss_map is not None else
            {"dc": "its DC-machine model", "loss_model": "its loss model"}.get(m.model, m.model))
    figure_title(fig, data, f"{machine} operating points on {name} (max efficiency {eta_max:.1f} %)")
    footnote(fig, vehicle_note(data))
    return fig
