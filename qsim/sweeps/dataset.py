"""A sweep's results: a resumable Parquet dataset, partitioned by cycle, at a local folder or URL.

The result is a Parquet *dataset* at a :class:`qsim.sweeps.storage.Location`: a ``_sweep.json``
manifest and, per cycle, a folder ``cycle=<name>`` (hive layout) of part files
``part-<first>-<end>.parquet``, each holding one block of variants on that cycle and written by the
worker that ran the block, atomically (temporary file and rename, or one object PUT), so an
interrupted sweep keeps every finished part. ``resume`` lists the location and re-runs only the
blocks whose parts are not all there; the manifest's fingerprint (vehicle and cycle hashes,
parameter specs, combination, sampler, seed) must match, so a dataset of another sweep is refused.
One row per variant × cycle: ``variant``, ``cycle`` (from the folder), the varied keys (columns
named by the dotted key), the totals of :func:`qsim.sweeps.summaries.summaries` and ``error`` (null
unless the variant failed; a failing variant does not stop the sweep).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from qsim.core.cycle import Cycle
from qsim.core.units import unit_of
from qsim.io.vehicle import Vehicle
from qsim.sweeps.spec import SweepError, SweepSpec
from qsim.sweeps.storage import Location
from qsim.sweeps.summaries import summary_columns

FORMAT_VERSION = 2  # 2: parts written by the workers, partitioned by cycle (hive layout)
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
        "sampler": spec.sampler if spec.mode == "sample" else None,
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


def partition(cycle: str) -> str:
    """A cycle's folder in the hive layout (``cycle=<name>``, the name URI-escaped as pyarrow does)."""
    return f"cycle={quote(cycle, safe='')}"


@dataclass
class Dataset:
    """A sweep's output location and its manifest.

    Layout (hive partitioning by cycle, which ``pyarrow.dataset``, pandas, polars and DuckDB read
    as one table with a ``cycle`` column)::

        _sweep.json
        cycle=udds/part-000000000-000000064.parquet    # variants 0…63 on UDDS
        cycle=hwfet/part-000000000-000000064.parquet
    """

    location: Location
    manifest: dict[str, Any]

    @property
    def cycles(self) -> list[str]:
        return [c["name"] for c in self.manifest["cycles"]]

    def part_name(self, cycle: str, lo: int, hi: int) -> str:
        return f"{partition(cycle)}/part-{lo:09d}-{hi:09d}.parquet"

    def done_blocks(self, files: list[str] | None = None) -> set[tuple[int, int]]:
        """The blocks whose part is at the location for every cycle (one listing of the location); on a
        local folder a part counts only when it is a readable Parquet file of its block's rows (a
        truncated or foreign file is not done, and a resume writes it again)."""
        files = self.location.list_files() if files is None else files
        seen: dict[tuple[int, int], set[str]] = {}
        for f in files:
            folder, _, name = f.rpartition("/")
            m = PART_RE.match(name)
            if m and folder.startswith("cycle="):
                lo, hi = int(m.group(1)), int(m.group(2))
                if self.location.local and _part_rows(Path(self.location.join(f))) != hi - lo:
                    continue
                seen.setdefault((lo, hi), set()).add(folder)
        want = {partition(c) for c in self.cycles}
        return {b for b, got in seen.items() if want <= got}

    def blocks(self) -> list[tuple[int, int]]:
        n, size = self.manifest["n_variants"], self.manifest["part_size"]
        return [(lo, min(n, lo + size)) for lo in range(0, n, size)]

    def missing(self) -> list[tuple[int, int]]:
        done = self.done_blocks()
        return [b for b in self.blocks() if b not in done]


def new_manifest(spec: SweepSpec, vehicle: Vehicle, cycles: Sequence[Cycle], fp: dict[str, Any], n: int,
                 part_size: int, battery_solver: str | None = None) -> dict[str, Any]:
    """The manifest (``_sweep.json``) of a new sweep: what it is, its fingerprint, its inputs' hashes,
    its blocks and the columns' units (:func:`read_manifest` reads it back); ``battery_solver``, chosen
    once for the whole sweep and kept: a resumed sweep whose remaining part is small uses it too, so
    its rows are exactly an uninterrupted run's (the two solvers agree only to their tolerance)."""
    import time

    from qsim._version import __version__

    return {
        "qsim_kind": "sweep", "format_version": FORMAT_VERSION, "qsim_version": __version__,
        "fingerprint": digest(fp), "sweep_fingerprint": fp, "sweep": spec.describe(),
        "vehicle": {"name": vehicle.name, "source": vehicle.source, "sha256": vehicle.sha256,
                    "powertrain": vehicle.powertrain},
        "cycles": [{"name": c.name, "sha256": c.sha256, "duration_s": c.duration_s, "distance_m": c.distance_m}
                   for c in cycles],
        "n_variants": n, "part_size": part_size,
        "keys": list(spec.keys), "units": units(spec.keys), "layout": "hive: cycle=<name>/part-<lo>-<hi>.parquet",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "battery_solver": battery_solver,
    }


def _part_rows(path: Path) -> int | None:
    """The rows of a part file, or None if it is not a readable Parquet file."""
    import pyarrow.parquet as pq

    try:
        return int(pq.read_metadata(path).num_rows)
    except Exception:  # noqa: BLE001 - pyarrow raises several types for a truncated or foreign file
        return None


def remove_temporaries(loc: Location) -> None:
    """Remove the temporary files of parts that killed workers were writing (hidden, ``.part-*.tmp``)."""
    for f in loc.list_files():
        name = f.rpartition("/")[2]
        if name.startswith(".part-") and name.endswith(".tmp"):
            loc.remove(f)


