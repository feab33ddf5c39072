"""The cluster recipes of docs/sweeps.md: the files they run exist, parse, and use only options
that `qsim sweep` and `dask` have."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from qsim.cli.sweep import sweep as sweep_cmd

ROOT = Path(__file__).resolve().parents[2]
CLUSTER = ROOT / "examples" / "cluster"


def _sweep_options() -> set[str]:
    return {o for p in sweep_cmd.params for o in (*p.opts, *p.secondary_opts)}


def test_the_kubernetes_manifests_parse_and_run_existing_commands():
    yaml = pytest.importorskip("yaml")
    docs = [d for f in ("qsim-dask.yaml", "qsim-sweep-job.yaml")
            for d in yaml.safe_load_all((CLUSTER / f).read_text())]
    kinds = sorted((d["kind"], d["metadata"]["name"]) for d in docs)
    assert kinds == [("Deployment", "qsim-dask-scheduler"), ("Deployment", "qsim-dask-worker"),
                     ("Job", "qsim-sweep"), ("Service", "qsim-dask-scheduler")]
    commands = {d["metadata"]["name"]: d["spec"]["template"]["spec"]["containers"][0]["command"]
                for d in docs if d["kind"] in ("Deployment", "Job")}
    assert commands["qsim-dask-scheduler"][:2] == ["dask", "scheduler"]
    worker = commands["qsim-dask-worker"]
    assert worker[:3] == ["dask", "worker", "tcp://qsim-dask-scheduler:8786"] and worker[3:5] == ["--nthreads", "1"]
    job = commands["qsim-sweep"]
    assert job[:2] == ["qsim", "sweep"]
    assert {a for a in job if a.startswith("-")} <= _sweep_options()
    assert job[job.index("--scheduler") + 1] == "tcp://qsim-dask-scheduler:8786" and "--resume" in job


def test_the_slurm_script_and_the_documented_commands_use_existing_options():
    tree = ast.parse((CLUSTER / "slurm_cluster.py").read_text())
    assert any(isinstance(n, ast.ImportFrom) and n.module == "dask_jobqueue" for n in ast.walk(tree))
    doc = (ROOT / "docs" / "sweeps.md").read_text()
    section = doc[doc.index("### Sweeps beyond one machine"):doc.index("#### Throughput on two local workers")]
    for block in re.findall(r"```\n(.*?)```", section, flags=re.DOTALL):
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            if line.strip().startswith("qsim sweep"):
                opts = {t for t in line.split("#")[0].split() if t.startswith("--")}
                assert opts <= _sweep_options(), line
            if "examples/cluster/" in line:
                for f in re.findall(r"examples/cluster/[\w.-]+", line):
                    assert (ROOT / f).is_file(), f
