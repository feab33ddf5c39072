"""Reading a headed CSV input file (cycles, routes) with error messages that name the line and column.

Blank lines and lines starting with ``#`` are skipped; messages give the line number in the file.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from qsim.core.errors import QsimError, read_text_file


@dataclass(frozen=True)
class CsvTable:
    label: str  # the file, for messages
    header: list[str]
    rows: list[list[str]]  # data rows, every one as long as the header
    line_no: list[int]  # the file line of each data row (1-based)
    raw: bytes  # the file's bytes (for hashing)
    error: type[QsimError]

    @property
    def columns(self) -> dict[str, int]:
        return {h: i for i, h in enumerate(self.header)}

    def fail(self, row: int, column: str | None, what: str, fix: str) -> QsimError:
        """The error for data row ``row`` (0-based) and ``column``."""
        where = f"line {self.line_no[row]}" + (f", column {column}" if column else "")
        return self.error(f"{where}: {what}", file=self.label, fix=fix)

    def numbers(self, name: str) -> NDArray[np.float64]:
        """Column ``name`` as finite floats."""
        j = self.columns[name]
        out = np.empty(len(self.rows))
        for k, r in enumerate(self.rows):
            cell = r[j].strip()
            try:
                out[k] = float(cell)
            except ValueError:
                raise self.fail(k, name, f"{cell!r} is not a number", "give plain decimal numbers") from None
            if not math.isfinite(out[k]):
                raise self.fail(k, name, f"value is {cell}", "give finite numbers (no NaN or inf)")
        return out

    def text(self, name: str) -> tuple[str, ...]:
        j = self.columns[name]
        return tuple(r[j].strip() for r in self.rows)


def read_csv_table(path, error: type[QsimError], example: str) -> CsvTable:
    """Read ``path`` as a CSV with a header row; ``example`` is a good header (for the messages).

    Checks: readable UTF-8 text, not empty, no duplicate column, one value per column on every row.
    """
    label = str(path)
    text, raw = read_text_file(path, error, "CSV", f"a CSV with a header row such as {example}")
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise error("empty file", file=label, fix=f"give a header row {example} and at least two rows")
    rows = list(csv.reader(ln for _, ln in lines))
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise error(f"duplicate column {dup[0]!r}", file=label, fix="give each column once")
    table = CsvTable(label=label, header=header, rows=rows[1:], line_no=[n for n, _ in lines[1:]], raw=raw,
                     error=error)
    for k, r in enumerate(table.rows):
        if len(r) != len(header):
            raise table.fail(k, None, f"{len(r)} values for {len(header)} columns",
                             "give one value per column on every row")
    return table
