"""The Prefect tasks the flows map over dask. They live apart from the flows' own state (listeners,
clusters) because dask ships a task with what its module holds, and that state cannot travel."""
from __future__ import annotations

from typing import Any

from prefect import task

from crustflow import pipeline


@task(name="sections", retries=3, retry_delay_seconds=[2, 10, 30],
      task_run_name="{stage}/{dive}/from-s{sections[0]}")
def sections_task(store: str, dive: str, sections: list[int], stage: str, model: str) -> list[dict[str, Any]]:
    """One stage of a batch of a dive's sections (``pipeline.batches``); an OSError (store IO) is retried with
    backoff (sections already done by then are skipped by their records), bad data is recorded."""
    return pipeline.process_sections(store, dive, sections, stage, model=model)
