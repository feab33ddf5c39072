"""A sweep's results on disk: a resumable Parquet dataset.

The result is a Parquet *dataset*: a folder with a ``_sweep.json`` manifest and part files
``part-<first>-<end>.parquet``, each holding every cycle's rows of a fixed block of variants and
written atomically (temporary file, then rename), so an interrupted sweep keeps every finished part.
``resume`` re-runs only the blocks whose part is missing; the manifest's fingerprint (vehicle and
cycle hashes, parameter specs, combination, seed) must match, so a dataset of another sweep is
refused. One row per variant × cycle: ``variant``, ``cycle``, the varied keys (columns named by the
dotted key), the totals of :func:`qsim.sweeps.summaries.summaries` and ``error`` (null unless the
variant failed; a failing variant does not stop the sweep).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qsim.core.cycle import Cycle
from qsim.core.units import unit_of
from qsim.io.output import atomic_write
from qsim.io.vehicle import Vehicle
from qsim.sweeps.spec import SweepError, SweepSpec
from qsim.sweeps.summaries import summary_columns

FORMAT_VERSION = 1
MANIFEST = "_sweep.json"
PART_RE = re.compile(r"^part-(\d{9})-(\d{9})\.parquet$")


def fingerprint(spec: SweepSpec, vehicle: Vehicle, cycles: Sequence[Cycle]) -> dict[str, Any]:
    """What identifies a sweep's results (the manifest's ``fingerprint`` is its SHA-256)."""
    return {
        "format_version": FORMAT_VERSION,
        "vehicle_sha256": vehicle.sha256,
        "cycles": [[c.name, c.sha256] for c in cycles],
        "params": [p.canonical() for p in spec.params],
        "mode": spec.mode,
        "samples": spec.samples,
        "seed": spec.seed if spec.mode == "sample" else None,
        "design": spec.design if spec.mode == "sample" else None,
    }


def digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()



def param_column_type(values: Sequence[Any]):
    import pyarrow as pa

    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def arrow_schema(keys: Sequence[str], values: Sequence[Sequence[Any]]):
    import pyarrow as pa

    fields = [pa.field("variant", pa.int64()), pa.field("cycle", pa.string())]
    fields += [pa.field(k, param_column_type(v)) for k, v in zip(keys, values)]
    for c in summary_columns():
        t = pa.string() if c == "trace_miss_limit" else pa.int64() if c == "trace_miss_intervals" else pa.float64()
        fields.append(pa.field(c, t))
    fields.append(pa.field("error", pa.string()))
    return pa.schema(fields)


def units(keys: Sequence[str]) -> dict[str, str]:
    cols = ["variant", "cycle", *keys, *summary_columns(), "error"]
    out = {c: unit_of(c.rsplit(".", 1)[-1]) for c in cols}
    out.update(electric_wh_per_km="Wh/km", fuel_l_per_100km="L/100km", co2_g_per_km="g/km",
               fuel_cs_corrected_l_per_100km="L/100km", cs_factor="J/J",
               soc_start="fraction", soc_end="fraction", trace_miss_intervals="-", variant="-", cycle="-")
    return out


@dataclass
class Dataset:
    """A sweep's output folder."""

    path: Path
    manifest: dict[str, Any]

    def part_path(self, lo: int, hi: int) -> Path:
        return self.path / f"part-{lo:09d}-{hi:09d}.parquet"

    def done_blocks(self) -> set[tuple[int, int]]:
        out = set()
        for f in self.path.iterdir():
            m = PART_RE.match(f.name)
            if m and f.is_file():
                out.add((int(m.group(1)), int(m.group(2))))
        return out

    def blocks(self) -> list[tuple[int, int]]:
        n, size = self.manifest["n_variants"], self.manifest["part_size"]
        return [(lo, min(n, lo + size)) for lo in range(0, n, size)]

    def missing(self) -> list[tuple[int, int]]:
        done = self.done_blocks()
        return [b for b in self.blocks() if b not in done]


