"""Plots of a run (the ``qsim[plot]`` extra): speed, power flows, SOC, map operating points, losses.

matplotlib is imported only when a plot is drawn, and always through its object-oriented API on
an Agg canvas (:class:`matplotlib.figure.Figure` + ``FigureCanvasAgg``): no pyplot, no global
backend switch, no GUI. Every plot works from a saved Parquet result as well as from an in-memory
run; the map plots reload the vehicle named in the result (``vehicle_source``) for its maps.

Kinds (:data:`KINDS`):

* ``speed`` — prescribed speed; in follow mode also the achieved speed; trace-miss intervals shaded.
* ``power`` — at the wheels (wheel power, friction braking) and in the powertrain (battery terminal
  and motor electric power; fuel power and engine shaft power).
* ``soc`` — battery state of charge with the usable window.
* ``engine_map`` — engine operating points over the BSFC map, max-torque and closed-throttle
  curves, lines of constant power; a hybrid's optimal operating line when the result carries one.
* ``motor_map`` — motor operating points over its efficiency map (both quadrants) with its
  torque envelope.
* ``losses`` — loss lines as bars, coloured by group, with kWh, Wh/km and % of source energy.

Presentation units: km/h, kW, kWh, rpm, %, g/kWh (the data stay SI).
"""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from qsim.core.audit import GROUPS, LABELS
from qsim.studies.compare import GROUP_COLORS, ResultData, as_result_data, source_energy_j
from qsim.core.errors import OptionError, QsimError, did_you_mean
from qsim.io.output import check_output_path

KINDS = ("speed", "power", "soc", "engine_map", "motor_map", "generator_map", "losses")
FORMATS = (".png", ".svg", ".pdf")
PLOT_FIX = 'pip install "qsim[plot]"'

RPM_PER_RADPS = 60.0 / (2.0 * np.pi)

COLORS = {"prescribed": "#1f77b4", "achieved": "#ff7f0e", "miss": "#d62728", "wheel": "#1f77b4",
          "brakes": "#d62728", "battery": "#2a9d8f", "motor": "#55a868", "fuel": "#444444",
          "engine": "#c44e52", "points": "#111111", "line": "#ff7f0e"}


# --------------------------------------------------------------------------------------------
# Availability


def _matplotlib():
    try:
        import matplotlib  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise QsimError("plotting needs matplotlib, which is not installed", fix=PLOT_FIX) from None
    return Figure, FigureCanvasAgg


def available_kinds(data: ResultData) -> list[str]:
    """The plot kinds that apply to this result (``soc`` needs a battery, the maps their machine)."""
    needs = {"soc": "soc", "engine_map": "engine_torque_nm", "motor_map": "motor_torque_nm",
             "generator_map": "generator_torque_nm"}
    return [k for k in KINDS if k not in needs or data.has(needs[k])]


def check_kind(kind: str, data: ResultData | None = None) -> None:
    """Raise :class:`OptionError` for an unknown kind, or one this result cannot show."""
    if kind != "all" and kind not in KINDS:
        hint = did_you_mean(kind, KINDS + ("all",))
        raise OptionError(f"unknown plot kind {kind!r}",
                          fix=(hint + " " if hint else "") + f"use one of {', '.join(KINDS)} or all")
    if data is not None and kind != "all" and kind not in available_kinds(data):
        what = {"soc": "a battery", "engine_map": "an engine", "motor_map": "a motor",
                "generator_map": "a generator (series hybrid)"}[kind]
        raise OptionError(f"plot kind {kind!r} needs {what}; {data.summary['vehicle']} has none",
                          fix=f"kinds for this result: {', '.join(available_kinds(data))}")


# --------------------------------------------------------------------------------------------
# Public API


def figure(source: Any, kind: str):
    """Draw one plot kind and return the :class:`matplotlib.figure.Figure` (on an Agg canvas)."""
    data = as_result_data(source)
    check_kind(kind, data)
    if kind == "all":
        raise OptionError("figure() draws one kind", fix=f"use one of {', '.join(KINDS)}")
    return _DRAW[kind](data)


def render(source: Any, kind: str, fmt: str = "png", dpi: int = 110) -> bytes:
    """One plot as image bytes (``png``, ``svg`` or ``pdf``), without tool metadata."""
    fig = figure(source, kind)
    buf = io.BytesIO()
    _save(fig, buf, fmt, dpi)
    return buf.getvalue()


