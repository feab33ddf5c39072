"""Where a sweep's blocks of variants run: in this process, a local process pool, or Dask.

Every executor runs the same function on the same blocks — ``fn(ctx, lo, hi)`` returns the rows
of variants ``lo:hi`` as columns — and yields ``((lo, hi), result)`` as blocks finish (in any
order); the caller writes each result to its own part file. The context ``ctx`` (plan, variant
table, cycles) is sent to each worker once. Results do not depend on the executor: a block is
always evaluated by the same code, so the pool and Dask give the in-process numbers exactly.

* :class:`InProcess` — sequential, no start-up cost (used for one block or ``workers=1``).
* :class:`Pool` — ``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes
  (``forkserver`` start method on Linux: safe with the progress bar's thread, and the server
  process imports qsim once).
* :class:`Dask` — a ``dask.distributed`` cluster: ``"local"`` starts a ``LocalCluster`` of
  ``workers`` single-threaded processes; any other value is a scheduler address
  (``tcp://host:8786``). The workers need qsim installed; vehicles built per variant (zipped and
  sampled sweeps) also need the vehicle's map files at the same paths, or bundled map names.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from qsim.core.errors import QsimError
from qsim.kernels import allocator

Task = tuple[int, int]


class ExecutorError(QsimError):
    """An executor cannot be started or reached."""


class Executor:
    name = "executor"

    def run(self, fn: Callable[[Any, int, int], Any], ctx: Any, tasks: Sequence[Task]) -> Iterator[tuple[Task, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class InProcess(Executor):
    name = "in-process"

    def run(self, fn, ctx, tasks):
        for lo, hi in tasks:
            yield (lo, hi), fn(ctx, lo, hi)


_WORKER_CTX: Any = None


def _init_worker(ctx: Any, parent_pid: int | None = None) -> None:
    global _WORKER_CTX
    _WORKER_CTX = ctx
    allocator.tune()  # a worker is a process of its own: the same heap settings as the qsim command
    if parent_pid is not None and os.name == "posix":
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="qsim-parent-watch").start()


def _parent_alive(pid: int) -> bool:
    """Whether the process ``pid`` still runs (a zombie, killed but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[-1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return not os.path.isdir("/proc/self")  # no /proc (macOS): os.kill said it runs
    except (OSError, IndexError):
        return True


def _watch_parent(pid: int, every_s: float = 0.5) -> None:
    """End this worker when the sweep's process is gone (``kill -9``, a crash): the pool's workers
    would otherwise finish their block for nobody and then wait on their queue for ever. The
    worker's own parent is the forkserver, so the sweep's pid is watched, not ``getppid()``."""
    while _parent_alive(pid):
        time.sleep(every_s)
    os._exit(1)


def _pool_task(fn, lo: int, hi: int):
    return fn(_WORKER_CTX, lo, hi)


class Pool(Executor):
    def __init__(self, workers: int):
        self.workers = max(1, int(workers))
        self.name = f"process pool ({self.workers} workers)"
        self._pool = None

    def run(self, fn, ctx, tasks):
        import concurrent.futures as cf
        import multiprocessing as mp

        if sys.platform.startswith("linux"):
            mpc = mp.get_context("forkserver")
            # the compiled solvers, when the sweep uses them, load once in the server
            compiled = (["qsim.kernels.rint", "qsim.kernels.bev"] if getattr(ctx, "kernels", "numpy") == "numba"
                        else [])
            mpc.set_forkserver_preload(["qsim.sweeps.sweep", *compiled])
        else:
            mpc = mp.get_context("spawn")
        self._pool = cf.ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)) or 1, mp_context=mpc,
                                            initializer=_init_worker, initargs=(ctx, os.getpid()))
        futures = {self._pool.submit(_pool_task, fn, lo, hi): (lo, hi) for lo, hi in tasks}
        try:
            for fut in cf.as_completed(futures):
                try:
                    result = fut.result()
                except cf.process.BrokenProcessPool:
                    raise ExecutorError("a worker process died (killed, or out of memory)",
                                        fix="finished parts are kept: complete them with --resume") from None
                yield futures[fut], result
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class Dask(Executor):
    def __init__(self, scheduler: str, workers: int | None = None, timeout_s: float = 10.0):
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ExecutorError("--scheduler needs dask.distributed, which is not installed",
                                fix="pip install 'qsim-vehicle[dask]'") from None
        import logging

        from distributed import Client, LocalCluster

        self.cluster = None
        if scheduler == "local":
            n = max(1, int(workers or os.cpu_count() or 1))
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                        silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            self.name = f"dask LocalCluster ({n} workers)"
        else:
            try:
                self.client = Client(scheduler, timeout=f"{timeout_s}s")
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler at {scheduler} ({type(exc).__name__})",
                                    fix="check the address (tcp://host:8786), or use --scheduler local") from None
            self.name = f"dask {scheduler}"

    def run(self, fn, ctx, tasks):
        from distributed import as_completed

        ctx_future = self.client.scatter(ctx, broadcast=True, hash=False)
        futures = {self.client.submit(fn, ctx_future, lo, hi, pure=False): (lo, hi) for lo, hi in tasks}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(workers: int | None = None, scheduler: str | None = None, n_tasks: int | None = None,
                  timeout_s: float = 10.0) -> Executor:
    """The executor for the CLI options: ``--scheduler`` wins; otherwise a process pool of
    ``workers`` (default the core count), or in-process when one worker or one task is enough."""
    if workers is not None and workers < 1:
        raise ExecutorError(f"--workers must be >= 1 (got {workers})")
    if scheduler:
        return Dask(scheduler, workers, timeout_s=timeout_s)
    n = workers or os.cpu_count() or 1
    if n == 1 or (n_tasks is not None and n_tasks <= 1):
        return InProcess()
    return Pool(n)
