"""Where a sweep's blocks of variants run: in this process, a local process pool, or Dask.

Every executor runs the same function on the same blocks — ``fn(ctx, lo, hi, rows)`` runs the
variants ``lo:hi`` and writes their parts to the output location (:func:`qsim.sweeps.sweep.write_block_task`)
— and yields ``((lo, hi), result)`` as blocks finish (in any order), the result being the block's
counts. The context ``ctx`` (plan, design, cycles, map files, output location) is sent to each
worker once; a task carries its bounds and, for a Latin hypercube, its rows. Results do not depend on the executor: a block is
always evaluated by the same code, so the pool and Dask give the in-process numbers exactly.

* :class:`InProcess` — sequential, no start-up cost (used for one block or ``workers=1``).
* :class:`Pool` — ``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes
  (``forkserver`` start method on Linux: safe with the progress bar's thread, and the server
  process imports qsim once).
* :class:`Dask` — a ``dask.distributed`` cluster: ``"local"`` starts a ``LocalCluster`` of
  ``workers`` single-threaded processes; any other value is a scheduler address
  (``tcp://host:8786``). The workers need qsim installed, and the output location reachable (an
  fsspec URL for workers on other machines); the map files travel with the plan. A worker that
  dies has its blocks run again by another (Dask reschedules them; a part is written whole or not
  at all, under a name fixed by its block, so every row is there exactly once).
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

Task = tuple[int, int, Any]  # (lo, hi, what the block's task carries: a Latin hypercube's rows, or None)


class ExecutorError(QsimError):
    """An executor cannot be started or reached."""


class Executor:
    name = "executor"

    def run(self, fn: Callable[..., Any], ctx: Any, tasks: Sequence[Task]) -> Iterator[tuple[tuple[int, int], Any]]:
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
        for lo, hi, rows in tasks:
            yield (lo, hi), fn(ctx, lo, hi, rows)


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


class _signals_blocked:
    """SIGINT and SIGTERM held back inside the block (POSIX): blocked in this thread, so that a
    process started inside inherits the mask, and, in the main thread, caught by a handler that
    only notes them (another thread may receive one: Python would still run its handler here, in
    the middle of starting a worker). On leaving, the first one noted is handled as it would have
    been (KeyboardInterrupt, :class:`qsim.cli.common.Terminated`, …)."""

    SIGNALS = ("SIGINT", "SIGTERM")

    def __enter__(self):
        import signal

        self._old_mask = None
        self._old: dict[int, Any] = {}
        self._pending: list[int] = []
        sigs = [getattr(signal, n) for n in self.SIGNALS if hasattr(signal, n)]
        if threading.current_thread() is threading.main_thread():
            for sig in sigs:
                self._old[sig] = signal.signal(sig, lambda num, frame: self._pending.append(num))
        if hasattr(signal, "pthread_sigmask"):
            self._old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, set(sigs))
        return self

    def __exit__(self, *exc) -> None:
        import signal

        if self._old_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self._old_mask)  # (a pending one is noted now)
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        if self._pending and exc[0] is None:
            sig = self._pending[0]
            handler = self._old.get(sig)
            if callable(handler):
                handler(sig, None)
            elif handler != signal.SIG_IGN:
                os.kill(os.getpid(), sig)


def _pool_task(fn, lo: int, hi: int, rows: Any):
    return fn(_WORKER_CTX, lo, hi, rows)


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
        # Ctrl-C reaches every process of the terminal's group: the workers (and the forkserver,
        # while it imports qsim) would each print a KeyboardInterrupt traceback. They are started with
        # SIGINT and SIGTERM blocked (a mask the forkserver and its children inherit), so only this
        # process sees them; a signal that arrives meanwhile waits and is delivered after the block.
        with _signals_blocked():
            self._pool = cf.ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)) or 1, mp_context=mpc,
                                                initializer=_init_worker, initargs=(ctx, os.getpid()))
            if sys.platform.startswith("linux"):
                from multiprocessing import forkserver

                forkserver.ensure_running()
            futures = {self._pool.submit(_pool_task, fn, lo, hi, rows): (lo, hi) for lo, hi, rows in tasks}
        try:
            for fut in cf.as_completed(futures):
                try:
                    result = fut.result()
                except cf.process.BrokenProcessPool:
                    raise ExecutorError("a worker process died (killed, or out of memory)",
                                        fix="finished parts are kept: complete them with --resume") from None
                yield futures[fut], result
        except BaseException:  # Ctrl-C, SIGTERM, an error: stop the workers now, not after their block
            self._terminate()
            raise
        finally:
            for fut in futures:
                fut.cancel()

    def _terminate(self) -> None:
        pool = self._pool
        if pool is None:
            return
        _quiet_broken_pool()
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for proc in procs:
            if proc.is_alive():
                proc.kill()  # (SIGKILL: the workers keep SIGINT and SIGTERM blocked)
        for proc in procs:
            proc.join(timeout=5.0)
        pool.shutdown(wait=False, cancel_futures=True)
        self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _quiet_broken_pool() -> None:
    """Keep the pool's manager thread quiet while the workers are killed: on CPython 3.11 it marks the
    pending futures broken, and one this process has just cancelled raises ``InvalidStateError`` there,
    which ``threading`` prints as a traceback after the one ``Error: interrupted`` line. Nothing else is
    silenced (installed once, when a sweep stops its workers)."""
    import concurrent.futures as cf

    previous = threading.excepthook
    if getattr(previous, "_qsim_quiet", False):
        return

    def hook(args: threading.ExceptHookArgs) -> None:
        if args.exc_type is not None and issubclass(args.exc_type, cf.InvalidStateError):
            return
        previous(args)

    hook._qsim_quiet = True  # type: ignore[attr-defined]
    threading.excepthook = hook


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

    @property
    def threads(self) -> int:
        """The cluster's worker threads now (0 while none has joined)."""
        try:
            return int(sum(self.client.nthreads().values()))
        except (OSError, TimeoutError):
            return 0

    def run(self, fn, ctx, tasks):
        from distributed import as_completed

        # the plan (the design, the map files' bytes, the output location) once to every worker; each
        # task carries only its block's bounds (and a Latin hypercube's rows), and sends back counts
        ctx_future = self.client.scatter(ctx, broadcast=True, hash=False)
        futures = {self.client.submit(fn, ctx_future, lo, hi, rows, pure=False, retries=2): (lo, hi)
                   for lo, hi, rows in tasks}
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
