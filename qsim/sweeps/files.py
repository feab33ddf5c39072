"""The map and table files of a sweep, shipped with its plan (content-addressed).

The client resolves every file the sweep's vehicles name — the base vehicle's maps and every map a
``--set`` value names — reads it once and keys it by its SHA-256. The :class:`FileBundle` travels
with the plan; a worker writes each file once into its own cache folder (``<tmp>/qsim-files/<sha>/``)
and makes :func:`qsim.io.resources.locate` give that copy wherever the client's reference resolved
(:func:`qsim.io.resources.install_overlay`). A worker therefore needs no shared filesystem, and
runs on exactly the bytes the client hashed, whatever files it has at those paths itself. (The
cycles travel as arrays in the plan, each with its SHA-256 in the manifest.)
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qsim.core.errors import QsimError
from qsim.io.map_files import FILE_KEYS
from qsim.io.resources import install_overlay, is_bundled, locate


@dataclass
class FileBundle:
    """``blobs``: SHA-256 → (file name, bytes); ``refs``: the client's resolved path (``maps:name``
    for a bundled name) → SHA-256."""

    blobs: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    refs: dict[str, str] = field(default_factory=dict)
    origin: str = field(default_factory=lambda: _PROCESS)  # the client's process, which reads the files themselves

    def add(self, ref: str, base_dir: str | None) -> None:
        try:
            path, _ = locate(ref, "maps", base_dir)
        except QsimError:
            return  # (the variant that names it records the error when it is built)
        data = Path(path).read_bytes()
        sha = hashlib.sha256(data).hexdigest()
        self.blobs.setdefault(sha, (os.path.basename(path), data))
        self.refs[path] = sha
        if is_bundled(path, "maps") and "/" not in ref:
            self.refs[f"maps:{ref}"] = sha

    @property
    def n_bytes(self) -> int:
        return sum(len(b) for _, b in self.blobs.values())

    def install(self) -> None:
        """Write the files into this process's cache (once) and point the client's paths at them (not
        in the client's own process: an in-process sweep reads the files the client hashed)."""
        key = tuple(sorted(self.refs.items()))
        if key in _INSTALLED or self.origin == _PROCESS:
            return
        root = os.path.join(tempfile.gettempdir(), f"qsim-files-{os.getuid() if hasattr(os, 'getuid') else 0}")
        local: dict[str, str] = {}
        for sha, (name, data) in self.blobs.items():
            folder = os.path.join(root, sha)
            target = os.path.join(folder, name)
            if not os.path.isfile(target):
                os.makedirs(folder, exist_ok=True)
                tmp = f"{target}.{os.getpid()}.tmp"
                with open(tmp, "wb") as fh:
                    fh.write(data)
                os.replace(tmp, target)
            local[sha] = target
        install_overlay({ref: local[sha] for ref, sha in self.refs.items()})
        _INSTALLED.add(key)


_INSTALLED: set[tuple] = set()
#: This process, among every machine's (a pid is not: the main process of every container is pid 1).
_PROCESS = uuid.uuid4().hex


def _walk(node: Any, prefix: str = "") -> Iterable[tuple[str, Any]]:
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _walk(v, f"{prefix}{k}.")
    else:
        yield prefix[:-1], node


def is_file_key(key: str) -> bool:
    return key.rsplit(".", 1)[-1] in FILE_KEYS


def collect(raw: dict[str, Any], source: str, keys: Iterable[str], values: Iterable[Iterable[Any]]) -> FileBundle:
    """The files of the vehicle ``raw`` (loaded from ``source``) and of the varied ``keys``' values."""
    base_dir = str(Path(source).parent) if source else None
    bundle = FileBundle()
    for key, v in _walk(raw):
        if is_file_key(key) and isinstance(v, str):
            bundle.add(v, base_dir)
    for key, vals in zip(keys, values):
        if is_file_key(key):
            for v in vals:
                if isinstance(v, str):
                    bundle.add(v, base_dir)
    return bundle
