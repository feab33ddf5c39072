"""An automatic gearbox's shift map with the run's operating points (the ``shift_map`` plot kind).

Upshift lines solid, downshift lines dashed, one colour per gear pair, over vehicle speed (km/h) ×
accelerator demand (%, :mod:`qsim.stages.shift_map`); the operating points are coloured by the gear
they ran in, filled where the torque converter was locked and hollow where it was open.
"""

from __future__ import annotations

import numpy as np

from qsim.core.errors import QsimError
from qsim.reports.plot_common import figure_title, footnote, new_figure, vehicle_note
from qsim.studies.compare import ResultData


def plot_shift_map(data: ResultData):
    veh = data.vehicle
    p = veh.shift_map
    if p is None:
        raise QsimError(f"the vehicle file {veh.source} has no shift map, but the result has shift-map data",
                        file=data.origin, fix="check that the result matches the vehicle file")
    cols = data.columns
    fig, (ax,) = new_figure(9.5, 6.2)
    n = veh.gear_ratios.size
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    d = np.asarray(p.demand, dtype=float) * 100.0
    scale = float(np.ravel(p.speed_scale)[0])
    for g in range(n - 1):
        color = cmap(g / max(n - 1, 1))
        ax.plot(p.upshift_speeds_mps[g] * scale * 3.6, d, color=color, linewidth=1.8,
                label=f"{g + 1}→{g + 2} up" if g < 9 else None)
        ax.plot(p.downshift_speeds_mps[g] * scale * 3.6, d, color=color, linewidth=1.2, linestyle="--")
    v = np.asarray(cols["speed_mps"], dtype=float) * 3.6
    dem = np.asarray(cols["shift_demand"], dtype=float) * 100.0
    gear = np.asarray(cols["gear"], dtype=int)
    locked = np.asarray(cols.get("converter_locked", np.ones(v.shape, dtype=bool)), dtype=bool)
    moving = v > 0
    for g in range(1, n + 1):
        color = cmap((g - 1) / max(n - 1, 1))
        on = moving & (gear == g)
        ax.scatter(v[on & locked], dem[on & locked], s=12, color=color, alpha=0.7, zorder=4, linewidths=0)
        ax.scatter(v[on & ~locked], dem[on & ~locked], s=14, facecolors="none", edgecolors=[color], alpha=0.8,
                   zorder=4, linewidths=0.8)
    ax.scatter([], [], s=12, color="#555555", label="operating points, converter locked")
    ax.scatter([], [], s=14, facecolors="none", edgecolors="#555555", label="operating points, converter open")
    ax.plot([], [], color="#555555", linestyle="--", label="downshift lines")
    ax.set_xlabel("vehicle speed [km/h]")
    ax.set_ylabel("accelerator demand [% of full-load power in the gear]")
    ax.set_ylim(-2.0, 102.0)
    ax.set_xlim(0.0, max(float(v.max()) if v.size else 0.0, float(np.max(p.upshift_speeds_mps)) * scale * 3.6 * 0.6)
                * 1.05)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.9, ncol=2)
    figure_title(fig, data, f"shift map ({n} gears, {p.min_time_in_gear_s:g} s minimum in gear)")
    footnote(fig, vehicle_note(data))
    return fig

