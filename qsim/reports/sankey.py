"""The energy-flow (Sankey) diagram of a run: its nodes and links, and the diagram as inline SVG.

Conventions (see also docs/visualisation.md)
--------------------------------------------
The diagram shows *net* energy over the cycle, in the audit's own lines (:mod:`qsim.core.audit`):

* inflows: every source line with positive energy (fuel at LHV, energy released from the battery,
  unserved demand) and every loss line whose net energy is negative — kinetic energy released
  (the cycle ends slower than it began) or potential energy released (net descent) — shown as
  "released" inflows with their magnitude;
* outflows: every loss line with positive energy, via its group (road, driveline, machines, engine,
  accessories, battery, as in the terminal breakdown), and a negative source — a battery that ends
  with more energy than it began (net charge) — as the outflow "stored";
* regenerated energy circulates inside the powertrain (recovered while braking, spent again later):
  it is in no net line, so it is not a band; the losses on its way (motor, battery) are included in
  their lines, and the report states its amount next to the diagram;
* lines of exactly zero (and round-off below 1e-9 of the inflow) are left out and listed.

The balance: ``Σ outflows = Σ inflows - residual``; equivalently the loss lines minus the released
energy sum to the net source energy minus the balance residual (``Σ sources - Σ sinks``).
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from typing import Any

from qsim.core.audit import GROUPS, LABELS
from qsim.reports.figures import energy_text
from qsim.studies.compare import GROUP_COLORS

SOURCE_COLORS = {"fuel": "#444444", "battery_stored": "#2a9d8f", "unserved": "#d62728"}
RELEASED_COLOR = "#7fa7d6"
HUB_COLOR = "#5c5c5c"


@dataclass(frozen=True)
class SankeyNode:
    """A node of the energy-flow diagram; ``column`` counts from the left."""

    key: str
    label: str
    column: int
    kind: str  # "source" | "released" | "hub" | "group" | "line" | "stored"
    color: str


@dataclass(frozen=True)
class SankeyLink:
    source: str
    target: str
    value_j: float


@dataclass(frozen=True)
class Sankey:
    """Net energy flows of a run from its source(s) to every loss line (module docstring)."""

    nodes: tuple[SankeyNode, ...]
    links: tuple[SankeyLink, ...]
    residual_j: float
    omitted_j: dict[str, float]
    regen_j: float

    def node(self, key: str) -> SankeyNode:
        return next(n for n in self.nodes if n.key == key)

    def inflow_j(self, key: str) -> float:
        return sum(lk.value_j for lk in self.links if lk.target == key)

    def outflow_j(self, key: str) -> float:
        return sum(lk.value_j for lk in self.links if lk.source == key)

    def value_j(self, key: str) -> float:
        """A node's size: the larger of what flows in and out."""
        return max(self.inflow_j(key), self.outflow_j(key))

    @property
    def inflows_j(self) -> float:
        """Σ of the inflow nodes (positive sources and released energy)."""
        return sum(self.outflow_j(n.key) for n in self.nodes if n.kind in ("source", "released"))

    @property
    def outflows_j(self) -> float:
        """Σ of the terminal nodes (loss lines and net charge stored)."""
        return sum(self.inflow_j(n.key) for n in self.nodes if n.kind in ("line", "stored"))


