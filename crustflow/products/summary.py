"""The cruise summary: computed from the stored results in one place and written to ``summary.json`` by
one function (``crustflow process`` after its last wave, ``crustflow summary``, the report)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

from ..fusion.estimates import cruise_estimate, transect_estimate
from ..pipeline import run_waves
from ..stages.fusion import dive_results
from ..store import CruiseStore, StoreLock, atomic_write_text, processed_dives


def cruise_summary(store: CruiseStore, dives: list[str] | None = None) -> dict[str, Any]:
    """Per-transect rows and the cruise estimate of ``dives`` (default: all) from their fused results."""
    config = store.config()
    per_dive = []
    for dive in dives or store.dives():
        cells, windows = dive_results(store, dive)
        per_dive.append(transect_estimate(dive, cells, windows, store.track_length_m(dive), config))
    samples = store.samples()
    return cruise_estimate(per_dive, None if samples is None else samples.load(), config)


def write_summary(facts: dict[str, Any], path: Path) -> Path:
    """The one writer of a ``summary.json`` (the store's, or a copy beside a report)."""
    atomic_write_text(Path(path), json.dumps(facts, indent=1, default=float))
    return Path(path)


def summarise_store(store: CruiseStore) -> dict[str, Any]:
    """The summary of every fully processed dive, written to the store's ``summary.json``."""
    facts = cruise_summary(store, processed_dives(store))
    write_summary(facts, store.summary_path)
    return facts


def process_cruise(store: CruiseStore, dives: list[str] | None = None, *, model: str | None = None,
                   rerun_failed: bool = True, progress: Callable[[dict[str, Any]], None] | None = None,
                   run_stage: Callable | None = None) -> dict[str, Any]:
    """Every stage of every section and the dives' maps (``crustflow.pipeline.run_waves``), then the
    cruise summary when no section failed (None otherwise). One run at a time per store (the process lock)."""
    with StoreLock(store.path, what="process"):
        result = run_waves(store, dives, model=model, rerun_failed=rerun_failed, progress=progress,
                           run_stage=run_stage)
        result["summary"] = summarise_store(store) if not result["failures"] else None
        store.consolidate()                           # other readers see this run's results
    return result
