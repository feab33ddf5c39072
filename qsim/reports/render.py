"""Terminal rendering with rich (only the CLI imports this module)."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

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
    console = console or FittingConsole()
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


# --- Fitting tables to the terminal (80 columns in CI logs and pipes) --------------------------------------

def natural_width(table: Table, console: Console) -> int:
    """The width ``table`` takes with no cell wrapped (its widest rendering)."""
    from rich.measure import Measurement

    return Measurement.get(console, console.options.update(width=1_000_000, max_width=1_000_000), table).maximum


def _cell_text(cell: Any) -> Text:
    if isinstance(cell, Text):
        return cell
    return Text.from_markup(cell) if isinstance(cell, str) else Text(str(cell))


def key_value(table: Table) -> Any:
    """``table`` as ``key: value`` lines, one block per row: what a table too wide for the terminal
    becomes, so that no cell is cut or broken in the middle of a number.

    A table without a header (key, value columns) gives ``key: value`` lines; one with a header gives
    each row's first cell as a heading and one ``header: value`` line per further cell (empty cells
    left out)."""
    from rich.console import Group

    headers = [_cell_text(c.header).plain.strip() for c in table.columns]
    cells = [list(c.cells) for c in table.columns]
    parts: list[Any] = []
    if table.title:
        parts.append(_cell_text(table.title))
    for r in range(table.row_count):
        row = [_cell_text(col[r]) for col in cells]
        if not table.show_header:
            line = Text("  ") + row[0] + Text(": ") + Text(" ").join(row[1:])
            parts.append(line)
            continue
        parts.append(Text("  ") + row[0])
        for h, v in zip(headers[1:], row[1:], strict=True):
            if v.plain.strip():
                parts.append(Text(f"      {h}: ") + v)
    return Group(*parts)


def fit(table: Table, console: Console) -> Any:
    """``table`` as it is where it fits ``console``'s width, else its :func:`key_value` layout."""
    return table if natural_width(table, console) <= console.width else key_value(table)


class FittingConsole(Console):
    """A rich console whose tables fit its width: a table that would wrap or cut a cell is printed
    as ``key: value`` lines instead (:func:`fit`). Without a terminal the width is ``COLUMNS``, or 80."""

    def print(self, *objects: Any, **kwargs: Any) -> None:  # type: ignore[override]
        super().print(*[fit(o, self) if isinstance(o, Table) else o for o in objects], **kwargs)


def console(**kwargs: Any) -> Console:
    """The console every command prints its tables on (see :class:`FittingConsole`)."""
    return FittingConsole(**kwargs)
