"""Plots of a run (the ``qsim-vehicle[plot]`` extra): speed, power flows, SOC, map operating points, losses.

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
  curves, lines of constant power; a hybrid's optimal operating line when the result carries one;
  with a torque converter, the points with it open marked apart from those with it locked.
* ``shift_map`` — an automatic's upshift and downshift lines over vehicle speed × demand with the
  operating points by gear, filled where the converter was locked, hollow where open.
* ``motor_map`` — motor operating points over its efficiency map (both quadrants) with its
  torque envelope.
* ``generator_map`` — a series hybrid's generator operating points over its efficiency map.
* ``losses`` — loss lines as bars, coloured by group, with kWh, Wh/km and % of source energy.

Presentation units: km/h, kW, kWh, rpm, %, g/kWh (the data stay SI).

The kinds are drawn in :mod:`qsim.reports.plot_traces` (speed, power, soc), :mod:`qsim.reports.plot_maps`
(the three maps) and :mod:`qsim.reports.plot_losses`; what they share is in
:mod:`qsim.reports.plot_common`. This module is the entry point: kinds, checks, files.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

from qsim.core.errors import OptionError, did_you_mean
from qsim.io.output import check_output_path
from qsim.reports.plot_common import require_matplotlib
from qsim.reports.plot_gearbox import plot_shift_map
from qsim.reports.plot_losses import loss_bars, plot_losses  # noqa: F401 (loss_bars: part of this API)
from qsim.reports.plot_maps import plot_engine_map, plot_generator_map, plot_motor_map
from qsim.reports.plot_traces import plot_power, plot_soc, plot_speed
from qsim.studies.compare import ResultData, as_result_data

KINDS = ("speed", "power", "soc", "engine_map", "shift_map", "motor_map", "generator_map", "losses")
FORMATS = (".png", ".svg", ".pdf")


# --------------------------------------------------------------------------------------------
# Availability


def available_kinds(data: ResultData) -> list[str]:
    """The plot kinds that apply to this result (``soc`` needs a battery, the maps their machine)."""
    needs = {"soc": "soc", "engine_map": "engine_torque_nm", "shift_map": "shift_demand", "motor_map": "motor_torque_nm",
             "generator_map": "generator_torque_nm"}
    return [k for k in KINDS if k not in needs or data.has(needs[k])]


def check_kind(kind: str, data: ResultData | None = None) -> None:
    """Raise :class:`OptionError` for an unknown kind, or one this result cannot show."""
    if kind != "all" and kind not in KINDS:
        hint = did_you_mean(kind, KINDS + ("all",))
        raise OptionError(f"unknown plot kind {kind!r}",
                          fix=(hint + " " if hint else "") + f"use one of {', '.join(KINDS)} or all")
    if data is not None and kind != "all" and kind not in available_kinds(data):
        what = {"soc": "a battery", "engine_map": "an engine", "shift_map": "a shift map (gearbox.shift = 'shift_map')", "motor_map": "a motor",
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
    require_matplotlib()
    data = as_result_data(result_or_table_meta)
    check_kind(kind, data)
    kinds = available_kinds(data) if kind == "all" else [kind]
    written = []
    for k, target in zip(kinds, output_paths(path, kinds)):
        fig = _DRAW[k](data)
        atomic_write(target, lambda fh, fig=fig: _save(fig, fh, fmt[1:], dpi))
        written.append(target)
    return written


_DRAW: dict[str, Callable[[ResultData], Any]] = {
    "speed": plot_speed, "power": plot_power, "soc": plot_soc, "engine_map": plot_engine_map,
    "shift_map": plot_shift_map,
    "motor_map": plot_motor_map, "generator_map": plot_generator_map, "losses": plot_losses,
}
