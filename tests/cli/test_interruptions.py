"""Interruptions and output safety (issue 20), through the installed ``qsim`` in a subprocess.

SIGINT (exit 130) and SIGTERM (exit 143) leave one ``Error: interrupted …`` line on stderr (a
sweep's progress bar may stand above it), no traceback, no worker process left behind and no
half-written output: a sweep during its process pool's start-up, while parts are written and
during ``--resume``; ``qsim run -o``, ``qsim report`` and ``qsim range`` mid-run. Outputs go only to
regular files or new paths: a FIFO and a socket made in the test's own folder are refused (never
anything under /dev: CI runs as root), a symlink is written through, a failed run replaces nothing.
A resumed sweep's rows are exactly an uninterrupted run's.

Orphans are found by a marker in the environment of every process the command starts (the pool's
workers and its forkserver inherit it): after the command exits, no process may carry it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import time
import uuid
from pathlib import Path

import fuzzing
import numpy as np
import pyarrow.parquet as pq
import pytest

from builders import write_cycle_csv

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")


@contextlib.contextmanager
def _sigint_not_ignored():
    """SIGINT caught here while a child starts, so that the child has it at its default: a shell's
    background job starts with SIGINT ignored, and a child would inherit that (a caught signal is
    reset to the default on exec, an ignored one stays ignored)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # (nor blocked: a child inherits the mask)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        signal.signal(signal.SIGINT, old)


def _start(args: list[str], cwd: Path, env_extra: dict[str, str] | None = None):
    mark = uuid.uuid4().hex
    env = {**os.environ, "QSIM_TEST_MARK": mark, **(env_extra or {})}
    env.pop("QSIM_DEBUG", None)
    with _sigint_not_ignored():
        p = subprocess.Popen([*fuzzing.qsim_command(), *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    return p, mark


def _marked(mark: str) -> list[int]:
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if f"QSIM_TEST_MARK={mark}".encode() in (d / "environ").read_bytes():
                found.append(int(d.name))
        except OSError:
            continue
    return found


def _wait_for(cond, timeout_s: float = 60.0, every_s: float = 0.01) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(every_s)
    return False


def _interrupted(p, mark: str, sig: int) -> str:
    """Send ``sig``; check exit code, the one Error line, no traceback, no orphan. Returns stderr."""
    status = _signal_masks(p.pid)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], (status, err)
    assert "Traceback" not in err and "Traceback" not in out, err
    errors = [ln for ln in err.splitlines() if ln.startswith("Error: ")]
    assert len(errors) == 1 and errors[0].startswith("Error: interrupted"), err
    others = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("Error: ")]
    assert all("━" in ln or "variants/s" in ln or "veh-s/s" in ln or "ETA" in ln for ln in others), err
    assert _wait_for(lambda: not _marked(mark), timeout_s=10.0), f"orphan processes: {_marked(mark)}"
    return err


# 501 variants in parts of 64 (qsim.sweeps.sweep.default_part_size): eight parts to interrupt
SWEEP = ["sweep", "compact_bev", "nycc", "--set", "chassis.mass_kg=1000:2000:2", "--workers", "2"]


def _parts_whole(out: Path, n_cycles: int = 1) -> None:
    """Every part (one per block and cycle, in the cycle's folder) is a complete Parquet file, of the
    block's rows; no temporary file is left."""
    assert not list(out.rglob(".*.tmp"))
    assert len({f.parent for f in out.rglob("part-*.parquet")}) <= n_cycles
    for f in out.rglob("part-*.parquet"):
        lo, hi = (int(x) for x in f.stem.split("-")[1:])
        assert pq.read_metadata(f).num_rows == hi - lo


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sweep_interrupted_while_its_pool_starts(tmp_path, sig):
    p, mark = _start([*SWEEP, "-o", "out"], tmp_path)
    assert _wait_for(lambda: (tmp_path / "out" / "_sweep.json").exists() or p.poll() is not None)
    _interrupted(p, mark, sig)  # (the pool starts right after the manifest is written)
    _parts_whole(tmp_path / "out")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sweep_interrupted_while_parts_are_written(tmp_path, sig):
    p, mark = _start([*SWEEP, "-o", "out"], tmp_path)
    assert _wait_for(lambda: any((tmp_path / "out").rglob("part-*.parquet")) or p.poll() is not None)
    assert p.poll() is None, "the sweep finished before it could be interrupted"
    _interrupted(p, mark, sig)
    _parts_whole(tmp_path / "out")