def read_manifest(path: Path) -> dict[str, Any]:
    label = str(path)
    mf = path / MANIFEST
    if not path.is_dir() or not mf.is_file():
        raise SweepError("not a qsim sweep dataset (no _sweep.json)", file=label,
                         fix="give a folder written by 'qsim sweep -o'")
    try:
        data = json.loads(mf.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise SweepError(f"unreadable sweep manifest ({type(exc).__name__})", file=str(mf)) from None
    if not isinstance(data, dict) or data.get("qsim_kind") != "sweep":
        raise SweepError("not a qsim sweep manifest", file=str(mf), fix="give a folder written by 'qsim sweep -o'")
    return data


def _differs(old: dict[str, Any], new: dict[str, Any]) -> str:
    names = {"vehicle_sha256": "the vehicle file", "cycles": "the cycles", "params": "the --set parameters",
             "mode": "the combination", "samples": "the number of samples", "seed": "the seed",
             "design": "the sampling design", "format_version": "the dataset format"}
    diff = [names.get(k, k) for k in names if old.get(k) != new.get(k)]
    return ", ".join(diff) or "its definition"


def open_dataset(path: str | Path, fp: dict[str, Any], resume: bool, manifest: dict[str, Any]) -> Dataset:
    """Create the output folder, or (``resume``) reopen one written by the same sweep."""
    path = Path(path)
    label = str(path)
    if path.exists():
        if not resume:
            raise SweepError("output already exists", file=label,
                             fix="give --resume to complete it, or choose another -o")
        old = read_manifest(path)
        if old.get("fingerprint") != manifest["fingerprint"]:
            what = _differs(old.get("sweep_fingerprint", {}), fp)
            raise SweepError(f"holds the results of another sweep ({what} differ)", file=label,
                             fix="resume with the same vehicle, cycles and --set specs, or choose another -o")
        for f in path.iterdir():  # temporary files of parts a killed run was writing
            if f.name.startswith(".part-") and f.name.endswith(".tmp"):
                try:
                    f.unlink()
                except OSError:
                    pass
        return Dataset(path, old)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise SweepError("output folder's parent does not exist", file=label, fix="create it first")
    try:
        path.mkdir()
    except OSError as exc:
        raise SweepError(f"cannot create the output folder ({exc.strerror})", file=label) from None
    atomic_write(path / MANIFEST, lambda fh: fh.write(json.dumps(manifest, indent=1, default=str)), mode="w")
    return Dataset(path, manifest)



def to_table(block: dict[str, Any], schema, meta: dict[str, str]):
    import pyarrow as pa

    arrays = []
    for f in schema:
        v = block[f.name]
        if f.name == "trace_miss_intervals":
            arrays.append(pa.array(v, type=f.type, mask=np.asarray(block["error"] != None)))  # elementwise
        elif pa.types.is_floating(f.type):  # NaN (a line the powertrain lacks, a failed variant) → null
            x = np.asarray(v, dtype=float)
            arrays.append(pa.array(x, type=f.type, mask=np.isnan(x)))
        elif pa.types.is_string(f.type):
            arrays.append(pa.array([None if x is None else str(x) for x in v], type=f.type))
        else:
            arrays.append(pa.array(list(v), type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema).replace_schema_metadata(
        {k.encode(): v.encode() for k, v in meta.items()})


def write_part(ds: Dataset, lo: int, hi: int, table) -> Path:
    import pyarrow.parquet as pq

    path = ds.part_path(lo, hi)
    atomic_write(path, lambda fh: pq.write_table(table, fh))
    return path


def read_results(path: str | Path):
    """The dataset as one pyarrow table and its manifest."""
    import pyarrow.parquet as pq

    p = Path(path)
    manifest = read_manifest(p)
    parts = sorted(f for f in p.iterdir() if PART_RE.match(f.name))
    if not parts:
        raise SweepError("the sweep dataset has no results yet", file=str(p), fix="run or --resume the sweep")
    return pq.read_table(p), manifest
