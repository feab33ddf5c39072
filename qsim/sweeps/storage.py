"""Where a sweep's dataset lives: a local folder or an fsspec URL.

:class:`Location` is what the client and every worker open from the same text: a local path (no
extra package), or a URL that ``fsspec`` understands — ``file://…``, ``s3://bucket/prefix``
(``s3fs``), ``gs://…`` (``gcsfs``), ``abfs://…`` (``adlfs``). A location is small and picklable
(the URL and the storage options, no open connection), so it travels with a sweep's plan and each
worker writes its own parts.

Writes are atomic: a local file (a path or ``file://``) is written to a hidden temporary name
beside it and renamed; an object store's PUT makes the object appear whole or not at all. Readers
(``pyarrow.dataset`` and this module's listing) skip names that start with ``.`` or ``_``.
"""

from __future__ import annotations

import os
import posixpath
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from qsim.core.errors import QsimError

#: The package each URL scheme needs (for the error that says what to install).
PACKAGES = {"s3": "s3fs", "s3a": "s3fs", "gs": "gcsfs", "gcs": "gcsfs", "abfs": "adlfs", "abfss": "adlfs",
            "az": "adlfs"}


class StorageError(QsimError):
    """The output location cannot be opened, read or written."""


def is_url(text: str) -> bool:
    return "://" in str(text)


@dataclass(frozen=True)
class Location:
    """A folder of a filesystem: ``url`` as given (a path or a URL) and fsspec's ``options``."""

    url: str
    options: dict[str, Any] = field(default_factory=dict)

    # ---------------------------------------------------------------- the filesystem
    @property
    def local(self) -> bool:
        return not is_url(self.url)

    def _fs(self) -> tuple[Any, str]:
        """The fsspec filesystem and the root path in it (cached per process)."""
        key = (self.url, tuple(sorted((k, repr(v)) for k, v in self.options.items())))
        got = _FS_CACHE.get(key)
        if got is None:
            scheme = self.url.split("://", 1)[0].lower()
            try:
                import fsspec
            except ImportError:
                raise StorageError("an output URL needs fsspec, which is not installed", file=self.url,
                                   fix="pip install 'qsim-vehicle[dask]' (and the filesystem's package, e.g. s3fs)") from None
            try:
                fs, root = fsspec.core.url_to_fs(self.url, **self.options)
            except ImportError:
                pkg = PACKAGES.get(scheme, f"the fsspec package for {scheme}://")
                raise StorageError(f"{scheme}:// needs {pkg}, which is not installed", file=self.url,
                                   fix=f"pip install {pkg}") from None
            except (ValueError, TypeError) as exc:
                raise StorageError(f"cannot open the output URL ({exc})", file=self.url) from None
            got = _FS_CACHE[key] = (fs, root.rstrip("/"))
        return got

    def _path(self, rel: str) -> str:
        if self.local:
            return os.path.join(self.url, rel)
        return posixpath.join(self._fs()[1], rel) if rel else self._fs()[1]

    def join(self, *parts: str) -> str:
        """The text of a file below the location (a path, or a URL)."""
        rel = "/".join(parts)
        return os.path.join(self.url, rel) if self.local else self.url.rstrip("/") + "/" + rel

    # ---------------------------------------------------------------- operations
    def exists(self, rel: str = "") -> bool:
        if self.local:
            return os.path.exists(self._path(rel))
        fs, _ = self._fs()
        return self._io(lambda: fs.exists(self._path(rel)), "look at")

    def parent_exists(self) -> bool:
        if self.local:
            parent = os.path.dirname(os.path.abspath(self.url))
            return os.path.isdir(parent)
        return True  # (an object store has no folders to create first)

    def makedirs(self, rel: str = "") -> None:
        if self.local:
            os.makedirs(self._path(rel), exist_ok=True)
            return
        fs, _ = self._fs()
        self._io(lambda: fs.makedirs(self._path(rel), exist_ok=True), "create")

    def read_text(self, rel: str) -> str:
        if self.local:
            return Path(self._path(rel)).read_text(encoding="utf-8")
        fs, _ = self._fs()
        return self._io(lambda: fs.cat_file(self._path(rel)).decode("utf-8"), "read")

    def write(self, rel: str, writer: Callable[[IO[bytes]], Any]) -> None:
        """Write ``rel`` atomically with ``writer(binary file)``."""
        target = self._path(rel)
        if self.local or _is_local_fs(self._fs()[0]):
            from qsim.io.output import atomic_write

            atomic_write(target, writer)
            return
        fs, _ = self._fs()

        def put() -> None:
            with fs.open(target, "wb") as fh:
                writer(fh)

        self._io(put, "write")

    def list_files(self) -> list[str]:
        """Every file below the location, as paths relative to it (``/``-separated)."""
        if self.local:
            out = []
            root = self.url
            for folder, dirs, files in os.walk(root):
                rel = os.path.relpath(folder, root)
                for f in files:
                    out.append(f if rel == "." else f"{rel}/{f}".replace(os.sep, "/"))
            return out
        fs, root = self._fs()
        found = self._io(lambda: fs.find(root, withdirs=False), "list")
        return [p[len(root):].lstrip("/") for p in found if p.startswith(root)]

    def remove(self, rel: str) -> None:
        try:
            if self.local:
                os.unlink(self._path(rel))
            else:
                self._fs()[0].rm_file(self._path(rel))
        except (OSError, FileNotFoundError):
            pass

    def arrow(self) -> tuple[Any, str]:
        """``(filesystem, root)`` for ``pyarrow.dataset`` (``None`` and the path for a local folder)."""
        if self.local:
            return None, self.url
        return self._fs()

    def _io(self, fn: Callable[[], Any], what: str) -> Any:
        try:
            return fn()
        except QsimError:
            raise
        except Exception as exc:  # noqa: BLE001 - each filesystem package raises its own kinds: one Error line for all
            raise StorageError(f"cannot {what} the output location ({type(exc).__name__}: {exc})",
                               file=self.url, fix="check the URL, the credentials and the storage options") from None


_FS_CACHE: dict[tuple, tuple[Any, str]] = {}


def _is_local_fs(fs: Any) -> bool:
    try:
        from fsspec.implementations.local import LocalFileSystem
    except ImportError:
        return False
    return isinstance(fs, LocalFileSystem)
