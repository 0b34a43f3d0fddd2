"""Flow ``report``: the survey report of a processed store. Wiring only."""
from __future__ import annotations

from prefect import flow

from crustflow.store import CruiseStore
from crustflow.report import build_report


@flow(name="report")
def report(store: str, out: str) -> str:
    """Write ``out/report.html`` and its figures; returns the report's path."""
    return str(build_report(CruiseStore(store), out))
