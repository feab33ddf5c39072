"""A single-file HTML report of a run: summary, energy-flow Sankey diagram, plots, vehicle, provenance.

The file is self-contained and works offline: no network request, no external URL. Styles and the
few lines of script are inline, the Sankey diagram is inline SVG (:mod:`qsim.reports.sankey`), the plots are inline
base64 PNG (``data:`` URIs). A Content-Security-Policy meta tag (``default-src 'none'``) makes the
browser refuse any other load, so a regression shows up as a console error rather than a silent
request.

The Sankey diagram and its conventions (net energy over the cycle, in the audit's own lines) are
in :mod:`qsim.reports.sankey`.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qsim.core.audit import GROUPS, LABELS
from qsim.core.errors import QsimError
from qsim.core.units import J_PER_KWH
from qsim.io.output import check_output_path
from qsim.reports.figures import key_figures as run_figures
from qsim.reports.figures import kwh as _kwh
from qsim.reports.sankey import sankey_flows, sankey_svg
from qsim.studies.compare import GROUP_COLORS, ResultData, as_result_data, file_sha256, source_energy_j

PLOT_CAPTIONS = {
    "speed": "Speed trace. Shaded: intervals where the vehicle cannot follow the trace.",
    "power": "Power flows over time: at the wheels (traction, regeneration, friction braking) and in the powertrain.",
    "soc": "Battery state of charge.",
    "engine_map": "Engine operating points over the BSFC map, with the full-load and closed-throttle curves "
                  "(with a torque converter: open-converter points marked apart).",
    "shift_map": "Shift map: upshift (solid) and downshift (dashed) lines over vehicle speed and accelerator "
                 "demand, with the operating points by gear (filled: converter locked; hollow: open).",
    "motor_map": "Motor operating points over the efficiency map (motoring above, generating below zero torque).",
    "generator_map": "Generator operating points over its efficiency map (the genset drives it: negative torque).",
    "losses": "Loss breakdown by line, grouped; % of the source energy.",
}


# --------------------------------------------------------------------------------------------
# Report


def _rows(rows: list[tuple[str, str]], cls: str = "kv") -> str:
    esc = html.escape
    body = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in rows)
    return f'<table class="{cls}">{body}</table>'


def key_figures(s: dict[str, Any]) -> list[tuple[str, str]]:
    """The summary's headline numbers as (label, formatted value) rows (those of ``qsim run``, with the
    vehicle, the source energy and the run's options)."""
    rows = [("vehicle", f"{s['vehicle']} ({s['powertrain']})"), ("cycle", s["cycle"]),
            ("energy supplied (sources)", f"{_kwh(source_energy_j(s))} kWh")]
    rows += run_figures(s)
    rows.append(("trace-miss mode", s.get("trace_miss_mode", "flag")))
    rows.append(("balance residual", f"{s['balance_residual_j']:.3g} J"))
    return rows


def breakdown_table(s: dict[str, Any]) -> str:
    """The grouped loss breakdown (as in ``qsim run``) as an HTML table."""
    esc = html.escape
    km = s["distance_m"] / 1000.0
    src = source_energy_j(s)
    losses = s["losses_j"]

    noise = 1e-9 * max(src, 1.0)

    def cells(v: float) -> str:
        v = 0.0 if abs(v) <= noise else v  # round-off (e.g. the kinetic line from rest to rest) shows as 0
        per_km = f"{v / 3600 / km:.1f}" if km else ""
        pct = f"{100 * v / src:.1f}" if src else ""
        return f"<td>{_kwh(v)}</td><td>{per_km}</td><td>{pct}</td>"

    body = []
    for g, lines in GROUPS.items():
        present = [k for k in lines if k in losses]
        if not present:
            continue
        total = sum(losses[k] for k in present)
        color = GROUP_COLORS.get(g, "#999")
        body.append(f'<tr class="group"><th><span class="swatch" style="background:{color}"></span>{esc(g)}</th>'
                    f"{cells(total)}</tr>")
        body += [f'<tr><th class="line">{esc(LABELS.get(k, k))}</th>{cells(losses[k])}</tr>' for k in present]
    for k, v in s["sources_j"].items():
        body.append(f'<tr class="source"><th>source: {esc(LABELS.get(k, k))}</th>{cells(v)}</tr>')
    body.append(f'<tr class="source"><th>balance residual (sources − losses)</th>'
                f'<td colspan="3">{s["balance_residual_j"]:.3g} J</td></tr>')
    head = "<tr><th>group / line</th><th>kWh</th><th>Wh/km</th><th>% of source</th></tr>"
    return f'<table class="breakdown"><thead>{head}</thead><tbody>{"".join(body)}</tbody></table>'


