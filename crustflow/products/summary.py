"""The cruise summary: computed from the stored results in one place and written to ``summary.json`` by
one function (``crustflow process`` after its last wave, ``crustflow summary``, the report)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

from ..errors import CrustflowError
from ..fusion.estimates import cruise_estimate, transect_estimate
from ..pipeline import run_waves, summary_key
from ..stages.fusion import dive_results
from ..stages.training import load_model
from ..store import (CruiseStore, StoreLock, atomic_write_text, processed_dives, read_product_record, read_record,
                     write_product_record)


def cruise_summary(store: CruiseStore, dives: list[str] | None = None) -> dict[str, Any]:
    """Per-transect rows and the cruise estimate of ``dives`` (default: all) from their fused results."""
    config = store.config()
    per_dive = []
    for dive in dives or store.dives():
        cells, windows = dive_results(store, dive)
        per_dive.append(transect_estimate(dive, cells, windows, store.track_length_m(dive), config))
    samples = store.samples()
    return cruise_estimate(per_dive, None if samples is None else samples.load(), config,
                           confusion=model_confusion(store, dives or store.dives()))


def model_confusion(store: CruiseStore, dives: list[str]) -> dict[str, Any] | None:
    """The held-out confusion matrix of the model that classified the dives (its CV dive's, else its test
    split's), with where it comes from; None when the sections used several models or the model is gone."""
    used = {(read_record(store, d, "visual", k) or {}).get("model") or ""
            for d in dives for k in range(store.n_sections(d))} - {""}
    if len(used) != 1:
        return None
    model_id = used.pop()
    try:
        meta = load_model(store, model_id.split("@")[0]).metadata
    except CrustflowError:
        return None
    scores = meta.get("scores") or {}
    which = "cv" if (scores.get("cv") or {}).get("confusion") and not meta.get("cv_is_test_split") else "test"
    confusion = (scores.get(which) or {}).get("confusion")
    if not confusion:
        return None
    return {"confusion": confusion, "model": model_id,
            "validated_on": meta.get("cv_dive") if which == "cv" else f"test split of {meta.get('training_dive')}",
            "selection": (meta.get("selection") or {}).get("note")}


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
        result["summary"] = None if result["failures"] else _summary_once(store)
    return result


def _summary_once(store: CruiseStore) -> dict[str, Any]:
    """The store's summary, computed again only when what it is made from changed since it was written."""
    key = summary_key(store)
    if read_product_record(store, "summary") == key and store.summary_path.exists():
        return json.loads(store.summary_path.read_text())
    facts = summarise_store(store)
    write_product_record(store, "summary", None, key)
    return facts
