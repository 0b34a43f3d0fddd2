"""Flow ``ingest``: a cruise folder (or a folder of cruises) into its store, and, when asked, a ``process``
run for every dive that the ingest made ready (its COMPLETE marker appeared, or it got new files after
it), for work pools (``deploy/prefect.yaml``). ``watch`` serves the watcher's tick
(``crustflow.products.watch``) on an interval from the ship's incoming folder. Wiring only."""
from __future__ import annotations

import datetime
import functools
import logging
from pathlib import Path
from typing import Any, Optional

from prefect import flow, task

from crustflow.products.lifecycle import log_to, sigterm_stops, stopped
from crustflow.products.watch import Watcher, WatchOptions, process_here, process_on_threads
from crustflow.products.watch import run as run_watch
from crustflow.stages.ingest import ingest as ingest_folder
from crustflow.stages.ingest import is_cruise_folder

log = logging.getLogger("crustflow.watch")


@task(name="ingest-folder", retries=3, retry_delay_seconds=[2, 10, 30])
def ingest_task(incoming: str, store: str, wait_s: float) -> list[dict[str, Any]]:
    return [{**r.as_dict(), "ready": r.ready_dives()} for r in ingest_folder(incoming, store, wait_s=wait_s)]


@flow(name="ingest")
def ingest(incoming: str, store: str, process_ready: bool = False,
           process_deployment: str = "process/process-on-demand", wait_s: float = 60.0) -> list[dict[str, Any]]:
    """Ingest ``incoming`` into ``store``; with ``process_ready`` start the process deployment for ready dives."""
    reports = ingest_task(incoming, store, wait_s)
    if process_ready:
        from prefect.deployments import run_deployment

        for report in reports:
            if report["ready"]:
                run_deployment(process_deployment, parameters={"store": report["store"], "dives": report["ready"]},
                               timeout=0, as_subflow=False)
    return reports


def _process_on_dask(store: str, dives: list[str], model_path: str, workers: Optional[int] = None) -> dict[str, Any]:
    """How the served watcher (or ``watch --workers``) processes a dive: the ``process`` flow's sections on a local
    cluster (of ``workers``) or the configured one."""
    from .process import run_process     # here, not at the top: a tick with nothing to process need not load it

    return run_process(store, dives, model=model_path, workers=workers)


def _process_run(sequential: bool, workers: Optional[int], default):
    """The watcher's ``process``: section after section, on a local cluster of ``workers``, else ``default``."""
    if sequential:
        return process_here
    return functools.partial(_process_on_dask, workers=workers) if workers else default


def _options(every_s: float, settings: dict[str, Any], pid: Optional[int] = None, claim: bool = True) -> WatchOptions:
    return WatchOptions(every_s=every_s, pid=pid, claim=claim, **settings)


# settings of the served tick's run, not of the watcher (WatchOptions)
RUN_SETTINGS = ("sequential", "workers", "log_file", "verbose")


def _split(settings: Optional[dict[str, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(WatchOptions fields, the run's own settings)."""
    settings = dict(settings or {})
    return settings, {key: settings.pop(key, None) for key in RUN_SETTINGS}


@flow(name="watch")
def watch_tick(incoming: str, store: str, every_s: float, settings: Optional[dict[str, Any]] = None,
               watcher_pid: Optional[int] = None) -> list[dict[str, Any]]:
    """One tick of the watcher (ingest, train, process what is due); a failed dive is recorded, never raised.
    ``settings`` are :class:`crustflow.products.watch.WatchOptions` fields, ``sequential`` (process in the
    tick's run, section after section), ``log_file`` and ``verbose`` (the watcher's log, which this run
    appends to); ``watcher_pid`` is the serving process."""
    options, run = _split(settings)
    log_to(run["log_file"], bool(run["verbose"]))
    process_run = _process_run(bool(run["sequential"]), run["workers"], _process_on_dask)
    watcher = Watcher(incoming, store, _options(every_s, options, watcher_pid, claim=False), process=process_run)
    return watcher.tick()


def watch(incoming: str, store: str, every_s: float, settings: Optional[dict[str, Any]] = None) -> None:
    """Serve ``watch`` every ``every_s`` seconds (one tick at a time: a tick still processing makes the next
    one cancelled, not queued) and ``process`` on demand, until Ctrl-C or SIGTERM.

    Needs a Prefect server (``PREFECT_API_URL``): its scheduler makes the interval runs. The state of each
    dive lives in the store, so a failed run changes nothing for the next; this process holds the store's
    watch lock and is the pid the heartbeat names.
    """
    import os

    from prefect import serve
    from prefect.client.schemas.objects import ConcurrencyLimitConfig, ConcurrencyLimitStrategy
    from prefect.types.entrypoint import EntrypointType

    from .process import process

    holder = Watcher(incoming, store, _options(every_s, _split(settings)[0]))
    if is_cruise_folder(Path(incoming)):
        holder.claim(Path(store))
    one_at_a_time = ConcurrencyLimitConfig(limit=1, collision_strategy=ConcurrencyLimitStrategy.CANCEL_NEW)
    # Each run imports its flow as ``flows.ingest`` / ``flows.process``: from a file path Prefect would load the
    # file as a top-level module (``ingest``), and the dask workers of the run could not unpickle its tasks
    # (``No module named 'ingest.listeners'``): they left the cluster one after another, and the run hung.
    by_module = EntrypointType.MODULE_PATH
    try:
        with sigterm_stops() as stop:
            serve(watch_tick.to_deployment(name="watch-every", interval=datetime.timedelta(seconds=every_s),
                                           concurrency_limit=one_at_a_time, entrypoint_type=by_module,
                                           parameters={"incoming": incoming, "store": store, "every_s": every_s,
                                                       "settings": settings or {}, "watcher_pid": os.getpid()}),
                  process.to_deployment(name="process-on-demand", entrypoint_type=by_module),
                  print_starting_message=False)
            if stop.requested:                  # serve returns on SIGTERM, once it has stopped its runs
                log.info("stopping (%s)", stop.why)
    except BaseException as exc:                # Ctrl-C, SIGTERM, or what serve raised for them
        if not stop.stops(exc):
            raise
        log.info("stopping (%s)", stop.why)
    finally:
        holder.close()
        stopped()


def watch_without_server(incoming: str, store: str, every_s: float, settings: Optional[dict[str, Any]] = None, *,
                         sequential: bool = False, workers: Optional[int] = None, ticks: Optional[int] = None) -> None:
    """The same ticks without a Prefect server, in this process: each dive's processing on a thread per core of
    this process, as ``crustflow process`` runs (no cluster started per tick, #18); on a local dask cluster of
    ``workers``; or, ``sequential``, section after section."""
    watcher = Watcher(incoming, store, _options(every_s, settings or {}),
                      process=_process_run(sequential, workers, process_on_threads))
    if is_cruise_folder(Path(incoming)):
        watcher.claim(Path(store))          # a second watcher of the store stops here, with the holder named
    run_watch(watcher, ticks=ticks)
