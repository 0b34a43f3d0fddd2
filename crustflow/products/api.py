"""The Python API at the package top: ``crustflow.ingest``, ``train``, ``process``, ``summary`` and
``open_results``. Each is one call into the module that does the work, taking a store path (or a
:class:`~crustflow.store.CruiseStore`) and returning plain Python or xarray objects."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import xarray as xr

from ..stages.acoustic import open_section_pings
from ..stages.fusion import dive_results
from ..stages.ingest import ingest as _ingest
from ..stages.training import train_model
from ..store import CruiseStore, has_pings
from .summary import cruise_summary, process_cruise

StoreLike = str | Path | CruiseStore


def _store(store: StoreLike) -> CruiseStore:
    return store if isinstance(store, CruiseStore) else CruiseStore(store)


def ingest(incoming: str | Path, store: str | Path, *, settle_s: float = 2.0, wait_s: float = 0.0) -> list[dict[str, Any]]:
    """Ingest a cruise folder (or a folder of cruises) into ``store``, as ``crustflow ingest``; one report per
    cruise (ingested, replaced, pending, quarantined, warnings...)."""
    return [r.as_dict() for r in _ingest(incoming, store, settle_s=settle_s, wait_s=wait_s)]


def train(store: StoreLike, dive: str, *, cv_dive: str | None = None, name: str | None = None, search: str = "quick",
          seed: int = 0, scheduler: Any = "processes") -> dict[str, Any]:
    """Select and train the classifier on labelled ``dive``, as ``crustflow train``; the model's metadata
    (name, features, kernel, scores)."""
    return train_model(_store(store), dive, cv_dive=cv_dive, name=name, search=search, seed=seed,
                       scheduler=scheduler).metadata


def process(store: StoreLike, dives: list[str] | None = None, *, model: str | None = None,
            rerun_failed: bool = True) -> dict[str, Any]:
    """Every stage of every section, the maps and the summary, in this process (``crustflow process
    --sequential``; the command line runs the same on a dask cluster). Returns the run's result with its
    ``failures`` and ``summary`` (None when a section failed)."""
    return process_cruise(_store(store), dives, model=model, rerun_failed=rerun_failed)


def summary(store: StoreLike, dives: list[str] | None = None) -> dict[str, Any]:
    """The estimates, as ``crustflow summary --json``."""
    return cruise_summary(_store(store), dives)


def open_results(store: StoreLike, dive: str) -> xr.DataTree:
    """A processed dive's results as an xarray DataTree: ``cells`` (fused 0.1 m cells), ``windows`` (the
    moving window at each ping), ``pings`` (thickness per ping) and ``maps`` (the 0.5 m maps, as
    :meth:`CruiseStore.open_maps` gives them: dims (x, y), both ascending; ``plot(x="x", y="y")`` draws them
    north up)."""
    cruise = _store(store)
    # the caller's own copies: the arrays dive_results shares within this process are read-only
    cells, windows = (ds.copy(deep=True) for ds in dive_results(cruise, dive))
    sections = [k for k in range(cruise.n_sections(dive)) if has_pings(cruise, dive, k)]
    pings = xr.concat([open_section_pings(cruise, dive, k) for k in sections], dim="ping",
                      combine_attrs="drop_conflicts") if sections else xr.Dataset()
    return xr.DataTree.from_dict({"cells": cells, "windows": windows, "pings": pings,
                                  "maps": cruise.open_maps(dive)}, name=dive)