def sankey_flows(summary: dict[str, Any], tiny: float = 1e-9) -> Sankey:
    """Build the energy-flow diagram's nodes and links from a run summary (module docstring).

    ``tiny`` is the share of the total inflow below which a line counts as zero (round-off).
    """
    losses: dict[str, float] = summary["losses_j"]
    sources: dict[str, float] = summary["sources_j"]
    scale = sum(abs(v) for v in sources.values()) + sum(abs(v) for v in losses.values())
    cut = tiny * max(scale, 1.0)
    omitted = {k: v for k, v in {**sources, **losses}.items() if abs(v) <= cut}

    inflows: list[tuple[str, str, str, str, float]] = []  # key, label, kind, colour, value
    for k, v in sources.items():
        if v > cut:
            label = {"fuel": "fuel (LHV)", "battery_stored": "battery (energy released)",
                     "unserved": "unserved demand (trace miss)"}.get(k, k)
            inflows.append((f"src:{k}", label, "source", SOURCE_COLORS.get(k, HUB_COLOR), v))
    for k, v in losses.items():
        if v < -cut:
            label = {"kinetic": "kinetic energy released", "grade": "potential energy released (descent)"}.get(
                k, f"{LABELS.get(k, k)} (released)")
            inflows.append((f"rel:{k}", label, "released", RELEASED_COLOR, -v))

    nodes: list[SankeyNode] = []
    links: list[SankeyLink] = []
    if len(inflows) == 1 and inflows[0][2] == "source":
        key, label, kind, color, _ = inflows[0]
        hub = key
        nodes.append(SankeyNode(key, label, 0, kind, color))
        first = 1
    else:
        hub = "hub"
        for key, label, kind, color, value in inflows:
            nodes.append(SankeyNode(key, label, 0, kind, color))
            links.append(SankeyLink(key, hub, value))
        nodes.append(SankeyNode(hub, "energy in", 1, "hub", HUB_COLOR))
        first = 2
    grouped: dict[str, list[tuple[str, float]]] = {}
    for g, lines in GROUPS.items():
        members = [(k, losses[k]) for k in lines if k in losses and losses[k] > cut]
        if members:
            grouped[g] = members
    leftover = [k for k in losses if losses[k] > cut and not any(k in ls for ls in GROUPS.values())]
    if leftover:
        grouped["other"] = [(k, losses[k]) for k in leftover]
    stored = [(f"stored:{k}", -v) for k, v in sources.items() if v < -cut]
    if stored:
        grouped["stored"] = []
    for g, members in grouped.items():
        color = GROUP_COLORS.get(g, "#999999")
        gkey = f"group:{g}"
        nodes.append(SankeyNode(gkey, g, first, "group", color))
        if g == "stored":
            links.append(SankeyLink(hub, gkey, sum(v for _, v in stored)))
            for key, v in stored:
                what = key.split(":", 1)[1]
                label = "battery (net charge stored)" if what == "battery_stored" else f"{what} (stored)"
                nodes.append(SankeyNode(key, label, first + 1, "stored", color))
                links.append(SankeyLink(gkey, key, v))
            continue
        links.append(SankeyLink(hub, gkey, sum(v for _, v in members)))
        for k, v in members:
            nodes.append(SankeyNode(f"line:{k}", LABELS.get(k, k), first + 1, "line", color))
            links.append(SankeyLink(gkey, f"line:{k}", v))
    return Sankey(nodes=tuple(nodes), links=tuple(links), residual_j=float(summary["balance_residual_j"]),
                  omitted_j=omitted, regen_j=float(summary.get("regen_j") or 0.0))


