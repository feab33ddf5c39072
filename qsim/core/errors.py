"""Typed exceptions. The CLI turns every :class:`QsimError` into one ``Error: …`` line."""

from __future__ import annotations

import os
from collections.abc import Iterable


class QsimError(Exception):
    """An input problem the user can fix.

    Rendered as ``<file>: <what> (<fix>)``; ``file`` and ``fix`` are optional.
    """

    def __init__(self, what: str, file: str | None = None, fix: str | None = None):
        self.what = what
        self.file = file
        self.fix = fix
        super().__init__(self.message)

    @property
    def message(self) -> str:
        text = f"{self.file}: {self.what}" if self.file else self.what
        if self.fix:
            text += f" ({self.fix})"
        return text

    def with_file(self, file: str) -> QsimError:
        """Return a copy of this error that names ``file`` (if it names none yet)."""
        if self.file:
            return self
        return type(self)(self.what, file=file, fix=self.fix)


class CycleError(QsimError):
    """A drive cycle file or name is invalid."""


class VehicleError(QsimError):
    """A vehicle file or one of its values is invalid."""


class MapError(QsimError):
    """A component map is invalid."""


class OptionError(QsimError):
    """A simulation option is invalid."""


def did_you_mean(name: str, choices: Iterable[str]) -> str | None:
    """Return ``"did you mean 'x'?"`` for the closest of ``choices``, or ``None``."""
    import difflib  # (only when an error is being written: not on every start)

    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else None


#: the largest input file qsim reads (a 24-hour trace at 10 Hz with ten columns is ~60 MB)
MAX_INPUT_BYTES = 256 * 1024 * 1024
#: the longest line of a CSV or TOML input (Python's csv reader stops at 131 072 characters a field)
MAX_LINE_CHARS = 100_000


def read_text_file(path: str | os.PathLike[str], error: type[QsimError], kind: str,
                   example: str) -> tuple[str, bytes]:
    """Read a UTF-8 text input file, or raise ``error`` naming the file and the fix.

    ``kind`` names the expected file ("CSV", "TOML"), ``example`` what a good one looks like.
    Returns the text (a UTF-8 byte-order mark removed) and the raw bytes (for hashing). Limits: a
    regular file (not a FIFO or a device: reading one could block forever) of at most
    :data:`MAX_INPUT_BYTES`, and for CSV and TOML no line over :data:`MAX_LINE_CHARS` characters.
    """
    label = str(path)
    raw = read_input_bytes(path, error)
    if kind in ("CSV", "TOML"):
        longest = max((len(ln) for ln in raw.split(b"\n")), default=0)
        if longest > MAX_LINE_CHARS:
            n = next(i for i, ln in enumerate(raw.split(b"\n")) if len(ln) == longest) + 1
            raise error(f"line {n} is {longest} bytes long, more than {MAX_LINE_CHARS}", file=label,
                        fix=f"give a {kind} file with one record per line")
    if b"\x00" in raw:
        raise error(f"not a {kind} text file (binary data)", file=label, fix=f"give {example}")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise error("not a UTF-8 text file", file=label, fix=f"save the {kind} file as UTF-8") from None
    return text, raw


def read_input_bytes(path: str | os.PathLike[str], error: type[QsimError]) -> bytes:
    """The bytes of an input file: a regular file of at most :data:`MAX_INPUT_BYTES`, else ``error``."""
    import stat

    label = str(path)
    try:
        st = os.stat(path)
        if stat.S_ISDIR(st.st_mode):
            raise error("is a folder, not a file", file=label, fix="give a file")
        if not stat.S_ISREG(st.st_mode):
            raise error("not a regular file (a FIFO, socket or device)", file=label, fix="give a file")
        if st.st_size > MAX_INPUT_BYTES:
            raise error(f"file too large ({st.st_size} bytes, at most {MAX_INPUT_BYTES})", file=label,
                        fix="give a smaller file")
        with open(path, "rb") as fh:
            return fh.read(MAX_INPUT_BYTES + 1)
    except OSError as exc:
        raise error(f"cannot read file: {exc.strerror}", file=label, fix="check the path") from None