PRETTY_UNITS = {"m^2": "m²", "m/s^2": "m/s²", "N*m": "N·m", "A*h": "A·h", "kg*m^2": "kg·m²", "kg/m^3": "kg/m³",
                "degC": "°C", "N/(m/s)^2": "N/(m/s)²", "fraction": "", "-": "", "bool": ""}


def _fmt_value(key: str, v: Any) -> str:
    """A parameter value with its unit (from the key's SI suffix), W and J shown as kW and kWh."""
    from qsim.core.units import unit_of

    if isinstance(v, (int, float)) and not isinstance(v, bool):
        unit = unit_of(key)
        if unit == "W":
            return f"{v / 1000:,.4g} kW"
        if unit == "J":
            return f"{v / J_PER_KWH:,.4g} kWh"
        return f"{v:,.6g} {PRETTY_UNITS.get(unit, unit)}".strip()
    if isinstance(v, list):
        return ", ".join(str(x) for x in v)
    return str(v)


def _flatten(prefix: str, node: dict[str, Any], out: list[tuple[str, str]]) -> None:
    for k, v in node.items():
        if isinstance(v, dict):
            _flatten(f"{prefix}{k}.", v, out)
        else:
            out.append((f"{prefix}{k}", _fmt_value(k, v)))


def _map_files(veh) -> list[str]:
    files = []
    for stage, attrs in (("motor", ("loss_map", "max_torque")), ("generator", ("loss_map", "max_torque")),
                         ("engine", ("fuel_map", "max_torque"))):
        params = getattr(veh, stage, None)
        for a in attrs:
            src = getattr(getattr(params, a, None), "source", "") if params is not None else ""
            if src and src not in files:
                files.append(src)
    cell = getattr(getattr(veh, "battery", None), "cell", None)
    if cell is not None and getattr(cell, "source", "") and cell.source not in files:
        files.append(cell.source)
    return files


def _plots(data: ResultData, notes: list[str]) -> str:
    from qsim.reports import plots
    from qsim.reports.plot_common import require_matplotlib

    try:
        require_matplotlib()
    except QsimError as exc:
        notes.append(f"plots left out: {exc.message}")
        return f'<p class="note">Plots left out: {html.escape(exc.message)}</p>'
    out = []
    for kind in plots.available_kinds(data):
        try:
            png = plots.render(data, kind, "png", dpi=100)
        except QsimError as exc:
            notes.append(f"{kind} plot left out: {exc.message}")
            out.append(f'<figure><p class="note">{kind}: not drawn — {html.escape(exc.message)}</p></figure>')
            continue
        b64 = base64.b64encode(png).decode("ascii")
        out.append(f'<figure id="plot-{kind}"><img alt="{kind} plot" src="data:image/png;base64,{b64}">'
                   f"<figcaption>{html.escape(PLOT_CAPTIONS.get(kind, kind))}</figcaption></figure>")
    return "".join(out)


def _vehicle_section(data: ResultData, notes: list[str]) -> tuple[str, list[tuple[str, str]]]:
    try:
        veh = data.vehicle
    except QsimError as exc:
        notes.append(exc.message)
        return f'<p class="note">{html.escape(exc.message)}</p>', []
    derived = [(k, _fmt_value(k, v)) for k, v in veh.derived.items()]
    params: list[tuple[str, str]] = []
    _flatten("", veh.spec.model_dump(mode="json", exclude_none=True), params)
    note = data.vehicle_note
    if note:
        notes.append(note)
    maps = []
    for f in _map_files(veh):
        try:
            maps.append((f"map file {Path(f).name}", f"{f} (sha256 {file_sha256(f)})"))
        except OSError:
            maps.append((f"map file {Path(f).name}", f"{f} (not readable now)"))
    body = ((f'<p class="note">{html.escape(note)}</p>' if note else "")
            + "<h3>Derived figures</h3>" + _rows(derived)
            + "<h3>Parameters (vehicle file)</h3>" + _rows(params, "kv params"))
    return body, maps


