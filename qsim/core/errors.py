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


def read_text_file(path: str | os.PathLike[str], error: type[QsimError], kind: str,
                   example: str) -> tuple[str, bytes]:
    """Read a UTF-8 text input file, or raise ``error`` naming the file and the fix.

    ``kind`` names the expected file ("CSV", "TOML"), ``example`` what a good one looks like.
    Returns the text (a UTF-8 byte-order mark removed) and the raw bytes (for hashing).
    """
    label = str(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise error(f"cannot read file: {exc.strerror}", file=label, fix="check the path") from None
    if b"\x00" in raw:
        raise error(f"not a {kind} text file (binary data)", file=label, fix=f"give {example}")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise error("not a UTF-8 text file", file=label, fix=f"save the {kind} file as UTF-8") from None
    return text, raw
