"""The per-section chain, visual -> acoustic -> fusion, and the records that make it resumable.

A section's stage reads its own inputs and, for the acoustic and fusion stages, the results of the
neighbouring sections within ``section_halo_m`` along track (the footprints of a section's pings and
the windows of its cells reach into them). So a dive is processed in three waves: every section's
visual stage, then every acoustic stage, then every fusion stage; within a wave the sections are
independent, which is what the flows parallelise (``flows/process.py``). Results are identical
whatever the section length, because cells are owned by the section of their nearest fix, acoustic
frames are cut by their own length (``acoustic_frame_m``) and fusion windows see their whole halo.

Every stage of every section ends by writing its record, last and atomically::

    records/<dive>/<stage>/s<k>.json   {"status": "done" | "failed", "key", "inputs", "error", ...}

``key`` hashes everything the result was computed from: the store parts it read (their names hash
the ship files' contents), the config hash, the model id, the crustflow version and the keys of
the upstream records. A stage whose record is done with the same key is skipped; anything else
(no record, failed, or a changed input) is computed again, so a rerun after a kill or a change
redoes exactly the affected sections.
"""
from __future__ import annotations

import hashlib
import json
import time
import traceback
from pathlib import Path
from typing import Any, Callable

import numpy as np
import xarray as xr

from . import __version__
from .config import Config
from .errors import CrustflowError
from .io.store import CruiseStore, atomic_write_text

STAGES = ("visual", "acoustic", "fusion")


# --- records ------------------------------------------------------------------
def record_path(store: CruiseStore, dive: str, stage: str, section: int) -> Path:
    return store.path / "records" / dive / stage / f"s{section:05d}.json"


def read_record(store: CruiseStore, dive: str, stage: str, section: int) -> dict[str, Any] | None:
    path = record_path(store, dive, stage, section)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError):          # unreadable: as if never written
        return None


def _write_record(store: CruiseStore, dive: str, stage: str, section: int, record: dict[str, Any]) -> None:
    atomic_write_text(record_path(store, dive, stage, section), json.dumps(record, indent=1, sort_keys=True))


def section_states(store: CruiseStore, dive: str) -> list[dict[str, Any]]:
    """Per section: the status of each stage (pending, done or failed with its error)."""
    n = store.sections(dive).sizes["section"]
    rows = []
    for k in range(n):
        row: dict[str, Any] = {"section": k}
        for stage in STAGES:
            rec = read_record(store, dive, stage, k)
            row[stage] = "pending" if rec is None else rec["status"]
            if rec and rec["status"] == "failed":
                row.setdefault("errors", {})[stage] = rec["error"]
        rows.append(row)
    return rows


# --- inputs and keys ----------------------------------------------------------
def neighbours(sections: xr.Dataset, s0: float, s1: float, halo_m: float) -> list[int]:
    """Sections whose along-track range comes within ``halo_m`` of [s0, s1]."""
    start, end = sections.s_start_m.values, sections.s_end_m.values
    return np.flatnonzero((end >= s0 - halo_m) & (start <= s1 + halo_m)).tolist()


def _section_span(sections: xr.Dataset, k: int) -> tuple[float, float, float, float]:
    t0, t1 = float(sections.t_start[k]), float(sections.t_end[k])
    return t0, t1, float(sections.s_start_m[k]), float(sections.s_end_m[k])


def _parts(store: CruiseStore, dive: str, kind: str, t0: float | None = None, t1: float | None = None) -> list[str]:
    return sorted(e["part"] for e in store._entries(dive, kind)
                  if t0 is None or (e.get("t_max", np.inf) >= t0 and e.get("t_min", -np.inf) <= t1))


def _upstream(store: CruiseStore, dive: str, stage: str, sections: list[int]) -> dict[str, str]:
    keys = {}
    for j in sections:
        rec = read_record(store, dive, stage, j)
        if rec is None or rec["status"] != "done":
            state = "not processed" if rec is None else f"failed ({rec['error'].splitlines()[0]})"
            raise CrustflowError(f"{dive} section {j}: its {stage} stage is {state}, needed by a neighbour")
        keys[str(j)] = rec["key"]
    return keys


