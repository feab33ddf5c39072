"""Bundled data (cycles, maps, vehicles) and name resolution.

The three data folders live at the top of the source tree and are placed inside the wheel as
``qsim/data/<kind>``; they are read through :mod:`importlib.resources`. In a source checkout
(editable install or running from the repository) the top-level folders are used directly.

Name resolution (STYLE rule 9): an existing path is used as given; otherwise a bundled name (the
file stem); otherwise an error that lists the valid names. No extension is guessed for a path.
"""

from __future__ import annotations

import importlib.resources
import os
import stat
from functools import cache
from pathlib import Path

from qsim.core.errors import QsimError, did_you_mean

KINDS = {"cycles": ".csv", "maps": ".csv", "vehicles": ".toml"}


@cache
def data_dir(kind: str) -> Path:
    """Folder of bundled ``kind`` files (``cycles``, ``maps`` or ``vehicles``); fixed for the process."""
    if kind not in KINDS:
        raise ValueError(kind)
    packaged = importlib.resources.files("qsim") / "data" / kind
    if packaged.is_dir():
        return Path(str(packaged))
    source_tree = Path(__file__).resolve().parents[2] / kind
    return source_tree


def bundled_names(kind: str) -> list[str]:
    """Sorted names (file stems) of the bundled ``kind`` files."""
    folder = data_dir(kind)
    ext = KINDS[kind]
    return sorted(p.name[: -len(ext)] for p in folder.glob(f"*{ext}") if p.is_file())


def resolve(name_or_path: str | Path, kind: str, base_dir: Path | None = None) -> Path:
    """Resolve a user-given name or path to an existing file.

    ``base_dir`` (for example the folder of a vehicle file) is tried for relative paths first.
    """
    return Path(locate(name_or_path, kind, base_dir)[0])


def locate(name_or_path: str | Path, kind: str, base_dir: Path | str | None = None) -> tuple[str, float]:
    """:func:`resolve`'s file as a string, with its modification time (the key of the map caches).

    One ``stat`` per candidate gives both whether it is a file and its time: a vehicle locates three
    maps per build, and a sweep's plan builds hundreds of vehicles (``os`` rather than pathlib's
    objects, which had made this a fifth of a build).
    """
    text = str(name_or_path)
    p = os.path.expanduser(text)
    candidates = [p]
    if base_dir is not None and not os.path.isabs(p):
        candidates.insert(0, os.path.join(base_dir, p))
    bundled = "/" not in text and "\\" not in text
    nb = 0  # bundled candidates, last in the list
    if bundled:
        candidates.append(os.path.join(_data_dir_str(kind), text + KINDS[kind]))
        nb = 1
        if text != text.lower():  # bundled names match whatever the case (UDDS, WLTC_class3b)
            candidates.append(os.path.join(_data_dir_str(kind), text.lower() + KINDS[kind]))
            nb = 2
    if _OVERLAY:  # a sweep worker: the files the sweep's client resolved, shipped with its plan
        for c in [*(str(Path(c)) for c in candidates[:len(candidates) - nb]),
                  *([f"{kind}:{text}"] if bundled else [])]:
            here = _OVERLAY.get(c)
            if here is not None:
                return here, os.stat(here).st_mtime
    for c in candidates:
        try:
            st = os.stat(c)
        except (OSError, ValueError):  # (what os.path.isfile treats as "no file")
            continue
        if stat.S_ISREG(st.st_mode):
            return str(Path(c)), st.st_mtime  # (pathlib's spelling of it, as resolve gives)
    names = bundled_names(kind)
    singular = kind[:-1]
    hint = did_you_mean(text, names)
    shown = ", ".join(names) if len(names) <= 25 else ", ".join(names[:25]) + ", …"
    fix = (hint + " " if hint else "") + f"give a path to a file or one of the bundled {kind}: {shown}"
    raise QsimError(f"no such file or bundled {singular} '{text}'", file=text, fix=fix)


#: A client's file path (as :func:`locate` found it there; ``kind:name`` for a bundled name) → this
#: process's copy of that file (:mod:`qsim.sweeps.files`, on the workers of a sweep).
_OVERLAY: dict[str, str] = {}


def install_overlay(mapping: dict[str, str]) -> None:
    """Make :func:`locate` give ``mapping[path]`` for a reference that resolved to ``path`` elsewhere."""
    _OVERLAY.update(mapping)


def is_bundled(path: str, kind: str) -> bool:
    """Whether ``path`` (as :func:`locate` gives it) is one of the bundled ``kind`` files."""
    return os.path.dirname(path) == _data_dir_str(kind)


@cache
def _data_dir_str(kind: str) -> str:
    return str(data_dir(kind))