def _save(fig, fh, fmt: str, dpi: int) -> None:
    meta = {"png": {"Software": None}, "svg": {"Creator": None, "Date": None},
            "pdf": {"Creator": None, "Producer": None, "CreationDate": None}}[fmt]
    fig.savefig(fh, format=fmt, dpi=dpi, metadata=meta)


def check_output(path: str | Path) -> Path:
    """Raise a :class:`QsimError` unless ``path`` is a .png/.svg/.pdf name in an existing folder."""
    return check_output_path(path, FORMATS, "image")


def output_paths(path: str | Path, kinds: list[str]) -> list[Path]:
    """Where ``kinds`` go: ``path`` itself for one kind, ``<stem>_<kind><suffix>`` for several."""
    path = Path(path)
    if len(kinds) == 1:
        return [path]
    return [path.with_name(f"{path.stem}_{k}{path.suffix}") for k in kinds]


def plot_result(result_or_table_meta: Any, kind: str, path: str | Path, dpi: int = 110) -> list[Path]:
    """Draw ``kind`` of a result into ``path`` (``.png``, ``.svg`` or ``.pdf``); return the files written.

    ``result_or_table_meta`` is a :class:`qsim.core.result.Result`, a ``(table, meta)`` pair from
    :func:`qsim.io.output.read_result_parquet`, a :class:`qsim.studies.compare.ResultData` or the path of a saved
    ``.parquet``. ``kind="all"`` draws every kind that applies to the result into
    ``<stem>_<kind><suffix>`` next to ``path`` (e.g. ``run_speed.png``, ``run_losses.png``).
    Each file is written atomically.
    """
    from qsim.io.output import atomic_write

    check_kind(kind)
    path = check_output(path)
    fmt = path.suffix.lower()
    _matplotlib()
    data = as_result_data(result_or_table_meta)
    check_kind(kind, data)
    kinds = available_kinds(data) if kind == "all" else [kind]
    written = []
    for k, target in zip(kinds, output_paths(path, kinds)):
        fig = _DRAW[k](data)
        atomic_write(target, lambda fh, fig=fig: _save(fig, fh, fmt[1:], dpi))
        written.append(target)
    return written


# --------------------------------------------------------------------------------------------
# Drawing helpers


def _new_figure(width_in: float, height_in: float, rows: int = 1, sharex: bool = False):
    Figure, FigureCanvasAgg = _matplotlib()
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3, linewidth=0.6)
        ax.spines[["top", "right"]].set_visible(False)
        ax.tick_params(labelsize=9)
    return fig, list(axes)


def _title(fig, data: ResultData, what: str) -> None:
    fig.suptitle(f"{data.name} — {what}", fontsize=12, fontweight="bold", x=0.01, ha="left")


def _footnote(fig, text: str | None) -> None:
    """A small grey note under the axes (placed by the constrained layout, so it never overlaps)."""
    if text:
        fig.supxlabel(text, fontsize=8, color="#666666", x=0.01, ha="left")


def _vehicle_note(data: ResultData) -> str | None:
    try:
        return data.vehicle_note
    except QsimError:
        return None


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


# --------------------------------------------------------------------------------------------
# Kinds


def plot_speed(data: ResultData):
    """Speed trace: prescribed (cycle samples), achieved (follow mode) and shaded trace misses."""
    fig, (ax,) = _new_figure(11, 4.2)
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
        _footnote(fig, "flag mode: the prescribed trace was evaluated and its misses flagged; "
                  "run with --trace-miss follow to see the achievable speed")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [km/h]")
    ax.set_xlim(0.0, float(cols["time_s"][-1]))
    ax.set_ylim(bottom=0.0)
    _headroom(ax, 0.22)
    ax.legend(loc="upper right", fontsize=8.5, framealpha=0.9, ncols=2)
    km = s["distance_m"] / 1000.0
    _title(fig, data, f"speed ({km:.2f} km in {s['duration_s']:.0f} s)")
    return fig


def plot_power(data: ResultData):
    """Power flows over time: at the wheels (traction, braking) and in the powertrain."""
    fig, (top, bottom) = _new_figure(11, 6.6, rows=2, sharex=True)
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
    _title(fig, data, "power flows")
    return fig