def model_id(model) -> str:
    return f"{model.metadata.get('name', '')}@{model.metadata.get('created', '')}"


def stage_inputs(store: CruiseStore, dive: str, section: int, stage: str, model_ref: str | None = None) -> dict[str, Any]:
    """What the stage of a section is computed from (its key hashes this)."""
    config = store.config()
    sections = store.sections(dive)
    t0, t1, s0, s1 = _section_span(sections, section)
    common = {"stage": stage, "config_hash": config.config_hash(), "crustflow": __version__,
              "nav": _parts(store, dive, "nav"), "section": [t0, t1, s0, s1]}
    if stage == "visual":
        m = config.section_margin_s
        return {**common, "points": _parts(store, dive, "points", t0 - m, t1 + m), "model": model_ref}
    if stage == "acoustic":
        from .acoustic.process import _overlapping, frame_table

        frames = frame_table(store, dive, config)
        idx = _overlapping(frames.t_start, frames.t_end, t0, t1 if section < len(sections.section) - 1 else np.inf)
        if len(idx):
            f0, f1 = float(frames.t_start[idx[0]]), float(frames.t_end[idx[-1]])
            fs0, fs1 = float(frames.s_start_m[idx[0]]), float(frames.s_end_m[idx[-1]])
        else:
            f0, f1, fs0, fs1 = t0, t1, s0, s1
        near = neighbours(sections, fs0, fs1, config.section_halo_m)
        return {**common, "meta": _parts(store, dive, "meta"), "pings": _parts(store, dive, "pings", f0, f1),
                "visual": _upstream(store, dive, "visual", near)}
    if stage == "fusion":
        near = neighbours(sections, s0, s1, config.section_halo_m)
        return {**common, "visual": _upstream(store, dive, "visual", near),
                "acoustic": _upstream(store, dive, "acoustic", near)}
    raise CrustflowError(f"unknown stage {stage!r}; stages are {STAGES}")


def _key(inputs: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:20]


# --- the stages -----------------------------------------------------------------
def _visual(store: CruiseStore, dive: str, k: int, config: Config, model, inputs: dict) -> dict[str, Any]:
    from .visual.cells import section_cells
    from .visual.training import classify_cells, percent_cover, write_section_cells

    cells = classify_cells(section_cells(store, dive, k, config), model,
                           probabilities=model.calibration_coef is not None)     # models from `train` are calibrated
    write_section_cells(store, cells, dive, k)
    return {"cells": int(cells.sizes["cell"]), "valid": int(cells.valid.sum()), "cover_pct": percent_cover(cells)}


def _acoustic(store: CruiseStore, dive: str, k: int, config: Config, model, inputs: dict) -> dict[str, Any]:
    from .acoustic.process import results_group, section_acoustic, visual_classifier

    if not store.dive_meta(dive).get("lever_arm_m"):
        return {"pings": 0, "with_thickness": 0, "note": "no acoustic probe in dive.toml"}
    classes = visual_classifier(store, dive, [int(j) for j in inputs["visual"]])
    out = section_acoustic(store, dive, k, classes, config=config)
    if out is None:
        return {"pings": 0, "with_thickness": 0}
    pings, frames = out
    store.write_result(pings, results_group(dive, k, "pings"))
    store.write_result(frames, results_group(dive, k, "frames"))
    t = pings.thickness_mm.values
    return {"pings": int(pings.sizes["ping"]), "with_thickness": int(np.isfinite(t).sum()),
            "thickness_mm_mean": float(np.nanmean(t)) if np.isfinite(t).any() else None,
            "flagged": int((pings.dropped | pings.saturated | pings.empty).sum())}


def _fusion(store: CruiseStore, dive: str, k: int, config: Config, model, inputs: dict) -> dict[str, Any]:
    from .fusion.maps import section_fusion

    cells, windows = section_fusion(store, dive, k, config)
    store.write_result(cells, fusion_group(dive, k, "cells"))
    store.write_result(windows, fusion_group(dive, k, "windows"))
    crust = cells.class_code.values == 0
    return {"cells": int(cells.sizes["cell"]), "windows": int(windows.sizes["ping"]),
            "crust_cells": int(crust.sum()),
            "cover_pct_mean": float(np.nanmean(windows.cover_pct.values)) if windows.sizes["ping"] else None}


