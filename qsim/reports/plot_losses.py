"""The loss breakdown plot: one bar per loss line under its group, with kWh, Wh/km and % of source energy."""

from __future__ import annotations

from typing import Any

import numpy as np

from qsim.core.audit import GROUPS, LABELS
from qsim.reports.plot_common import figure_title, footnote, new_figure
from qsim.studies.compare import GROUP_COLORS, ResultData, source_energy_j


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
    fig, (ax,) = new_figure(10.5, 1.5 + 0.32 * max(len(rows), 1))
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
    footnote(fig, note)
    figure_title(fig, data, f"where the energy goes (source energy {src / 3.6e6:.3f} kWh)")
    return fig
