"""Running a sweep: the plan, the blocks of variants on an executor, and the dataset's parts.

:func:`run_sweep` loads the vehicle and cycles, makes the variants' plan (:mod:`qsim.sweeps.plan`),
runs the blocks of variants whose part is missing (:func:`run_block`, on an executor of
:mod:`qsim.sweeps.executors`) and writes each block's rows as one part of the dataset
(:mod:`qsim.sweeps.dataset`).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from qsim.core.cycle import Cycle, discretise, load_cycle
from qsim.core.errors import QsimError, VehicleError
from qsim.io.vehicle import Vehicle, load_vehicle
from qsim.kernels import choice as kernels
from qsim.powertrains import registry
from qsim.sweeps.dataset import (
    Dataset,
    arrow_schema,
    fingerprint,
    new_manifest,
    open_dataset,
    remove_temporaries,
    write_block,
)
from qsim.sweeps.design import Design
from qsim.sweeps.files import FileBundle, collect
from qsim.sweeps.groups import evaluate_group
from qsim.sweeps.plan import Plan, make_plan, overrides_raw, validate
from qsim.sweeps.spec import SweepError, SweepSpec, make_design, variant_table
from qsim.sweeps.storage import Location
from qsim.sweeps.summaries import empty_column, summary_columns


def check_keys(base: Vehicle, spec: SweepSpec, values: list[list[Any]]) -> None:
    """Fail early on an unknown key or a value of the wrong type (in the base vehicle's context).

    Values that are well typed but out of range (a negative mass from a range or distribution)
    fail only their own variants, which record the error.
    """
    from pydantic import ValidationError

    from qsim.io.schema import VehicleSpec

    fatal = ("extra_forbidden", "literal_error", "enum", "int_from_float", "union_tag_invalid")
    for p, vals in zip(spec.params, values):
        seen = vals if not p.is_distribution else vals[:1]
        for v in seen[:1000]:
            try:
                VehicleSpec.model_validate(overrides_raw(base.raw, {p.key: v}))
                continue
            except ValidationError as exc:
                kinds = [e.get("type", "") for e in exc.errors()]
            except QsimError as exc:  # a value where a table is expected, and the like
                raise SweepError(f"--set {p.key}: {exc.what}", file=None, fix=exc.fix) from None
            if any(k in fatal or k.endswith(("_type", "_parsing")) for k in kinds):
                try:
                    validate(base, {p.key: v})
                except VehicleError as exc:
                    shown = v if isinstance(v, (int, float)) else repr(v)
                    raise SweepError(f"--set {p.key}={shown}: {exc.what}", fix=exc.fix) from None


@dataclass
class SweepContext:
    """Everything a worker needs to run, and write, blocks of variants (picklable and small: the
    design, not the variant table; the map files' bytes, not their paths; the output location)."""

    plan: Plan
    design: Design
    cycles: list[Cycle]
    chunk: int | None = None
    intervals: list = field(default_factory=list)
    kernels: str = "numpy"  # the battery solver (qsim.kernels.choice.for_sweep), the same in every worker
    files: FileBundle | None = None
    dataset: Dataset | None = None  # where the parts go (None: run_block's rows are returned, not written)
    schema: Any = None
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.intervals:
            self.intervals = [discretise(c) for c in self.cycles]


def run_block(ctx: SweepContext, lo: int, hi: int, rows: np.ndarray | None = None) -> dict[str, Any]:
    """Rows (variant-major, then cycle) for the variants ``lo:hi``, as columns (with the sweep's
    battery solver, :mod:`qsim.kernels.choice`). ``rows``: what the block's task carries (a Latin
    hypercube's rows, :meth:`Design.task_rows`)."""
    if ctx.files is not None:
        ctx.files.install()
    with kernels.using(ctx.kernels):
        return _run_block(ctx, lo, hi, rows)


def write_block_task(ctx: SweepContext, lo: int, hi: int, rows: np.ndarray | None = None) -> dict[str, int]:
    """A worker's task: run the variants ``lo:hi`` and write their parts to the output location;
    only the counts go back to the client."""
    assert ctx.dataset is not None
    block = run_block(ctx, lo, hi, rows)
    failed = int(block.pop("_failed_variants"))
    write_block(ctx.dataset, lo, hi, block, ctx.schema, ctx.meta)
    return {"failed": failed, "variants": hi - lo}


def _run_block(ctx: SweepContext, lo: int, hi: int, rows: np.ndarray | None) -> dict[str, Any]:
    values, codes = ctx.design.block(lo, hi, rows)
    plan = ctx.plan if not ctx.design.per_variant else replace(ctx.plan, values=values)
    m = hi - lo
    nc = len(ctx.cycles)
    groups, build_errors = plan.build(codes)
    cols = summary_columns()
    out: dict[str, Any] = {c: empty_column(c, m * nc) for c in cols}
    errors = np.full(m * nc, None, dtype=object)
    for r, text in build_errors.items():
        errors[r * nc:(r + 1) * nc] = text
    for ci, (cyc, iv) in enumerate(zip(ctx.cycles, ctx.intervals)):
        for g in groups:
            res, errs = evaluate_group(g, cyc, iv, ctx.chunk)
            rows_ = np.asarray(g.index) * nc + ci
            for c in cols:
                out[c][rows_] = res[c]
            for k, text in errs.items():  # (a failed row may hold the compiled totals pass's figures)
                errors[rows_[k]] = text
                for c in cols:
                    out[c][rows_[k]] = empty_column(c, 1)[0]
    out["variant"] = np.repeat(np.arange(lo, hi), nc)
    out["cycle"] = np.tile(np.array([c.name for c in ctx.cycles], dtype=object), m)
    for k, key in enumerate(plan.keys):
        vals = values[k]
        out[key] = np.repeat(np.array([vals[int(c)] for c in codes[:, k]], dtype=object), nc)
    out["error"] = errors
    out["_failed_variants"] = len({int(r) // nc for r in np.flatnonzero(errors != None)})  # elementwise
    return out


@dataclass
class SweepReport:
    path: Path | str  # (a URL stays a string)
    n_variants: int
    n_cycles: int
    n_run: int  # variants run now (the others were already done)
    n_failed: int
    elapsed_s: float
    mode: str
    plan_reason: str
    executor: str
    vehicle_seconds_per_s: float = float("nan")  # variants run × cycle duration / wall time
    battery_solver: str = "numpy"  # qsim.kernels.choice: "numpy" (array passes) or "numba" (compiled)


def default_part_size(n: int, workers: int) -> int:
    """Variants per part file: a few blocks per worker, 64…4096 variants each."""
    return int(min(4096, max(64, math.ceil(n / (4 * max(1, workers))))))


def prepare(spec: SweepSpec, build_each: bool = False):
    """Load the inputs, check the keys and make the plan: (vehicle, cycles, values, codes, plan) —
    the whole variant table (small sweeps and tests; :func:`prepare_design` for a sweep's run)."""
    base, cycles, _, plan = prepare_design(spec, build_each)
    values, codes = variant_table(spec)
    return base, cycles, values, codes, plan


def prepare_design(spec: SweepSpec, build_each: bool = False) -> tuple[Vehicle, list[Cycle], Design, Plan]:
    """Load the inputs, check the keys and make the plan: (vehicle, cycles, design, plan), without
    the variant table (a design's blocks are made where they run)."""
    base = load_vehicle(spec.vehicle)
    cycles = [load_cycle(c) for c in spec.cycles]
    names = [c.name for c in cycles]
    if len(set(names)) != len(names):
        raise SweepError(f"cycle {next(n for n in names if names.count(n) > 1)!r} given twice",
                         fix="give each cycle once")
    design = make_design(spec)
    seen, _ = design.block(0, min(design.n, 1000))  # (a distribution key's first values)
    check_keys(base, spec, seen)
    if design.per_variant:  # every variant has its own value of a key: each is built from the file
        plan = make_plan(base, spec.keys, design.values, design, direct=True, seed=spec.seed)
        plan.reason = "a key drawn from a distribution: every variant its own value"
    else:
        plan = make_plan(base, spec.keys, design.values, design, direct=build_each, seed=spec.seed)
    return base, cycles, design, plan


def schema_values(design: Design) -> list[list[Any]]:
    """Values that give each key's column type (a distribution key's are floats)."""
    return [list(v) if d is None else [0.0] for v, d in zip(design.values, design.dists)]


def run_sweep(spec: SweepSpec, output: str | Path, *, resume: bool = False, workers: int | None = None,
              scheduler: str | None = None, executor=None, part_size: int | None = None,
              build_each: bool = False, chunk: int | None = None, connect_timeout_s: float = 10.0,
              storage_options: dict[str, Any] | None = None,
              progress: Callable[[int, int], None] | None = None) -> SweepReport:
    """Run ``spec`` and write its dataset to ``output`` (see the module docstring).

    ``output``: a local folder or an fsspec URL (``file://``, ``s3://``, ``gs://``, ``abfs://``;
    ``storage_options`` are the filesystem's arguments, e.g. ``{"endpoint_url": …}`` for an S3 API
    elsewhere than AWS). ``workers``: local processes (default: the core count); ``scheduler``: a
    Dask scheduler address or ``"local"`` (a :class:`dask.distributed.LocalCluster`); ``executor``:
    an :class:`qsim.sweeps.executors.Executor` to use instead. Each worker writes the parts of the
    blocks it runs; the client writes the manifest and counts. ``progress(done, total)`` is called
    with the number of variants finished.
    """
    from qsim._version import __version__
    from qsim.sweeps.executors import make_executor

    t0 = time.perf_counter()
    base, cycles, design, plan = prepare_design(spec, build_each)
    n = design.n
    fp = fingerprint(spec, base, cycles)
    nworkers = workers or os.cpu_count() or 1
    solver = kernels.for_sweep(n * sum(c.time_s.size - 1 for c in cycles), registry.of(base).sweep_auto_min_intervals)
    manifest = new_manifest(spec, base, cycles, fp, n, int(part_size or default_part_size(n, nworkers)), solver)
    location = Location(str(output), dict(storage_options or {}))
    # the executor is set up before the folder is created, so an unreachable scheduler leaves nothing
    own = executor is None
    if own:
        executor = make_executor(workers=workers, scheduler=scheduler,
                                 n_tasks=math.ceil(n / manifest["part_size"]), timeout_s=connect_timeout_s)
    threads = getattr(executor, "threads", 0)  # a Dask cluster's: a few blocks for each of its workers
    if part_size is None and threads:
        manifest["part_size"] = default_part_size(n, threads)
    try:
        ds = open_dataset(location, fp, resume, manifest)
        todo = ds.missing()
        schema = arrow_schema(spec.keys, schema_values(design))
        meta = {"qsim_version": __version__, "qsim_kind": "sweep_part", "sweep_fingerprint": manifest["fingerprint"],
                "units_json": json.dumps(manifest["units"])}
        total = sum(hi - lo for lo, hi in todo)
        done = failed = 0
        solver = ds.manifest.get("battery_solver") or manifest["battery_solver"]  # (a resumed sweep: its own)
        if progress:
            progress(0, total)
        if todo:
            files = collect(base.raw, base.source, spec.keys, design.values)
            ctx = SweepContext(plan=plan, design=design.shipped(), cycles=cycles, chunk=chunk, kernels=solver,
                               files=files, dataset=Dataset(location, _manifest_for_workers(manifest)),
                               schema=schema, meta=meta)
            tasks = [(lo, hi, design.task_rows(lo, hi)) for lo, hi in todo]
            for _, result in executor.run(write_block_task, ctx, tasks):
                failed += result["failed"]
                done += result["variants"]
                if progress:
                    progress(done, total)
    except BaseException:  # interrupted or failed: the workers are stopped; no half-written part is left
        if own:
            executor.close()
            own = False
        if location.local and location.exists():
            remove_temporaries(location)
        raise
    finally:
        if own:
            executor.close()
    elapsed = time.perf_counter() - t0
    return SweepReport(path=Path(output) if location.local else location.url, n_variants=n,
                       n_cycles=len(cycles), n_run=done, n_failed=failed,
                       elapsed_s=elapsed, mode=plan.mode, plan_reason=plan.reason, executor=executor.name,
                       vehicle_seconds_per_s=done * sum(c.duration_s for c in cycles) / elapsed if elapsed > 0
                       else float("nan"), battery_solver=solver)


def _manifest_for_workers(manifest: dict[str, Any]) -> dict[str, Any]:
    """What a worker's :class:`Dataset` needs of the manifest (the cycles, for the part names)."""
    return {k: manifest[k] for k in ("cycles", "n_variants", "part_size")}
