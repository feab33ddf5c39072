"""Writing results: time series to Parquet or CSV, atomically, with provenance metadata.

Every write goes to a temporary file in the target folder and is then renamed over the target, so
an interrupted write never leaves a partial file. The target must be a regular file or a new path:
a FIFO, a socket, a device or a folder there is refused with an error (renaming over it would replace
a device node, or leave a regular file where a reader waits on a pipe). A symlink is written
through: the file it points to is replaced, the link stays. Parquet files carry, in their schema metadata,
qsim's version, the vehicle and cycle names and SHA-256 hashes, the run's summary (JSON) and the
unit of every column.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from qsim.core.errors import OptionError, QsimError
from qsim.core.units import unit_of

FORMATS = (".parquet", ".csv")


def check_output_path(path: str | Path, suffixes: tuple[str, ...], what: str) -> Path:
    """``path`` as a Path, or a :class:`QsimError` unless it ends in one of ``suffixes`` (lower case,
    with the dot) and its folder exists or can be made (:func:`make_folder`) — checked before any work, so a
    bad ``-o`` fails fast."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise OptionError(f"unknown {what} format {path.suffix or '(none)'}", file=str(path),
                          fix=f"use a {', '.join(suffixes[:-1]) + ' or ' if len(suffixes) > 1 else ''}"
                              f"{suffixes[-1]} file name")
    make_folder(path)
    regular_target(path)
    return path


def make_folder(path: Path) -> Path:
    """The folder of output ``path``, created with its parents if missing (``-o out/run.png`` works on a
    fresh checkout), or a :class:`QsimError` where it cannot be."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise QsimError(f"cannot create the output folder {folder}: {exc.strerror}", file=str(path),
                            fix="choose an output path in a writable folder") from None
    return folder


def regular_target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or what a symlink there points to;
    a :class:`QsimError` if something other than a regular file is there (module docstring)."""
    import stat

    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target  # a new file
    except OSError as exc:
        raise QsimError(f"cannot write here: {exc.strerror}", file=str(path), fix="choose another output path") from None
    if not stat.S_ISREG(mode):
        kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "a socket"
                if stat.S_ISSOCK(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a file")
        raise QsimError(f"the output path is {kind}, not a regular file", file=str(path),
                        fix="give a new file name or a regular file to replace")
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write, mode: str = "wb") -> None:
    """Call ``write(file_object)`` on a temporary file next to ``path``, then rename it to ``path``.

    The file gets the usual mode (0666 less the umask; ``mkstemp`` alone would leave it 0600) and is
    flushed to disk before the rename, so ``path`` is always either the old file or the whole new one.
    """
    label = str(path)
    path = Path(path)
    make_folder(path)
    path = regular_target(path)  # (refuses a FIFO, socket or device; a symlink's file is replaced)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise QsimError(f"cannot write here: {exc.strerror}", file=label,
                        fix="choose a writable output path") from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, mode, **({"newline": ""} if "b" not in mode else {})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise QsimError(f"cannot write file: {exc.strerror}", file=label,
                        fix="check the folder's permissions and free space") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def metadata(result) -> dict[str, str]:
    s = result.summary()
    cols = result.timeseries_arrays()
    meta = {
        "qsim_version": s["qsim_version"],
        "qsim_kind": "timeseries",
        "vehicle": s["vehicle"], "vehicle_sha256": s["vehicle_sha256"], "vehicle_source": s["vehicle_source"],
        "cycle": s["cycle"], "cycle_sha256": s["cycle_sha256"],
        "summary_json": json.dumps(s),
        "units_json": json.dumps({k: unit_of(k) for k in cols}),
    }
    hybrid = result.flows.hybrid
    if hybrid is not None:  # the genset's optimal operating line
        line = hybrid.operating_line
        meta["operating_line_json"] = json.dumps({k: [float(x) for x in line[k]] for k in ("speed_radps", "torque_nm")})
    return meta


def write_timeseries(result, path: str | Path) -> Path:
    """Write the result's time series to ``path`` (``.parquet`` or ``.csv``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise QsimError(f"unknown output format {path.suffix or '(none)'}", file=str(path),
                        fix="use a .parquet or .csv file name")
    cols = result.timeseries_arrays()
    if suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({k: pa.array(v) for k, v in cols.items()})
        meta = {k.encode(): v.encode() for k, v in metadata(result).items()}
        table = table.replace_schema_metadata(meta)
        atomic_write(path, lambda fh: pq.write_table(table, fh))
    else:
        meta = metadata(result)

        def write_csv(fh) -> None:  # plain: header row, then numbers (pd.read_csv reads it as it is)
            w = csv.writer(fh)
            names = list(cols)
            w.writerow(names)
            arrays = [cols[n] for n in names]
            for row in zip(*arrays):
                w.writerow([repr(float(x)) if isinstance(x, (float, np.floating)) else
                            (int(x) if isinstance(x, (bool, np.bool_)) else x) for x in row])

        atomic_write(path, write_csv, mode="w")
        sidecar = sidecar_path(path)
        doc = {k: json.loads(v) if k.endswith("_json") else v for k, v in meta.items()}
        text = json.dumps({k.removesuffix("_json"): v for k, v in doc.items()}, indent=2)
        atomic_write(sidecar, lambda fh: fh.write(text + "\n"), mode="w")
    return path


def sidecar_path(csv_path: str | Path) -> Path:
    """Where a CSV time series' provenance goes: ``run.csv`` -> ``run.csv.json`` (qsim version, vehicle and
    cycle with their SHA-256, the run's summary, every column's unit). The CSV itself stays plain."""
    p = Path(csv_path)
    return p.with_name(p.name + ".json")


def read_result_parquet(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """Read a saved qsim time series: (pyarrow table, metadata with the summary decoded)."""
    import pyarrow.parquet as pq

    label = str(path)
    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise QsimError("no such file", file=label, fix="check the path") from None
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for non-Parquet input
        raise QsimError(f"not a Parquet file ({type(exc).__name__})", file=label,
                        fix="give a .parquet written by 'qsim run --output'") from None
    raw = table.schema.metadata or {}
    meta = {k.decode(): v.decode() for k, v in raw.items()}
    if meta.get("qsim_kind") != "timeseries":
        raise QsimError("not a qsim result (no qsim metadata)", file=label,
                        fix="give a .parquet written by 'qsim run --output'")
    meta["summary"] = json.loads(meta.pop("summary_json"))
    meta["units"] = json.loads(meta.pop("units_json"))
    return table, meta
