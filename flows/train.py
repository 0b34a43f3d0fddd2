"""Flow ``train``: model selection and training on a labelled dive (its fits run as dask tasks). Wiring only."""
from __future__ import annotations

from typing import Optional

from prefect import flow

from crustflow.stages.training import train_model
from crustflow.store import CruiseStore


@flow(name="train")
def train(store: str, dive: str, cv_dive: Optional[str] = None, name: Optional[str] = None, search: str = "quick",
          scheduler: str = "processes", seed: int = 0) -> str:
    """Train and store a classifier; returns the model's name."""
    model = train_model(CruiseStore(store), dive, cv_dive=cv_dive, name=name, search=search, seed=seed,
                        scheduler=scheduler)
    return model.metadata["name"]