def test_sweep_interrupted_during_resume_then_completed_equals_an_uninterrupted_run(tmp_path):
    out = tmp_path / "out"
    p, mark = _start([*SWEEP, "-o", "out"], tmp_path)
    assert _wait_for(lambda: any(out.rglob("part-*.parquet")) or p.poll() is not None)
    _interrupted(p, mark, signal.SIGINT)
    first = set(out.rglob("part-*.parquet"))
    p, mark = _start([*SWEEP, "-o", "out", "--resume"], tmp_path)
    assert _wait_for(lambda: set(out.rglob("part-*.parquet")) - first or p.poll() is not None)
    if p.poll() is None:
        _interrupted(p, mark, signal.SIGTERM)
    _parts_whole(out)
    done = subprocess.run([*fuzzing.qsim_command(), *SWEEP, "-o", "out", "--resume"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    whole = subprocess.run([*fuzzing.qsim_command(), *SWEEP, "-o", "whole"], cwd=tmp_path, capture_output=True,
                           text=True, timeout=300, check=False)
    assert whole.returncode == 0, whole.stderr
    a = pq.read_table(out).sort_by("variant").drop(["error"]).to_pylist()
    b = pq.read_table(tmp_path / "whole").sort_by("variant").drop(["error"]).to_pylist()
    assert a == b  # exactly: every column of every row


def _long_cycle(folder: Path, hours: float = 6.0) -> Path:
    t = np.arange(0.0, hours * 3600.0, 1.0)
    v = 12.0 + 8.0 * np.sin(t / 37.0)
    return write_cycle_csv(folder / "long.csv", {"time_s": t, "speed_mps": v})


def _signal_masks(pid: int) -> list[str]:
    """The child's signal masks (blocked, ignored, caught) when it is signalled: what a failure shows."""
    try:
        return [ln for ln in Path(f"/proc/{pid}/status").read_text().splitlines() if ln.startswith("Sig")]
    except OSError:
        return []


def _handles_sigterm(pid: int) -> bool:
    """Whether ``pid`` catches SIGTERM yet (/proc's SigCgt mask): the ``qsim`` program's ``main()``
    has started (the interpreter's own start-up, before any qsim code runs, is not a qsim run)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next((ln.split()[1] for ln in status.splitlines() if ln.startswith("SigCgt:")), "0")
    return bool(int(caught, 16) >> (signal.SIGTERM - 1) & 1)


def _running(p, seconds: float = 1.0) -> None:
    """Wait until the command's main() runs, then ``seconds`` more: mid-run."""
    assert _wait_for(lambda: _handles_sigterm(p.pid) or p.poll() is not None)
    time.sleep(seconds)
    assert p.poll() is None, p.communicate()[1]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_run_with_output_interrupted_leaves_no_file(tmp_path, sig):
    _long_cycle(tmp_path, hours=48.0)  # (about 1 s per 6 h of cycle: still running when the signal comes)
    p, mark = _start(["run", "series_hev", "long.csv", "-o", "ts.parquet", "--strategy", "ecms"], tmp_path)
    _running(p)
    _interrupted(p, mark, sig)
    assert not (tmp_path / "ts.parquet").exists() and not list(tmp_path.glob(".ts.parquet*"))


def test_report_interrupted_leaves_no_file(tmp_path):
    _long_cycle(tmp_path)
    p, mark = _start(["report", "series_hev", "long.csv", "-o", "r.html"], tmp_path)
    _running(p)
    _interrupted(p, mark, signal.SIGINT)
    assert not (tmp_path / "r.html").exists() and not list(tmp_path.glob(".r.html*"))


def test_range_interrupted(tmp_path):
    p, mark = _start(["range", "compact_bev", "--cycle", "wltc_class3b", "--format", "json"], tmp_path)
    _running(p, 0.3)
    _interrupted(p, mark, signal.SIGTERM)


# ------------------------------------------------------------------------------------ outputs


def _run(args, cwd):
    return subprocess.run([*fuzzing.qsim_command(), *args], cwd=cwd, capture_output=True, text=True, timeout=120,
                          check=False)


def _one_error(res) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1 and len(lines) == 1 and lines[0].startswith("Error: "), res.stderr
    return lines[0]


def test_a_fifo_is_refused_and_stays_a_fifo(tmp_path):
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    line = _one_error(_run(["run", "compact_bev", "udds", "-o", str(fifo)], tmp_path))
    assert "FIFO" in line
    assert fifo.is_fifo()


def test_a_socket_is_refused_and_stays_a_socket(tmp_path):
    path = tmp_path / "out.parquet"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.bind(str(path))
        line = _one_error(_run(["run", "compact_bev", "udds", "-o", str(path)], tmp_path))
        assert "socket" in line
        assert path.is_socket()
    finally:
        s.close()


def test_a_folder_is_refused(tmp_path):
    (tmp_path / "d.csv").mkdir()
    res = _run(["run", "compact_bev", "udds", "-o", "d.csv"], tmp_path)  # (click's own check: a usage error)
    assert res.returncode == 2 and fuzzing.judge(fuzzing.Case("x", [], tmp_path), 2, res.stdout, res.stderr) is None
    assert "directory" in res.stderr.strip().splitlines()[-1]
    assert (tmp_path / "d.csv").is_dir()


def test_a_symlink_is_written_through(tmp_path):
    target = tmp_path / "real.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    res = _run(["run", "compact_bev", "udds", "-o", "link.csv"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert link.is_symlink() and os.readlink(link) == str(target)  # the link stays
    assert target.read_text().startswith("time_s,")  # the file it points to is replaced (a plain CSV)


def test_a_failed_run_replaces_nothing(tmp_path):
    old = tmp_path / "ts.csv"
    old.write_text("keep me\n")
    (tmp_path / "bad.csv").write_text("time_s,speed_mps\n0,0\n1,1e300\n")
    _one_error(_run(["run", "compact_bev", "bad.csv", "-o", "ts.csv"], tmp_path))
    assert old.read_text() == "keep me\n"