def read_manifest(location: Location) -> dict[str, Any]:
    label = location.url
    if not location.exists(MANIFEST):
        raise SweepError("not a qsim sweep dataset (no _sweep.json)", file=label,
                         fix="give a folder written by 'qsim sweep -o'")
    mf = location.join(MANIFEST)
    try:
        data = json.loads(location.read_text(MANIFEST))
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise SweepError(f"unreadable sweep manifest ({type(exc).__name__})", file=mf) from None
    if not isinstance(data, dict) or data.get("qsim_kind") != "sweep":
        raise SweepError("not a qsim sweep manifest", file=mf, fix="give a folder written by 'qsim sweep -o'")
    for key in ("n_variants", "part_size"):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 < v < 2 ** 53:
            raise SweepError(f"corrupt sweep manifest: {key} is {v!r}, not a positive integer", file=mf,
                             fix="run the sweep again into a new folder")
    if not isinstance(data.get("cycles"), list) or not isinstance(data.get("fingerprint"), str):
        raise SweepError("corrupt sweep manifest: no cycles or fingerprint", file=mf,
                         fix="run the sweep again into a new folder")
    if data.get("battery_solver") not in (None, "numpy", "numba"):
        raise SweepError(f"corrupt sweep manifest: battery_solver is {data['battery_solver']!r}", file=mf,
                         fix="run the sweep again into a new folder")
    return data


def _differs(old: dict[str, Any], new: dict[str, Any]) -> str:
    names = {"vehicle_sha256": "the vehicle file", "cycles": "the cycles", "params": "the --set parameters",
             "mode": "the combination", "samples": "the number of samples", "seed": "the seed",
             "sampler": "the sampler", "format_version": "the dataset format"}
    diff = [names.get(k, k) for k in names if old.get(k) != new.get(k)]
    return ", ".join(diff) or "its definition"


def open_dataset(output: str | Path | Location, fp: dict[str, Any], resume: bool,
                 manifest: dict[str, Any]) -> Dataset:
    """Create the output location, or (``resume``) reopen one written by the same sweep."""
    loc = output if isinstance(output, Location) else Location(str(output))
    label = loc.url
    if loc.exists():
        if not resume:
            raise SweepError("output already exists", file=label,
                             fix="give --resume to complete it, or choose another -o")
        old = read_manifest(loc)
        if old.get("fingerprint") != manifest["fingerprint"]:
            what = _differs(old.get("sweep_fingerprint", {}), fp)
            raise SweepError(f"holds the results of another sweep ({what} differ)", file=label,
                             fix="resume with the same vehicle, cycles and --set specs, or choose another -o")
        remove_temporaries(loc)  # (of parts a killed run was writing)
        return Dataset(loc, old)
    if not loc.parent_exists():
        raise SweepError("output folder's parent does not exist", file=label, fix="create it first")
    try:
        loc.makedirs()
        for c in manifest["cycles"]:
            loc.makedirs(partition(c["name"]))
    except OSError as exc:
        raise SweepError(f"cannot create the output folder ({exc.strerror})", file=label) from None
    text = json.dumps(manifest, indent=1, default=str)
    loc.write(MANIFEST, lambda fh: fh.write(text.encode("utf-8")))
    return Dataset(loc, manifest)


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


def write_block(ds: Dataset, lo: int, hi: int, block: dict[str, Any], schema, meta: dict[str, str]) -> None:
    """Write the rows of variants ``lo:hi`` (variant-major, then cycle) as one part per cycle."""
    import pyarrow.parquet as pq

    table = to_table(block, schema, meta)
    nc = len(ds.cycles)
    for ci, cycle in enumerate(ds.cycles):
        part = table.take(np.arange(ci, table.num_rows, nc)).drop_columns(["cycle"])
        ds.location.write(ds.part_name(cycle, lo, hi), lambda fh, t=part: pq.write_table(t, fh))


def read_results(path: str | Path | Location, options: dict[str, Any] | None = None):
    """The dataset as one pyarrow table (rows by variant, then cycle as the sweep gave them) and
    its manifest."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.dataset as pds

    loc = path if isinstance(path, Location) else Location(str(path), options or {})
    manifest = read_manifest(loc)
    files = loc.list_files()
    if not any(PART_RE.match(f.rpartition("/")[2]) for f in files):
        raise SweepError("the sweep dataset has no results yet", file=loc.url, fix="run or --resume the sweep")
    if loc.local:
        for f in files:
            if PART_RE.match(f.rpartition("/")[2]) and _part_rows(Path(loc.join(f))) is None:
                raise SweepError("a part file is truncated or not Parquet", file=loc.join(f),
                                 fix="complete the dataset with 'qsim sweep … --resume' (it rewrites that part)")
    fs, root = loc.arrow()
    part = pds.partitioning(pa.schema([("cycle", pa.string())]), flavor="hive")
    try:
        table = pds.dataset(root, filesystem=fs, format="parquet", partitioning=part).to_table()
    except Exception as exc:  # noqa: BLE001 - pyarrow: parts that do not fit together
        raise SweepError(f"unreadable sweep dataset ({type(exc).__name__})", file=loc.url,
                         fix="complete it with --resume, or run the sweep again into a new folder") from None
    order = {c["name"]: i for i, c in enumerate(manifest["cycles"])}
    rank = pa.array([order.get(c, len(order)) for c in table.column("cycle").to_pylist()], type=pa.int64())
    table = table.append_column("_rank", rank)
    table = table.take(pc.sort_indices(table, sort_keys=[("variant", "ascending"), ("_rank", "ascending")]))
    names = [n for n in table.column_names if n not in ("_rank", "cycle")]
    table = table.select(names[:1] + ["cycle"] + names[1:])  # (the columns in the order a part had them)
    return table, manifest