RUNNERS: dict[str, Callable] = {"visual": _visual, "acoustic": _acoustic, "fusion": _fusion}


def fusion_group(dive: str, section: int, what: str) -> str:
    return f"results/{dive}/fusion/s{section:05d}/{what}"


def has_pings(store: CruiseStore, dive: str, section: int) -> bool:
    rec = read_record(store, dive, "acoustic", section)
    return bool(rec and rec["status"] == "done" and rec["summary"]["pings"] > 0)


def current_key(store: CruiseStore, dive: str, section: int, stage: str, model_ref: str | None = None) -> str | None:
    """The key the stage of a section would have now (None when its inputs are not ready)."""
    try:
        return _key(stage_inputs(store, dive, section, stage, model_ref if stage == "visual" else None))
    except CrustflowError:
        return None


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far (a dask worker's, when run as a task)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def process_section(store: CruiseStore | str | Path, dive: str, section: int, stage: str, *,
                    model: str | None = None, force: bool = False) -> dict[str, Any]:
    """Run one stage of one section unless its record says it is done with the same inputs.

    Returns the record, with ``"skipped": True`` when nothing had to be done. A failure (bad data,
    a failed neighbour, a bug) is recorded with its reason and returned, not raised, so that the
    other sections go on; errors of the filesystem (``OSError``) are raised, for retries.
    """
    import dask

    # a section's arrays are read by this process alone: inside a dask worker, computing xarray's lazy
    # arrays would otherwise go back to the cluster as tasks of their own, and the waiting task would
    # leave its thread to another section (oversubscribing the worker's cores and memory)
    with dask.config.set(scheduler="synchronous"):
        return _process_section(store, dive, section, stage, model=model, force=force)


def _process_section(store: CruiseStore | str | Path, dive: str, section: int, stage: str, *,
                     model: str | None = None, force: bool = False) -> dict[str, Any]:
    store = store if isinstance(store, CruiseStore) else CruiseStore(store)
    if stage not in RUNNERS:
        raise CrustflowError(f"unknown stage {stage!r}; stages are {STAGES}")
    started = time.time()
    base = {"dive": dive, "section": section, "stage": stage, "crustflow": __version__}
    try:
        config = store.config()
        loaded = None
        if stage == "visual":
            from .visual.training import load_model

            loaded = load_model(store, model)
        inputs = stage_inputs(store, dive, section, stage, model_id(loaded) if loaded is not None else None)
        key = _key(inputs)
        old = read_record(store, dive, stage, section)
        if not force and old and old["status"] == "done" and old["key"] == key:
            return {**old, "skipped": True}
        summary = RUNNERS[stage](store, dive, section, config, loaded, inputs)
    except OSError:
        raise
    except Exception as exc:  # recorded, so that one bad section does not stop the cruise
        record = {**base, "status": "failed", "key": None, "error": f"{type(exc).__name__}: {exc}",
                  "traceback": traceback.format_exc(), "finished_at": time.time(), "seconds": time.time() - started}
        _write_record(store, dive, stage, section, record)
        return record
    record = {**base, "status": "done", "key": key, "inputs": inputs, "config_hash": inputs["config_hash"],
              "model": inputs.get("model"), "summary": summary, "finished_at": time.time(),
              "seconds": time.time() - started, "peak_rss_mib": peak_rss_mib()}
    _write_record(store, dive, stage, section, record)
    return record


# --- the whole chain, one section after another --------------------------------
def plan(store: CruiseStore, dives: list[str] | None = None) -> list[tuple[str, int]]:
    """Every (dive, section) of ``dives`` (default: all dives)."""
    out = []
    for dive in dives or store.dives():
        out += [(dive, k) for k in range(store.sections(dive).sizes["section"])]
    return out


def resolve_model(store: CruiseStore, model: str | None) -> str:
    """The model every section of a run uses (the newest when none is named), as a path."""
    from .visual.training import list_models, load_model

    if model is None:
        models = list_models(store)
        if not models:
            raise CrustflowError(f"{store.path}: no trained model; run `crustflow train` first")
        return models[0]["path"]
    load_model(store, model)                        # fails clearly on a bad name
    candidate = Path(model)
    return str(candidate if (candidate / "zarr.json").exists() else store.path / "models" / model)


