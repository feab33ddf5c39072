"""Reading a headed CSV input file (cycles, routes) with error messages that name the line and column.

Blank lines and lines starting with ``#`` are skipped; messages give the line number in the file.

**Separators and decimal commas.** The separator is the first of ``,``, ``;`` and tab found in the
header line (a European logger's export is ``time_s;speed_kmh`` with ``0,5`` for one half). In a
file separated by ``;`` or tab a decimal comma is read as a decimal point; in a comma-separated file
a comma can only separate.

**Large files.** Up to :data:`FAST_BYTES` a file is read with the csv module and every cell converted
by ``float`` (importing pyarrow would cost a small cycle's cold start ~40 ms). A larger one is parsed
by ``pyarrow.csv`` (C++, multithreaded): a column comes from it when pyarrow read it as numbers,
with no missing and no infinite value; otherwise the column, and the whole file where pyarrow cannot
parse it (a row with too many values), goes through the per-cell pass, which gives the same message
as for a small file (``tests/io/test_csv_fast.py`` compares them; ``benchmarks/bench_csv.py`` times
both).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qsim.core.errors import QsimError, read_text_file

FAST_BYTES = 256 * 1024  # from this size on pyarrow parses the file (about 10 000 rows of a cycle)
_COMMENT = re.compile(rb"(?m)^[ \t]*#[^\n]*\n?")


def _delimiter(header_line: str) -> str:
    return next((d for d in (",", ";", "\t") if d in header_line), ",")


@dataclass(frozen=True)
class CsvTable:
    label: str  # the file, for messages
    header: list[str]
    raw: bytes  # the file's bytes (for hashing)
    error: type[QsimError]
    source_text: str = field(repr=False)  # the file's text
    delimiter: str = ","
    arrays: dict[str, Any] | None = field(default=None, repr=False)  # pyarrow's columns (large files)

    @cached_property
    def text_lines(self) -> list[tuple[int, str]]:
        """(1-based line number, line) of the data rows: not blank, not a comment, after the header."""
        return _lines(self.source_text)[1:]

    @property
    def columns(self) -> dict[str, int]:
        return {h: i for i, h in enumerate(self.header)}

    @property
    def n_rows(self) -> int:
        if self.arrays is not None:
            return len(next(iter(self.arrays.values())))
        return len(self.text_lines)

    @cached_property
    def rows(self) -> list[list[str]]:
        """Data rows as text cells, every one as long as the header (the per-cell pass)."""
        rows = list(csv.reader((ln for _, ln in self.text_lines), delimiter=self.delimiter))
        for k, r in enumerate(rows):
            if len(r) != len(self.header):
                raise self.fail(k, None, f"{len(r)} values for {len(self.header)} columns",
                                "give one value per column on every row")
        return rows

    @property
    def line_no(self) -> list[int]:
        return [n for n, _ in self.text_lines]

    def fail(self, row: int, column: str | None, what: str, fix: str) -> QsimError:
        """The error for data row ``row`` (0-based) and ``column``."""
        where = f"line {self.text_lines[row][0]}" + (f", column {column}" if column else "")
        return self.error(f"{where}: {what}", file=self.label, fix=fix)

    def numbers(self, name: str) -> NDArray[np.float64]:
        """Column ``name`` as finite floats."""
        fast = self._fast_numbers(name)
        if fast is not None:
            return fast
        j = self.columns[name]
        out = np.empty(self.n_rows)
        comma = self.delimiter != ","
        for k, r in enumerate(self.rows):
            cell = r[j].strip()
            try:
                out[k] = float(cell.replace(",", ".") if comma else cell)
            except ValueError:
                raise self.fail(k, name, f"{cell!r} is not a number", "give plain decimal numbers") from None
            if not math.isfinite(out[k]):
                raise self.fail(k, name, f"value is {cell}", "give finite numbers (no NaN or inf)")
        return out

    def _fast_numbers(self, name: str) -> NDArray[np.float64] | None:
        if self.arrays is None or name not in self.arrays:
            return None
        import pyarrow as pa

        col = self.arrays[name]
        if col.null_count or not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            return None
        out = np.asarray(col.to_numpy(), dtype=np.float64)
        return out if np.isfinite(out).all() else None

    def text(self, name: str) -> tuple[str, ...]:
        if self.arrays is not None and name in self.arrays:
            return tuple("" if v is None else str(v).strip() for v in self.arrays[name].to_pylist())
        j = self.columns[name]
        return tuple(r[j].strip() for r in self.rows)


def _arrow_columns(raw: bytes, header: list[str], delimiter: str) -> dict[str, Any] | None:
    """pyarrow's columns of the file, or None where it cannot parse it (the per-cell pass says why)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    body = raw.removeprefix(b"\xef\xbb\xbf")
    if b"#" in body:  # comment lines: pyarrow has no such notion
        body = _COMMENT.sub(b"", body)
    try:
        table = pacsv.read_csv(pa.py_buffer(body), parse_options=pacsv.ParseOptions(delimiter=delimiter),
                               read_options=pacsv.ReadOptions(column_names=header, skip_rows=1),
                               convert_options=pacsv.ConvertOptions(strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None
    return {h: table.column(i).combine_chunks() for i, h in enumerate(header)}


def _lines(text: str, first_only: bool = False) -> list[tuple[int, str]]:
    """The (1-based number, text) of every line that is not blank and not a ``#`` comment."""
    out = []
    for i, ln in enumerate(text.splitlines()):
        if ln.strip() and not ln.lstrip().startswith("#"):
            out.append((i + 1, ln))
            if first_only:
                break
    return out


def read_csv_table(path, error: type[QsimError], example: str) -> CsvTable:
    """Read ``path`` as a CSV with a header row; ``example`` is a good header (for the messages).

    Checks: readable UTF-8 text, not empty, no duplicate column, one value per column on every row.
    """
    label = str(path)
    text, raw = read_text_file(path, error, "CSV", f"a CSV with a header row such as {example}")
    large = len(raw) >= FAST_BYTES
    first = _lines(text[:65536] if large else text, first_only=True) or _lines(text, first_only=True)
    if not first:
        raise error("empty file", file=label, fix=f"give a header row {example} and at least two rows")
    delimiter = _delimiter(first[0][1])
    header = [h.strip() for h in next(csv.reader([first[0][1]], delimiter=delimiter))]
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise error(f"duplicate column {dup[0]!r}", file=label, fix="give each column once")
    arrays = _arrow_columns(raw, header, delimiter) if large and delimiter == "," else None
    table = CsvTable(label=label, header=header, raw=raw, error=error, source_text=text, delimiter=delimiter,
                     arrays=arrays)
    if arrays is None:
        table.rows  # noqa: B018  (the per-cell pass checks every row's length now)
    return table