CSS = """
:root { --ink:#1d232a; --muted:#5b6670; --rule:#d9dee3; --bg:#ffffff; --panel:#f6f8fa; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color: var(--ink);
       background: var(--bg); margin: 0; }
main { max-width: 1180px; margin: 0 auto; padding: 24px 28px 60px; }
header h1 { margin: 0 0 2px; font-size: 26px; }
header p { margin: 0; color: var(--muted); }
nav { margin: 14px 0 8px; font-size: 14px; }
nav a { color: #2458a6; margin-right: 14px; text-decoration: none; }
section { margin-top: 30px; }
h2 { font-size: 20px; border-bottom: 2px solid var(--rule); padding-bottom: 4px; }
h3 { font-size: 16px; margin: 18px 0 6px; }
.cols { display: flex; flex-wrap: wrap; gap: 28px; align-items: flex-start; }
table { border-collapse: collapse; font-size: 14px; }
th, td { padding: 3px 10px; border-bottom: 1px solid var(--rule); vertical-align: top; }
table.kv th { text-align: left; font-weight: 600; color: var(--muted); white-space: nowrap; }
table.params td { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 13px; }
table.breakdown td { text-align: right; font-variant-numeric: tabular-nums; }
table.breakdown thead th { text-align: right; background: var(--panel); }
table.breakdown thead th:first-child { text-align: left; }
table.breakdown th { text-align: left; font-weight: normal; }
table.breakdown tr.group th, table.breakdown tr.group td { font-weight: 700; background: var(--panel); }
table.breakdown th.line { padding-left: 28px; }
table.breakdown tr.source th { font-style: italic; color: var(--muted); }
.swatch { display: inline-block; width: 11px; height: 11px; margin-right: 7px; border-radius: 2px; }
.sankey-wrap { overflow-x: auto; background: var(--panel); border: 1px solid var(--rule); border-radius: 6px;
               padding: 10px; }
svg.sankey text { font: 12.5px system-ui, "DejaVu Sans", sans-serif; fill: var(--ink); paint-order: stroke;
                  stroke: #f6f8fa; stroke-width: 3px; stroke-linejoin: round; }
svg.sankey text.sub { fill: var(--muted); font-size: 11.5px; }
svg.sankey { width: 100%; height: auto; max-width: 1100px; display: block; }
svg.sankey path.band { opacity: 0.45; }
svg.sankey path.leader { stroke: #8a949e; stroke-width: 1; fill: none; }
svg.sankey path.band:hover { opacity: 0.75; }
figure { margin: 18px 0 26px; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--rule); border-radius: 4px; }
figcaption { color: var(--muted); font-size: 13.5px; margin-top: 4px; }
.note { color: #8a5a00; background: #fff6e0; border-left: 3px solid #e0a800; padding: 6px 10px; }
ul.conventions { color: var(--muted); font-size: 13.5px; margin-top: 8px; }
footer { margin-top: 40px; color: var(--muted); font-size: 13px; }
"""

# inline, hand-written: records script errors and marks the page as rendered (tests read both)
HEAD_SCRIPT = ("window.addEventListener('error', function (e) { document.documentElement.setAttribute("
               "'data-qsim-error', String(e.message || 'error')); });")
TAIL_SCRIPT = ("document.documentElement.setAttribute('data-qsim-ready', "
               "String(document.querySelectorAll('svg.sankey, figure img').length));")
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"


@dataclass(frozen=True)
class Report:
    """A built report: the HTML text and the notes on parts left out (also shown in the page)."""

    html: str
    notes: tuple[str, ...]


