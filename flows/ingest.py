"""Flow ``ingest``: a cruise folder (or a folder of cruises) into its store, and, when asked, a ``process``
run for every dive that the ingest made ready (its COMPLETE marker appeared, or it got new files after
it). ``watch`` serves it on an interval from the ship's incoming folder. Wiring only."""
from __future__ import annotations

import datetime
from typing import Any, Optional

from prefect import flow, task

from crustflow.stages.ingest import ingest as ingest_folder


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


def watch(incoming: str, store: str, every_s: float, *, process_ready: bool = True) -> None:
    """Serve ``ingest`` every ``every_s`` seconds and ``process`` on demand, until interrupted.

    Needs a Prefect server (``PREFECT_API_URL``): its scheduler makes the interval runs.
    """
    from prefect import serve

    from .process import process     # here, not at the top: a served ingest run need not load the cluster code

    serve(ingest.to_deployment(name="ingest-every", interval=datetime.timedelta(seconds=every_s),
                               parameters={"incoming": incoming, "store": store, "process_ready": process_ready}),
          process.to_deployment(name="process-on-demand"), print_starting_message=False)


def watch_without_server(incoming: str, store: str, every_s: float, *, process_ready: bool = True,
                         ticks: Optional[int] = None, say=print) -> None:
    """The same loop without a Prefect server: ingest, process what became ready, sleep, again."""
    import time

    from .process import run_process

    tick = 0
    while ticks is None or tick < ticks:
        started = time.monotonic()
        for report in ingest_folder(incoming, store, wait_s=60.0):
            say(f"{datetime.datetime.now():%H:%M:%S} {report.store}: {len(report.ingested)} ingested, "
                f"{len(report.pending)} pending, {len(report.quarantined)} quarantined")
            if process_ready and report.ready_dives():
                say(f"processing {', '.join(report.ready_dives())}")
                run_process(report.store, report.ready_dives())
        tick += 1
        time.sleep(max(0.0, every_s - (time.monotonic() - started)))
