"""Where ``crustflow process`` runs a cruise's sections: in this process (one after another, or on a thread
per core) or on a dask cluster, chosen before anything is started (issue #18).

Unless a cluster is asked for (``--scheduler``, ``--workers``, ``--prefect``), a run goes on a thread per core of
this process, whatever its size. A local dask cluster costs 10-40 s of CPU before its first section (a nanny and
a worker process per core, each importing the science and loading the numba kernels again), and its sections
cost more (each worker reads its inputs again); the threads share one import and one set of kernels. Measured
on 2 idle cores (session 4, ``benchmarks/RESULTS.md``): a full-rate dive-hour took 54.1 s wall / 71 s CPU on
threads against 88.2 s / 145 s on the local cluster; a 10-minute dive took 16.8 s on threads. The first session-4
version kept the cluster above 30 min of dive, an estimate the dive-hour measurement overturned. On many cores a
cluster may scale better than threads that share the GIL-bound parts (not measured here): ``--workers N``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

from ..pipeline import Planned, batches, in_this_thread, process_sections
from ..store import CruiseStore


@dataclass(frozen=True)
class Mode:
    """How a run executes: ``kind`` is "sequential", "threads" or "cluster"; ``why`` says it, and ``automatic``
    tells the automatic choice (said in the output) from one asked for."""
    kind: str
    threads: int = 1
    why: str = ""
    automatic: bool = False


def choose(*, pending_stages: int, pending_dive_s: float, sequential: bool = False, cluster_asked: bool = False,
           cores: int | None = None) -> Mode:
    """The mode of a run with ``pending_stages`` stages of sections left, covering ``pending_dive_s`` seconds of
    dive (``crustflow.pipeline.pending_work``)."""
    cores = cores or os.cpu_count() or 1
    if sequential:
        return Mode("sequential", why="--sequential")
    if pending_stages == 0:
        return Mode("sequential", why="everything is up to date")
    if cluster_asked:
        return Mode("cluster", why="a cluster was asked for")
    if cores > 1 and threadsafe_kernels():
        return Mode("threads", threads=cores, automatic=True,
                    why=f"{pending_dive_s / 60:.0f} min of dive to process: on {cores} threads of this process, "
                        f"no cluster (--workers N starts one)")
    return Mode("sequential", automatic=True, why=f"{pending_dive_s / 60:.0f} min of dive to process: in this process")


def threadsafe_kernels() -> bool:
    """Numba's parallel kernels made safe to call from several threads at once: its OpenMP or TBB threading
    layer (numba's own choice when one is installed; its workqueue layer aborts the process on a concurrent
    launch). False when this process already launched a kernel on another layer, which cannot change any more."""
    import numba

    try:
        return numba.threading_layer() in ("omp", "tbb")
    except ValueError:                 # no parallel kernel launched yet: the layer is still to be chosen
        numba.config.THREADING_LAYER = "threadsafe"
        return True


def in_threads(store: CruiseStore, workers: int) -> Callable:
    """Run a stage's batches (``crustflow.pipeline.batches``) on ``workers`` threads of this process: no
    cluster to start and no second import of the science. Nothing is pickled; a section's record is yielded as
    its batch finishes. On an interrupt the batches not started are dropped and the running ones finish (each
    writes its record whole), so a rerun redoes exactly what is missing."""
    def run(stage: str, work: list[tuple[str, int]], model_path: str, planned: Planned | None = None):
        from concurrent.futures import ThreadPoolExecutor, as_completed

        threads = workers if threadsafe_kernels() else 1       # never two kernels at once on numba's workqueue
        pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="crustflow-section",
                                  initializer=one_kernel_thread if threads > 1 else None)
        try:
            # one scheduler setting for the whole pool: dask.config.set is process-wide, not per thread
            with in_this_thread():
                futures = [pool.submit(process_sections, store, dive, ks, stage, model=model_path, planned=planned)
                           for dive, ks in batches(store, work)]
                for future in as_completed(futures):
                    yield from future.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    return run


def one_kernel_thread() -> None:
    """The numba kernels launched by the calling thread run on one thread (numba's setting is per thread): the
    sections' threads are the parallelism. Kernels parallel inside each of two threads on 2 cores cost ~2 s more
    CPU and ~5 s more wall time on a 10-minute dive (measured under load, #18); results do not depend on it (every
    prange loop writes its own items)."""
    import numba

    numba.set_num_threads(1)
