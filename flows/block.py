"""Flow ``block``: the geostatistical estimate of a survey block from a processed store. Wiring only."""
from __future__ import annotations

from prefect import flow

from crustflow.stages.block import run_block


@flow(name="block")
def block(store: str, polygon: str, cell_m: float | None = None, realisations: int | None = None,
          out: str | None = None) -> dict:
    """Write the block's maps, realisations, summary and figures; returns the summary."""
    return run_block(store, polygon, cell_m=cell_m, realisations=realisations, out=out)
