"""The Prefect tasks the flows map over dask. They live apart from the flows' own state (listeners,
clusters) because dask ships a task with what its module holds, and that state cannot travel."""
from __future__ import annotations

from typing import Any

from prefect import task

from crustflow import pipeline


@task(name="section", retries=3, retry_delay_seconds=[2, 10, 30], task_run_name="{stage}/{dive}/s{section}")
def section_task(store: str, dive: str, section: int, stage: str, model: str) -> dict[str, Any]:
    """One stage of one section; an OSError (store IO) is retried with backoff, bad data is recorded."""
    return pipeline.process_section(store, dive, section, stage, model=model)
