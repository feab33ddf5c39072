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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qsim.core.cycle import Cycle, discretise, load_cycle
from qsim.core.errors import QsimError, VehicleError
from qsim.io.vehicle import Vehicle, load_vehicle
from qsim.kernels import choice as kernels
from qsim.powertrains import registry
from qsim.sweeps.dataset import (
    FORMAT_VERSION,
    arrow_schema,
    digest,
    fingerprint,
    open_dataset,
    to_table,
    units,
    write_part,
)
from qsim.sweeps.groups import evaluate_group
from qsim.sweeps.plan import Plan, make_plan, overrides_raw, validate
from qsim.sweeps.spec import SweepError, SweepSpec, variant_table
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
    """Everything a worker needs to run blocks of variants (picklable, no file access needed for
    the table mode; the direct mode builds vehicles from the base vehicle's TOML dict)."""

    plan: Plan
    codes: np.ndarray
    cycles: list[Cycle]
    chunk: int | None = None
    intervals: list = field(default_factory=list)
    kernels: str = "numpy"  # the battery solver (qsim.kernels.choice.for_sweep), the same in every worker

    def __post_init__(self) -> None:
        if not self.intervals:
            self.intervals = [discretise(c) for c in self.cycles]


def run_block(ctx: SweepContext, lo: int, hi: int) -> dict[str, Any]:
    """Rows (variant-major, then cycle) for the variants ``lo:hi``, as columns (with the sweep's
    battery solver, :mod:`qsim.kernels.choice`)."""
    with kernels.using(ctx.kernels):
        return _run_block(ctx, lo, hi)


def _run_block(ctx: SweepContext, lo: int, hi: int) -> dict[str, Any]:
    plan = ctx.plan
    codes = ctx.codes[lo:hi]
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
            rows = np.asarray(g.index) * nc + ci
            for c in cols:
                out[c][rows] = res[c]
            for k, text in errs.items():  # (a failed row may hold the compiled totals pass's figures)
                errors[rows[k]] = text
                for c in cols:
                    out[c][rows[k]] = empty_column(c, 1)[0]
    out["variant"] = np.repeat(np.arange(lo, hi), nc)
    out["cycle"] = np.tile(np.array([c.name for c in ctx.cycles], dtype=object), m)
    for k, key in enumerate(plan.keys):
        vals = plan.values[k]
        out[key] = np.repeat(np.array([vals[int(c)] for c in codes[:, k]], dtype=object), nc)
    out["error"] = errors
    out["_failed_variants"] = len({int(r) // nc for r in np.flatnonzero(errors != None)})  # elementwise
    return out


@dataclass
class SweepReport:
    path: Path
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
    """Load the inputs, check the keys and make the plan: (vehicle, cycles, values, codes, plan)."""
    base = load_vehicle(spec.vehicle)
    cycles = [load_cycle(c) for c in spec.cycles]
    names = [c.name for c in cycles]
    if len(set(names)) != len(names):
        raise SweepError(f"cycle {next(n for n in names if names.count(n) > 1)!r} given twice",
                         fix="give each cycle once")
    values, codes = variant_table(spec)
    check_keys(base, spec, values)
    plan = make_plan(base, spec.keys, values, codes, direct=build_each, seed=spec.seed)
    return base, cycles, values, codes, plan


def run_sweep(spec: SweepSpec, output: str | Path, *, resume: bool = False, workers: int | None = None,
              scheduler: str | None = None, executor=None, part_size: int | None = None,
              build_each: bool = False, chunk: int | None = None, connect_timeout_s: float = 10.0,
              progress: Callable[[int, int], None] | None = None) -> SweepReport:
    """Run ``spec`` and write its dataset to ``output`` (see the module docstring).

    ``workers``: local processes (default: the core count); ``scheduler``: a Dask scheduler
    address or ``"local"`` (a :class:`dask.distributed.LocalCluster`); ``executor``: an
    :class:`qsim.sweeps.executors.Executor` to use instead. ``progress(done, total)`` is called with the
    number of variants finished.
    """
    from qsim._version import __version__
    from qsim.sweeps.executors import make_executor

    t0 = time.perf_counter()
    base, cycles, values, codes, plan = prepare(spec, build_each)
    n = len(codes)
    fp = fingerprint(spec, base, cycles)
    nworkers = workers or os.cpu_count() or 1
    manifest = {
        "qsim_kind": "sweep", "format_version": FORMAT_VERSION, "qsim_version": __version__,
        "fingerprint": digest(fp), "sweep_fingerprint": fp, "sweep": spec.describe(),
        "vehicle": {"name": base.name, "source": base.source, "sha256": base.sha256, "powertrain": base.powertrain},
        "cycles": [{"name": c.name, "sha256": c.sha256, "duration_s": c.duration_s, "distance_m": c.distance_m}
                   for c in cycles],
        "n_variants": n, "part_size": int(part_size or default_part_size(n, nworkers)),
        "keys": list(spec.keys), "units": units(spec.keys),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        # chosen once for the whole sweep and kept: a resumed sweep whose remaining part is small
        # uses it too, so its rows are exactly an uninterrupted run's (the two solvers agree only
        # to their tolerance)
        "battery_solver": kernels.for_sweep(n * sum(c.time_s.size - 1 for c in cycles),
                                            registry.of(base).sweep_auto_min_intervals),
    }
    # the executor is set up before the folder is created, so an unreachable scheduler leaves nothing
    own = executor is None
    blocks_all = [(lo, min(n, lo + manifest["part_size"])) for lo in range(0, n, manifest["part_size"])]
    if own:
        executor = make_executor(workers=workers, scheduler=scheduler, n_tasks=len(blocks_all),
                                 timeout_s=connect_timeout_s)
    try:
        ds = open_dataset(output, fp, resume, manifest)
        todo = ds.missing()
        schema = arrow_schema(spec.keys, values)
        meta = {"qsim_version": __version__, "qsim_kind": "sweep_part", "sweep_fingerprint": manifest["fingerprint"],
                "units_json": json.dumps(manifest["units"])}
        total = sum(hi - lo for lo, hi in todo)
        done = failed = 0
        solver = ds.manifest.get("battery_solver") or manifest["battery_solver"]  # (a resumed sweep: its own)
        if progress:
            progress(0, total)
        if todo:
            ctx = SweepContext(plan=plan, codes=codes, cycles=cycles, chunk=chunk, kernels=solver)
            for (lo, hi), block in executor.run(run_block, ctx, todo):
                failed += block.pop("_failed_variants")
                write_part(ds, lo, hi, to_table(block, schema, meta))
                done += hi - lo
                if progress:
                    progress(done, total)
    finally:
        if own:
            executor.close()
    elapsed = time.perf_counter() - t0
    return SweepReport(path=Path(output), n_variants=n, n_cycles=len(cycles), n_run=done, n_failed=failed,
                       elapsed_s=elapsed, mode=plan.mode, plan_reason=plan.reason, executor=executor.name,
                       vehicle_seconds_per_s=done * sum(c.duration_s for c in cycles) / elapsed if elapsed > 0
                       else float("nan"), battery_solver=solver)