def sankey_svg(sk: Sankey, source_j: float, width: int = 1100) -> str:
    """The diagram as an inline ``<svg>`` element (no namespace attribute, no external reference).

    Node heights are proportional to energy; bands are filled cubic Bézier strips; every node and
    band has a ``<title>`` tooltip with its energy. Labels give kWh and % of ``source_j``. Several
    inflows are drawn as one stacked bar (the hub), so the diagram always has three columns:
    inflows, groups, lines.
    """
    esc = html.escape
    if not sk.nodes:
        return '<p class="note">No energy flowed in this run.</p>'
    has_hub = any(n.kind == "hub" for n in sk.nodes)
    inflow_kinds = ("source", "released")

    def column(n: SankeyNode) -> int:
        return 0 if n.kind in inflow_kinds else n.column - (1 if has_hub else 0)

    columns = max(column(n) for n in sk.nodes) + 1
    values = {n.key: sk.value_j(n.key) for n in sk.nodes}
    pad, bar, top, data_h = 16.0, 14.0, 24.0, 430.0
    left_label, right_label = 210.0, 390.0
    by_col = [[n for n in sk.nodes if column(n) == c and n.kind != "hub"] for c in range(columns)]
    largest = max(sum(values[n.key] for n in col) for col in by_col)
    if largest <= 0.0:
        return '<p class="note">No energy flowed in this run.</p>'
    k = data_h / largest
    most = max(len(col) for col in by_col[1:]) if columns > 1 else 1
    height = top + data_h + pad * (most - 1) + 30.0
    span = width - left_label - right_label - bar
    xs = [left_label + span * c / max(columns - 1, 1) for c in range(columns)]
    pos: dict[str, tuple[float, float, float]] = {}  # key → (x, y, h)
    for c, col in enumerate(by_col):
        y = top
        for n in col:
            h = max(values[n.key] * k, 1.0)
            pos[n.key] = (xs[c], y, h)
            y += h + (0.0 if c == 0 else pad)  # the inflows stack into one bar
    if has_hub:
        pos["hub"] = (xs[0], top, values["hub"] * k)
    out_off = {n.key: 0.0 for n in sk.nodes}
    in_off = {n.key: 0.0 for n in sk.nodes}
    kind = {n.key: n.kind for n in sk.nodes}
    node_color = {n.key: n.color for n in sk.nodes}
    label_of = {n.key: n.label for n in sk.nodes}
    parts = [(f'<svg class="sankey" viewBox="0 0 {width} {height:.0f}" role="img" '
              f'aria-label="energy flow diagram">')]
    for lk in sk.links:
        if kind[lk.target] == "hub":  # drawn as the stacked inflow bar
            continue
        x0, y0, _ = pos[lk.source]
        x1, y1, _ = pos[lk.target]
        h = lk.value_j * k
        a0 = y0 + out_off[lk.source]
        a1 = y1 + in_off[lk.target]
        out_off[lk.source] += h
        in_off[lk.target] += h
        xa, xb = x0 + bar, x1
        xm = (xa + xb) / 2.0
        color = node_color[lk.target] if kind[lk.target] == "group" else node_color[lk.source]
        d = (f"M{xa:.1f},{a0:.2f} C{xm:.1f},{a0:.2f} {xm:.1f},{a1:.2f} {xb:.1f},{a1:.2f} "
             f"L{xb:.1f},{a1 + h:.2f} C{xm:.1f},{a1 + h:.2f} {xm:.1f},{a0 + h:.2f} {xa:.1f},{a0 + h:.2f} Z")
        tip = f"{label_of[lk.source]} → {label_of[lk.target]}: {energy_text(lk.value_j)}"
        parts.append(f'<path class="band" d="{d}" fill="{color}"><title>{esc(tip)}</title></path>')

    def pct(v: float) -> str:
        return f" ({100 * v / source_j:.1f} %)" if source_j > 0 else ""

    # inflow labels on the left, pushed apart where segments are thin, with a leader line
    next_free = -1e9
    for n in by_col[0]:
        x, y, h = pos[n.key]
        v = values[n.key]
        parts.append(f'<rect class="node" x="{x:.1f}" y="{y:.2f}" width="{bar:.0f}" height="{h:.2f}" '
                     f'fill="{n.color}"><title>{esc(n.label)} — {energy_text(v)}{pct(v)} = {v:.6g} J</title></rect>')
        mid = y + h / 2.0
        ly = max(mid, next_free)
        next_free = ly + 30.0
        if abs(ly - mid) > 1.0:
            parts.append(f'<path class="leader" d="M{x - 4:.1f},{ly - 4:.1f} L{x:.1f},{mid:.1f}"></path>')
        parts.append(f'<text x="{x - 6:.1f}" y="{ly - 2:.1f}" text-anchor="end" font-weight="bold">'
                     f'{esc(n.label)}</text>')
        parts.append(f'<text x="{x - 6:.1f}" y="{ly + 12:.1f}" text-anchor="end" class="sub">'
                     f'{energy_text(v)}{pct(v)}</text>')
    for c in range(1, columns):
        for n in by_col[c]:
            x, y, h = pos[n.key]
            v = values[n.key]
            text = f"{n.label} — {energy_text(v)}{pct(v)}"
            parts.append(f'<rect class="node" x="{x:.1f}" y="{y:.2f}" width="{bar:.0f}" height="{h:.2f}" '
                         f'fill="{n.color}"><title>{esc(text)} = {v:.6g} J</title></rect>')
            weight = ' font-weight="bold"' if n.kind == "group" else ""
            parts.append(f'<text x="{x + bar + 6:.1f}" y="{y + h / 2.0 + 4:.1f}" text-anchor="start"{weight}>'
                         f"{esc(text)}</text>")
    parts.append("</svg>")
    return "".join(parts)
