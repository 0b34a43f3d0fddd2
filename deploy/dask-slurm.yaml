# dask-jobqueue configuration for a SLURM cluster: copy to ~/.config/dask/jobqueue.yaml on the login
# node, then start a scheduler and workers with deploy/slurm_cluster.py (or your own SLURMCluster).
# One worker process per job, one thread per process: crustflow's numba kernels use one core each,
# and a section needs well under 2 GiB (README, "Memory per worker").
jobqueue:
  slurm:
    name: crustflow-worker
    cores: 4                 # cores per job
    processes: 4             # worker processes per job (one thread each)
    memory: 16GiB            # per job: 4 GiB per worker
    walltime: "04:00:00"
    queue: compute           # your partition
    account: null            # your project, if the site requires one
    interface: null          # e.g. ib0 for InfiniBand
    local-directory: $TMPDIR
    job-extra-directives: []
    worker-extra-args: ["--lifetime", "3h50m", "--lifetime-stagger", "5m"]   # leave before walltime
    python: /opt/crustflow/.venv/bin/python