def build_report(source: Any, result_file: str | None = None) -> Report:
    """The report of a run as one self-contained HTML document.

    ``source`` is anything :func:`qsim.studies.compare.as_result_data` accepts (a ``Result``, a
    :class:`ResultData`, a ``(table, meta)`` pair or a Parquet path). Parts that cannot be made (no
    matplotlib; the vehicle file of a saved result is gone) are left out with a visible note.
    """
    from qsim._version import __version__

    data = as_result_data(source)
    s = data.summary
    esc = html.escape
    notes: list[str] = []
    src_j = source_energy_j(s)
    sk = sankey_flows(s)
    plots_html = _plots(data, notes)
    vehicle_html, map_rows = _vehicle_section(data, notes)
    conventions = [
        ("Widths are energy over the cycle; percentages are of the energy supplied by the sources "
         f"({_kwh(src_j)} kWh)."),
        ("Net flows: the outflows (loss lines, net charge stored) sum to the inflows minus the balance "
         f"residual ({s['balance_residual_j']:.3g} J)."),
        ("A loss line with a negative total (kinetic or potential energy released over the cycle) is "
         "drawn as an inflow marked “released”; a battery that ends with more energy than it began is "
         "drawn as the outflow “stored”."),
    ]
    if sk.regen_j > 0:
        conventions.append(f"Regenerated energy ({_kwh(sk.regen_j)} kWh at the machine shaft) circulates "
                           "inside the powertrain — recovered while braking and spent again — so it is no "
                           "band of its own; it reduces the battery's net release, and the losses on its way "
                           "are inside the motor and battery lines.")
    shown = [k.split(":", 1)[-1] for k in sk.omitted_j]
    if shown:
        conventions.append("Not drawn (zero over this run): "
                           + ", ".join(LABELS.get(k, k) for k in shown) + ".")
    provenance = [
        ("qsim version (run)", s.get("qsim_version", "")), ("qsim version (report)", __version__),
        ("vehicle", s["vehicle"]), ("vehicle file", s.get("vehicle_source", "")),
        ("vehicle sha256", s.get("vehicle_sha256", "")), ("cycle", s["cycle"]),
        ("cycle sha256", s.get("cycle_sha256", "")),
    ]
    if data.strategy:
        provenance.append(("strategy", data.strategy))
    provenance += map_rows
    if result_file or data.origin != "run":
        f = result_file or data.origin
        try:
            provenance.append(("result file", f"{f} (sha256 {file_sha256(f)})"))
        except OSError:
            provenance.append(("result file", f))
    generated = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    provenance.append(("report generated", f"{generated} (Python {platform.python_version()})"))
    notes_html = "".join(f'<p class="note">{esc(n)}</p>' for n in dict.fromkeys(notes))
    title = f"{s['vehicle']} on {s['cycle']}"
    page = f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{CSP}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="qsim {esc(__version__)}">
<title>qsim report — {esc(title)}</title>
<script>{HEAD_SCRIPT}</script>
<style>{CSS}</style>
</head>
<body>
<main>
<header><h1>{esc(title)}</h1>
<p>qsim energy report · {esc(s['powertrain'])} · {s['distance_m'] / 1000:.2f} km in {s['duration_s']:.0f} s ·
energy supplied {_kwh(src_j)} kWh</p></header>
<nav><a href="#summary">Summary</a><a href="#flow">Energy flow</a><a href="#plots">Plots</a>
<a href="#vehicle">Vehicle</a><a href="#inputs">Inputs</a></nav>
{notes_html}
<section id="summary"><h2>Summary</h2>
<div class="cols"><div>{_rows(key_figures(s))}</div><div>{breakdown_table(s)}</div></div></section>
<section id="flow"><h2>Energy flow</h2>
<div class="sankey-wrap">{sankey_svg(sk, src_j)}</div>
<ul class="conventions">{"".join(f"<li>{esc(c)}</li>" for c in conventions)}</ul></section>
<section id="plots"><h2>Plots</h2>{plots_html}</section>
<section id="vehicle"><h2>Vehicle</h2>{vehicle_html}</section>
<section id="inputs"><h2>Inputs and provenance</h2>{_rows(provenance)}</section>
<footer>Written by qsim {esc(__version__)}. Self-contained: this file loads nothing else.</footer>
</main>
<script>{TAIL_SCRIPT}</script>
</body>
</html>
"""
    return Report(html=page, notes=tuple(dict.fromkeys(notes)))


def check_output(path: str | Path) -> Path:
    """Raise a :class:`QsimError` unless ``path`` is an ``.html`` file in an existing folder."""
    return check_output_path(path, (".html", ".htm"), "report")


def write_report(source: Any, path: str | Path) -> Report:
    """Build the report and write it atomically to ``path`` (``.html``)."""
    from qsim.io.output import atomic_write

    path = check_output(path)
    rep = build_report(source)
    atomic_write(path, lambda fh: fh.write(rep.html.encode("utf-8")))
    return rep
