"""Terminal rendering with rich (only the CLI imports this module)."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table

from qsim.core.audit import GROUPS, LABELS
from qsim.core.units import J_PER_KWH
from qsim.reports.figures import key_figures
from qsim.reports.figures import kwh as _kwh


def _per_km(j: float, km: float) -> str:
    wh = j / 3600.0 / km
    return f"{0.0 if abs(wh) < 0.05 else wh:.1f}"


def _pct(j: float, source: float) -> str:
    p = 100.0 * j / source
    return f"{0.0 if abs(p) < 0.05 else p:.1f}"


def summary_table(s: dict[str, Any], breakdown: bool = True) -> list[Table]:
    km = s["distance_m"] / 1000.0
    head = Table(title=f"qsim run — {s['vehicle']} on {s['cycle']}", show_header=False, title_justify="left")
    head.add_column("quantity", style="bold")
    head.add_column("value", justify="right")
    for label, value in key_figures(s):
        if label == "trace miss" and s["trace_miss_s"] > 0:
            value = f"[yellow]{value}[/]"
        head.add_row(label, value)
    tables = [head]
    if breakdown:
        source = sum(v for k, v in s["sources_j"].items() if v > 0)
        t = Table(title="Where the energy goes", title_justify="left")
        t.add_column("group / line")
        t.add_column("kWh", justify="right")
        t.add_column("Wh/km", justify="right")
        t.add_column("% of source", justify="right")
        losses = s["losses_j"]
        for group, lines in GROUPS.items():
            present = [k for k in lines if k in losses]
            if not present:
                continue
            total = sum(losses[k] for k in present)
            t.add_row(f"[bold]{group}[/]", f"[bold]{_kwh(total)}[/]", f"[bold]{_per_km(total, km)}[/]" if km else "",
                      f"[bold]{_pct(total, source)}[/]" if source else "")
            for k in present:
                t.add_row(f"  {LABELS.get(k, k)}", _kwh(losses[k]), _per_km(losses[k], km) if km else "",
                          _pct(losses[k], source) if source else "")
        for k, v in s["sources_j"].items():
            t.add_row(f"[italic]source: {LABELS.get(k, k)}[/]", _kwh(v), _per_km(v, km) if km else "",
                      _pct(v, source) if source else "")
        t.add_row("[italic]balance residual[/]", f"{s['balance_residual_j'] / J_PER_KWH:.2e}", "", "")
        tables.append(t)
    return tables


def print_tables(tables, console: Console | None = None) -> None:
    console = console or Console()
    for t in tables:
        console.print(t)


def list_table(rows: list[dict[str, Any]], columns: list[tuple[str, str, str]], title: str) -> Table:
    """A table of dict rows; columns are (key, header, format)."""
    t = Table(title=title, title_justify="left")
    for _, header, _ in columns:
        t.add_column(header, justify="left" if header in ("name", "path", "powertrain", "description") else "right")
    for r in rows:
        t.add_row(*[fmt.format(r[key]) if r.get(key) is not None else "" for key, _, fmt in columns])
    return t