def processed_dives(store: CruiseStore) -> list[str]:
    """Dives whose every section has its fusion stage done."""
    def done(dive: str) -> bool:
        n = store.sections(dive).sizes["section"]
        return all((read_record(store, dive, "fusion", k) or {}).get("status") == "done" for k in range(n))

    return [d for d in store.dives() if store._entries(d, "nav") and done(d)]


def prepare_results(store: CruiseStore, dives: list[str]) -> None:
    """Create the parent groups of every result before parallel writers add their own."""
    import zarr

    for dive in dives:
        for stage in STAGES:
            zarr.open_group(str(store.path), mode="a", zarr_format=3).require_group(f"results/{dive}/{stage}")


def finish(store: CruiseStore, dives: list[str] | None = None) -> dict[str, Any]:
    """After every section: the dives' 0.5 m maps and the cruise summary, written to the store."""
    from .fusion.estimates import cruise_summary, write_dive_maps

    dives = dives or store.dives()
    for dive in dives:
        write_dive_maps(store, dive)
    facts = cruise_summary(store, processed_dives(store))
    atomic_write_text(store.path / "results" / "summary.json", json.dumps(facts, indent=1, default=float))
    return facts


def sequential(store: CruiseStore) -> Callable:
    """Run a stage's sections one after another in this process (what ``process_store`` does by default;
    the Prefect flow passes a function that maps them over a dask cluster instead)."""
    def run(stage: str, work: list[tuple[str, int]], model_path: str):
        for dive, k in work:
            yield process_section(store, dive, k, stage, model=model_path)

    return run


def process_store(store: CruiseStore, dives: list[str] | None = None, *, model: str | None = None,
                  rerun_failed: bool = True, progress: Callable[[dict[str, Any]], None] | None = None,
                  run_stage: Callable | None = None) -> dict[str, Any]:
    """Every stage of every section (a wave per stage), then the maps and the summary.

    ``run_stage(stage, [(dive, section), ...], model_path)`` yields each section's record as it finishes
    (default: :func:`sequential`); ``progress`` gets every record. With ``rerun_failed=False`` sections whose
    last run failed are left as they are. Returns counts per outcome, the failures and the summary (None
    while any section has failed). One run at a time per store (the process lock).
    """
    from .io.store import StoreLock

    with StoreLock(store.path, what="process"):
        return _process_store(store, dives, model, rerun_failed, progress, run_stage)


def _process_store(store, dives, model, rerun_failed, progress, run_stage) -> dict[str, Any]:
    from .visual.training import load_model

    dives = dives or store.dives()
    model_path = resolve_model(store, model)
    model_ref = model_id(load_model(store, model_path))
    prepare_results(store, dives)
    work = plan(store, dives)
    run_stage = run_stage or sequential(store)
    counts = {"done": 0, "skipped": 0, "failed": 0}
    failures: list[dict[str, Any]] = []
    for stage in STAGES:
        todo = []
        for dive, k in work:        # checked here, once the wave before has finished: no task for what is done
            old = read_record(store, dive, stage, k)
            if not rerun_failed and old and old["status"] == "failed":
                _count(old, counts, failures)
            elif old and old["status"] == "done" and old["key"] == current_key(store, dive, k, stage, model_ref):
                _count({**old, "skipped": True}, counts, failures)
                if progress:
                    progress({**old, "skipped": True})
            else:
                todo.append((dive, k))
        for record in run_stage(stage, todo, model_path):
            _count(record, counts, failures)
            if progress:
                progress(record)
    summary = finish(store, dives) if not failures else None
    return {"counts": counts, "failures": failures, "sections": len(work), "summary": summary}


def _count(record: dict[str, Any], counts: dict[str, int], failures: list) -> None:
    if record.get("skipped"):
        counts["skipped"] += 1
    elif record["status"] == "done":
        counts["done"] += 1
    else:
        counts["failed"] += 1
        failures.append({k: record[k] for k in ("dive", "section", "stage", "error")})
