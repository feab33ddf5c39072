"""Start Dask workers as SLURM jobs (dask-jobqueue) and keep their scheduler running for qsim.

Run it on the login node (it submits the worker jobs with ``sbatch`` and hosts the scheduler on
port 8786), then point ``qsim sweep --scheduler tcp://<login node>:8786`` at it; see docs/sweeps.md,
"On a SLURM cluster". Ctrl-C (or the end of the ``--hours``) cancels the jobs.

    pip install 'qsim-vehicle[cluster]'            # dask.distributed, fsspec, dask-jobqueue
    python examples/cluster/slurm_cluster.py --jobs 8 --cores 32 --queue compute --account myproject
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=4, help="SLURM jobs (one node each)")
    ap.add_argument("--cores", type=int, default=32, help="cores per job: one single-threaded worker per core")
    ap.add_argument("--memory", default="64GB", help="memory per job (a qsim worker needs about 0.5 GB)")
    ap.add_argument("--queue", default=None, help="partition (#SBATCH -p)")
    ap.add_argument("--account", default=None, help="account (#SBATCH -A)")
    ap.add_argument("--walltime", default="04:00:00")
    ap.add_argument("--port", type=int, default=8786)
    ap.add_argument("--hours", type=float, default=4.0, help="how long to keep the cluster")
    args = ap.parse_args()

    from dask_jobqueue import SLURMCluster

    cluster = SLURMCluster(
        cores=args.cores, processes=args.cores,  # one process per core, one thread each (qsim's passes hold the GIL)
        memory=args.memory, queue=args.queue, account=args.account, walltime=args.walltime,
        local_directory=os.environ.get("TMPDIR", "/tmp"),
        scheduler_options={"port": args.port, "dashboard_address": ":8787"},
        job_extra_directives=["--exclusive"],
    )
    cluster.scale(jobs=args.jobs)
    print(f"scheduler: {cluster.scheduler_address}  (qsim sweep … --scheduler {cluster.scheduler_address})", flush=True)
    print(cluster.job_script(), flush=True)
    try:
        time.sleep(args.hours * 3600)
    except KeyboardInterrupt:
        pass
    finally:
        cluster.close()


if __name__ == "__main__":
    main()