def _headroom(ax, share: float = 0.3) -> None:
    """Leave room above the data for the legend."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + share * (hi - lo))


def plot_soc(data: ResultData):
    """Battery state of charge over time, with the pack's usable window when the vehicle is at hand."""
    fig, (ax,) = _new_figure(11, 3.8)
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
    _title(fig, data, f"state of charge ({100 * s['soc_start']:.1f} % → {100 * s['soc_end']:.1f} %, {d:+.2f} points)")
    return fig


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
    fig, (ax,) = _new_figure(9.5, 6.2)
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
    _title(fig, data, f"engine operating points on {name} (min BSFC {b_min:.0f} g/kWh)")
    _footnote(fig, _vehicle_note(data))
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
    fig, (ax,) = _new_figure(9.5, 6.2)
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
    _title(fig, data, f"{machine} operating points on {name} (max efficiency {eta_max:.1f} %)")
    _footnote(fig, _vehicle_note(data))
    return fig


def loss_bars(summary: dict[str, Any]) -> list[tuple[str, str, float]]:
    """(group, line, energy J) of every non-zero loss line, in cascade order."""
    losses = summary["losses_j"]
    src = source_energy_j(summary)
    tiny = 1e-9 * max(src, 1.0)
    return [(g, k, losses[k]) for g, lines in GROUPS.items() for k in lines
            if k in losses and abs(losses[k]) > tiny]


def plot_losses(data: ResultData):
    """Loss breakdown: a header per group, one bar per loss line, labelled kWh · Wh/km · % of source."""
    s = data.summary
    bars = loss_bars(s)
    src = source_energy_j(s)
    km = s["distance_m"] / 1000.0

    def figures(e: float) -> str:
        per_km = f" · {e / 3600 / km:.1f} Wh/km" if km > 0 else ""
        pct = f" · {100 * e / src:.1f} %" if src > 0 else ""
        return f"{e / 3.6e6:.3f} kWh{per_km}{pct}"

    rows: list[tuple[str, str | None, float]] = []  # (group, line or None for the header, energy)
    for g in GROUPS:
        members = [(k, e) for gg, k, e in bars if gg == g]
        if members:
            rows.append((g, None, sum(e for _, e in members)))
            rows.extend((g, k, e) for k, e in members)
    fig, (ax,) = _new_figure(10.5, 1.5 + 0.32 * max(len(rows), 1))
    y = -np.arange(len(rows), dtype=float)
    kwh = np.array([e for _, k, e in rows if k is not None]) / 3.6e6
    span = float(np.abs(kwh).max()) if kwh.size else 1.0
    labels = []
    for yi, (g, k, e) in zip(y, rows):
        color = GROUP_COLORS.get(g, "#999999")
        if k is None:
            labels.append(g)
            ax.annotate(figures(e), (0.0, yi), xytext=(4, 0), textcoords="offset points", va="center",
                        ha="left", fontsize=8.5, fontweight="bold", color=color)
            continue
        labels.append(LABELS.get(k, k))
        ax.barh(yi, e / 3.6e6, color=color, height=0.72)
        ax.annotate(figures(e), (max(e / 3.6e6, 0.0), yi), xytext=(4, 0), textcoords="offset points",
                    va="center", ha="left", fontsize=8)
    ax.set_yticks(y, labels, fontsize=9)
    for tick, (g, k, _) in zip(ax.get_yticklabels(), rows):
        if k is None:
            tick.set_fontweight("bold")
            tick.set_color(GROUP_COLORS.get(g, "#333333"))
    ax.set_ylim(y[-1] - 0.7 if len(y) else -1, 0.7)
    ax.set_xlim(min(0.0, float(kwh.min()) * 1.15 if kwh.size else 0.0), span * 1.4)
    ax.axvline(0.0, color="#333333", linewidth=0.6)
    ax.set_xlabel("energy over the cycle [kWh]")
    ax.grid(False, axis="y")
    zero = [LABELS.get(k, k) for g, lines in GROUPS.items() for k in lines
            if k in s["losses_j"] and (g, k, s["losses_j"][k]) not in bars]
    note = f"not shown (zero): {', '.join(zero)}.   " if zero else ""
    note += f"Balance residual (sources − losses): {s['balance_residual_j']:.2g} J."
    _footnote(fig, note)
    _title(fig, data, f"where the energy goes (source energy {src / 3.6e6:.3f} kWh)")
    return fig


_DRAW: dict[str, Callable[[ResultData], Any]] = {
    "speed": plot_speed, "power": plot_power, "soc": plot_soc, "engine_map": plot_engine_map,
    "motor_map": plot_motor_map, "generator_map": plot_generator_map, "losses": plot_losses,
}
