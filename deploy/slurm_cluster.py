"""Start a SLURM-backed dask cluster from deploy/dask-slurm.yaml and print its scheduler address.

    pip install dask-jobqueue
    python deploy/slurm_cluster.py --jobs 8        # 8 jobs x 4 workers
    crustflow process --store /data/stores/CRUISE01.zarr --scheduler tcp://LOGIN-NODE:8786

Keep it running while crustflow processes; Ctrl-C stops the cluster and releases the jobs.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path


def main() -> None:
    import dask.config
    import yaml
    from dask_jobqueue import SLURMCluster

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--jobs", type=int, default=4)
    parser.add_argument("--port", type=int, default=8786)
    args = parser.parse_args()
    dask.config.update(dask.config.config, yaml.safe_load((Path(__file__).parent / "dask-slurm.yaml").read_text()))
    cluster = SLURMCluster(scheduler_options={"port": args.port})
    cluster.scale(jobs=args.jobs)
    print(cluster.scheduler_address, flush=True)
    try:
        while True:
            time.sleep(60)
    except KeyboardInterrupt:
        cluster.close()


if __name__ == "__main__":
    main()
