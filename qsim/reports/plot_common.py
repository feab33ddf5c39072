"""What every plot kind shares: matplotlib loaded on demand, the figure layout, colours, notes.

matplotlib is imported only when a plot is drawn, and always through its object-oriented API on
an Agg canvas (:class:`matplotlib.figure.Figure` + ``FigureCanvasAgg``): no pyplot, no global
backend switch, no GUI.
"""

from __future__ import annotations

from qsim.core.errors import QsimError
from qsim.studies.compare import ResultData

PLOT_FIX = 'pip install "qsim-vehicle[plot]"'

COLORS = {"prescribed": "#1f77b4", "achieved": "#ff7f0e", "miss": "#d62728", "wheel": "#1f77b4",
          "brakes": "#d62728", "battery": "#2a9d8f", "motor": "#55a868", "fuel": "#444444",
          "engine": "#c44e52", "points": "#111111", "line": "#ff7f0e"}


def require_matplotlib():
    """matplotlib's ``Figure`` and Agg canvas classes; a :class:`QsimError` naming the extra without it."""
    try:
        import matplotlib  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise QsimError("plotting needs matplotlib, which is not installed", fix=PLOT_FIX) from None
    return Figure, FigureCanvasAgg


def new_figure(width_in: float, height_in: float, rows: int = 1, sharex: bool = False):
    Figure, FigureCanvasAgg = require_matplotlib()
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3, linewidth=0.6)
        ax.spines[["top", "right"]].set_visible(False)
        ax.tick_params(labelsize=9)
    return fig, list(axes)


def figure_title(fig, data: ResultData, what: str) -> None:
    fig.suptitle(f"{data.name} — {what}", fontsize=12, fontweight="bold", x=0.01, ha="left")


def footnote(fig, text: str | None) -> None:
    """A small grey note under the axes (placed by the constrained layout, so it never overlaps)."""
    if text:
        fig.supxlabel(text, fontsize=8, color="#666666", x=0.01, ha="left")


def vehicle_note(data: ResultData) -> str | None:
    try:
        return data.vehicle_note
    except QsimError:
        return None
