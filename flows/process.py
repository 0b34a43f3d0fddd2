"""Flow ``process``: every section of a cruise (or of chosen dives), visual -> acoustic -> fusion, one
Prefect task per section and stage on a dask cluster, then the dives' maps and the cruise summary.

Wiring only: the work is ``crustflow.pipeline.process_section``; tasks get a store path, a dive and a
section number, never arrays; each task's result is the section's record. The cluster is chosen when a
run starts (its ``scheduler`` parameter, else ``CRUSTFLOW_DASK_SCHEDULER`` in the run's environment, else a
local cluster that the run starts and closes itself, also on Ctrl-C or SIGTERM), never at import.
"""
from __future__ import annotations

import contextlib
import os
from typing import Any, Callable, Iterator, Optional

from prefect import flow
from prefect.futures import as_completed

from crustflow.pipeline import batches, on_dask
from crustflow.products.lifecycle import interrupts_deferred
from crustflow.products.summary import process_cruise
from crustflow.store import CruiseStore, StoreLock

from . import listeners
from .tasks import sections_task


def _on_dask(store: str) -> Callable:
    def run(stage: str, work: list[tuple[str, int]], model_path: str, planned=None):
        # tasks get a store path, a dive and section numbers (their inputs are found again by the task): Prefect
        # hashes a task's parameters for its cache key and shows them in the UI
        futures = [sections_task.submit(store, dive, ks, stage, model_path)
                   for dive, ks in batches(CruiseStore(store), work)]
        for future in as_completed(futures):
            yield from future.result()

    return run


def local_cluster(workers: Optional[int] = None, env: Optional[dict[str, str]] = None):
    """A LocalCluster sized to this machine: one single-threaded worker process per core (or ``workers``), the
    memory shared out between them; its workers get ``env`` on top of this process's environment. A context
    manager: closed on the way out, Ctrl-C and SIGTERM included, so no worker outlives the run."""
    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                        host="127.0.0.1", env={**kernel_threads(n), **(env or {})})


