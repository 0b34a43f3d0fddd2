# Prefect deployments of crustflow for a work pool (`prefect deploy --all` from the repository root).
#
# A process work pool on the machine that sees the stores:
#   prefect work-pool create crustflow --type process
#   prefect worker start --pool crustflow
# Paths below are examples: set them to where the ship's files arrive and where stores live.
name: crustflow
prefect-version: 3.0.0

build: null
push: null
pull:
  - prefect.deployments.steps.set_working_directory:
      directory: /opt/crustflow          # a checkout of this repository, installed (`make venv`)

deployments:
  - name: ingest-every
    description: Ingest new and re-sent ship files every five minutes; process dives once COMPLETE.
    entrypoint: flows.ingest.ingest
    parameters:
      incoming: /data/incoming/CRUISE01
      store: /data/stores/CRUISE01.zarr
      process_ready: true
      process_deployment: process/process-on-demand
    schedules:
      - interval: 300
    work_pool:
      name: crustflow
      work_queue_name: ingest

  - name: process-on-demand
    description: Per section visual -> acoustic -> fusion on the dask cluster, then maps and summary.
    entrypoint: flows.process.process
    parameters:
      store: /data/stores/CRUISE01.zarr
    work_pool:
      name: crustflow
      work_queue_name: process
      job_variables:
        env:
          # an existing cluster (deploy/dask-slurm.yaml or deploy/dask-kubernetes.yaml); unset = local cluster
          CRUSTFLOW_DASK_SCHEDULER: tcp://dask-scheduler.example:8786

  - name: train-on-demand
    description: Model selection and training on a labelled dive.
    entrypoint: flows.train.train
    parameters:
      store: /data/stores/CRUISE01.zarr
      dive: CRUISE01-D01
    work_pool:
      name: crustflow
      work_queue_name: process