def kernel_threads(workers: int) -> dict[str, str]:
    """The environment that gives each of ``workers`` local worker processes its share of the cores for numba's
    parallel kernels (numba's default is every core in every process: two workers on 2 cores ran 4 kernel threads
    at once, #18); nothing when ``NUMBA_NUM_THREADS`` is set already (the workers inherit it)."""
    if "NUMBA_NUM_THREADS" in os.environ:
        return {}
    return {"NUMBA_NUM_THREADS": str(max(1, (os.cpu_count() or 1) // workers))}


@contextlib.contextmanager
def _scheduler(scheduler: Optional[str], workers: Optional[int] = None,
               worker_env: Optional[dict[str, str]] = None) -> Iterator[str]:
    """The address of ``scheduler`` (tcp://HOST:PORT), else of a :func:`local_cluster` owned here."""
    if scheduler:
        yield scheduler
        return
    with contextlib.ExitStack() as stack:
        with interrupts_deferred():        # an interrupt while it starts would leave its workers running
            cluster = stack.enter_context(local_cluster(workers, worker_env))
        yield cluster.scheduler_address


def _check_free(store: str) -> None:
    """A store in use fails here, before a server or a cluster starts (the run takes the lock itself)."""
    with StoreLock(store, what="process"):
        pass


def _sections_on(address: str, store: str, dives: Optional[list[str]], model: Optional[str],
                 rerun_failed: bool) -> dict[str, Any]:
    from prefect_dask import DaskTaskRunner

    runner = DaskTaskRunner(address=address)     # a client of the cluster: the cluster's owner closes it
    return process_sections.with_options(task_runner=runner)(str(store), dives, model, rerun_failed)


@flow(name="process-sections")
def process_sections(store: str, dives: Optional[list[str]], model: Optional[str], rerun_failed: bool) -> dict[str, Any]:
    """Every section on the flow's dask task runner, then the maps and the summary."""
    return process_cruise(CruiseStore(store), dives or None, model=model, rerun_failed=rerun_failed,
                          progress=listeners.notify, run_stage=_on_dask(store))


@flow(name="process")
def process(store: str, dives: Optional[list[str]] = None, model: Optional[str] = None,
            rerun_failed: bool = True, scheduler: Optional[str] = None) -> dict[str, Any]:
    """Process a cruise store; sections already done with the same inputs are skipped. Served or deployed,
    it runs on ``scheduler``, else on ``CRUSTFLOW_DASK_SCHEDULER`` of its environment, else a local cluster."""
    _check_free(store)
    with _scheduler(scheduler or os.environ.get("CRUSTFLOW_DASK_SCHEDULER")) as address:
        return _sections_on(address, store, dives, model, rerun_failed)


def run_process(store: str, dives: Optional[list[str]] = None, *, model: Optional[str] = None,
                scheduler: Optional[str] = None, workers: Optional[int] = None, rerun_failed: bool = True,
                progress: Optional[Callable[[dict[str, Any]], None]] = None,
                prefect: Optional[bool] = None) -> dict[str, Any]:
    """Run the sections on the chosen cluster, with ``progress`` called for every section record: as the Prefect
    flow when a Prefect server is configured (``PREFECT_API_URL``) or ``prefect`` is true (then, without a server,
    a temporary one for the run), else the same waves straight on dask, without the seconds a temporary
    Prefect server takes to start (issue #18)."""
    if prefect is None:
        prefect = bool(os.environ.get("PREFECT_API_URL"))
    if not prefect:
        return run_on_dask(store, dives, model=model, scheduler=scheduler, workers=workers,
                           rerun_failed=rerun_failed, progress=progress)
    _check_free(store)
    if progress:
        listeners.LISTENERS.append(progress)
    try:
        with _one_server() as api_env, _scheduler(scheduler, workers, worker_env=api_env) as address:
            return _sections_on(address, store, dives, model, rerun_failed)
    finally:
        if progress:
            listeners.LISTENERS.remove(progress)


def run_on_dask(store: str, dives: Optional[list[str]] = None, *, model: Optional[str] = None,
                scheduler: Optional[str] = None, workers: Optional[int] = None, rerun_failed: bool = True,
                progress: Optional[Callable[[dict[str, Any]], None]] = None) -> dict[str, Any]:
    """The waves on a dask cluster without Prefect: the one at ``scheduler``, else a local one sized like
    :func:`local_cluster` (a worker process per core, single-threaded)."""
    from distributed import Client

    @contextlib.contextmanager
    def cluster():                        # started by process_cruise once it holds the store's process lock
        with _scheduler(scheduler, workers) as address, Client(address) as client:
            yield on_dask(client, str(store))

    return process_cruise(CruiseStore(store), dives or None, model=model, rerun_failed=rerun_failed,
                          progress=progress, runner=cluster)


# Prefect's default (20 s) is too short for a loaded 2-core machine; a run that cannot start its server fails
SERVER_START_TIMEOUT_S = 120


@contextlib.contextmanager
def _one_server() -> Iterator[dict[str, str]]:
    """Without ``PREFECT_API_URL``, one temporary Prefect server for the run (``flows.server``: it stops when
    this process dies, even of SIGKILL); yields the environment the workers of a local cluster get (the
    server's address), so that they report their task runs to it instead of each starting a temporary
    server of its own. Workers of an existing cluster need ``PREFECT_API_URL`` set where they start, to a
    server they can reach (deploy/README.md)."""
    if os.environ.get("PREFECT_API_URL"):
        yield {}
        return
    from prefect.settings import PREFECT_API_URL, PREFECT_LOGGING_TO_API_ENABLED, temporary_settings

    from .server import temporary_server

    with temporary_server(SERVER_START_TIMEOUT_S) as api_url:
        # the server goes with the run: its logs would be sent after it stopped
        with temporary_settings(updates={PREFECT_API_URL: api_url, PREFECT_LOGGING_TO_API_ENABLED: False}):
            yield {"PREFECT_API_URL": api_url, "PREFECT_LOGGING_TO_API_ENABLED": "false"}
