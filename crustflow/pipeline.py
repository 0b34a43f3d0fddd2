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

import contextlib
import hashlib
import importlib
import json
import resource
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from . import __version__
from .errors import CrustflowError, StoreError
from .sections import neighbours, overlapping, piece_range
from .stages.batch import batch_halo
from .stages.inputs import frame_table, model_attrs, model_id_of, model_ref, resolve_model, section_neighbours
from .store import (CruiseStore, processed_dives, read_product_record, read_record, records_snapshot,
                    write_product_record, write_record)
from .store.layout import STAGES


# --- inputs and keys ----------------------------------------------------------
Planned = dict[tuple[str, int], dict[str, Any]]      # (dive, section) -> its stage inputs, found when a wave is planned


def _upstream(store: CruiseStore, dive: str, stage: str, sections: list[int], *, required: bool = True) -> dict[str, str]:
    """Each section's key of its ``stage``; a section not done raises when ``required``, else gives its status
    ("missing" without a record)."""
    keys = {}
    for j in sections:
        rec = read_record(store, dive, stage, j)
        if rec is not None and rec["status"] == "done":
            keys[str(j)] = rec["key"]
        elif not required:
            keys[str(j)] = "missing" if rec is None else rec["status"]
        else:
            state = "not processed" if rec is None else f"failed ({rec['error'].splitlines()[0]})"
            raise CrustflowError(f"{dive} section {j}: its {stage} stage is {state}, needed by a neighbour")
    return keys


def stage_inputs(store: CruiseStore, dive: str, section: int, stage: str, model_ref: str | None = None) -> dict[str, Any]:
    """What the stage of a section is computed from (its key hashes this)."""
    config = store.config()
    sections = store.section_bounds(dive)
    t0, t1 = float(sections.t_start[section]), float(sections.t_end[section])
    s0, s1 = float(sections.s_start_m[section]), float(sections.s_end_m[section])
    # of the config, the constants this stage reads (a summary or training constant changed leaves it standing)
    common = {"stage": stage, "constants": config.stage_hash(stage), "crustflow": __version__,
              "nav": store.parts(dive, "nav"), "section": [t0, t1, s0, s1]}
    if stage == "visual":
        m = config.section_margin_s
        return {**common, "points": store.parts(dive, "points", t0 - m, t1 + m), "model": model_ref}
    if stage == "acoustic":
        frames = frame_table(store, dive, config)
        idx = overlapping(frames.t_start, frames.t_end, *piece_range(sections.t_start, sections.t_end, section))
        if len(idx):
            f0, f1 = float(frames.t_start[idx[0]]), float(frames.t_end[idx[-1]])
            fs0, fs1 = float(frames.s_start_m[idx[0]]), float(frames.s_end_m[idx[-1]])
        else:
            f0, f1, fs0, fs1 = t0, t1, s0, s1
        near = neighbours(sections.s_start_m, sections.s_end_m, fs0, fs1, config.section_halo_m)
        # the nav's frozen stretches too: their pings are bad_pose, and a nav judged again keeps its part
        return {**common, "meta": store.parts(dive, "meta"), "pings": store.parts(dive, "pings", f0, f1),
                "nav_held": [list(s) for s in store.nav_held(dive)], "visual": _upstream(store, dive, "visual", near)}
    if stage == "fusion":
        near = section_neighbours(store, dive, section, config)
        inputs = {**common, "visual": _upstream(store, dive, "visual", near),
                  "acoustic": _upstream(store, dive, "acoustic", near)}
        beyond = [j for j in batch_halo(store, dive, section, config) if j not in near]
        if beyond:          # the batch's shared grid and thickness variogram are made from these too (#18)
            inputs["batch"] = {stage: _upstream(store, dive, stage, beyond, required=False)
                               for stage in ("visual", "acoustic")}
        return inputs
    raise CrustflowError(f"unknown stage {stage!r}; stages are {STAGES}")


def _key(inputs: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:20]


class _Runners(dict):
    """Stage -> its ``run``, each stage's module (and its science) imported on first use: deciding from the
    records what to do needs none of it."""

    def __missing__(self, stage: str) -> Callable:
        if stage not in STAGES:
            raise KeyError(stage)
        run = self[stage] = importlib.import_module(f"{__package__}.stages.{stage}").run
        return run


RUNNERS: dict[str, Callable] = _Runners()


def current_key(store: CruiseStore, dive: str, section: int, stage: str, model_ref: str | None = None) -> str | None:
    """The key the stage of a section would have now (None when its inputs are not ready)."""
    inputs = current_inputs(store, dive, section, stage, model_ref)
    return None if inputs is None else _key(inputs)


def current_inputs(store: CruiseStore, dive: str, section: int, stage: str,
                   model_ref: str | None = None) -> dict[str, Any] | None:
    """:func:`stage_inputs` now (None when they are not ready: an upstream stage not done)."""
    try:
        return stage_inputs(store, dive, section, stage, model_ref if stage == "visual" else None)
    except CrustflowError:
        return None


def _model(store: CruiseStore, model: str | None):
    """The model, loaded once per process (a model saved again under the same name is a new folder)."""
    from .stages.training import load_model

    path = Path(resolve_model(store, model))
    st = (path / "zarr.json").stat()
    return store.memo(("model", str(path.resolve()), st.st_ino, st.st_mtime_ns), lambda: load_model(store, str(path)))


def _model_id(loaded) -> str:
    from .stages.training import model_id

    return model_id(loaded)


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far (a dask worker's, when run as a task): Linux's ``VmHWM``, the
    high-water mark of this program's own memory. Not ``ru_maxrss``, which Linux carries over a fork and exec
    from the parent: run from a parent holding 1 GiB, a 700 MiB run reported 1.1 GiB (bench_e2e's scaling runs
    after its in-process floor read). ``ru_maxrss`` where there is no ``/proc`` (it is exact there when the
    parent is small)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def process_section(store: CruiseStore | str | Path, dive: str, section: int, stage: str, *,
                    model: str | None = None, force: bool = False, inputs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run one stage of one section unless its record says it is done with the same inputs.

    ``inputs`` are the stage's :func:`stage_inputs` as :func:`run_waves` found them when it planned the wave
    (the wave before had finished, so its upstream keys still hold): they are not computed a second time, which
    read ~40 records per section stage at 1 m sections (#18). Computed here when not given, or when the loaded
    model is not the one they name. Parts ingested meanwhile (ingest holds its own lock) are not in them: the
    record then names the older inputs, and the next run computes the section again, never skips it stale.

    Returns the record, with ``"skipped": True`` when nothing had to be done. A failure (bad data,
    a failed neighbour, a bug) is recorded with its reason and returned, not raised, so that the
    other sections go on; errors of the filesystem (``OSError``) are raised, for retries.
    """
    # a section's arrays are read by this process alone: inside a dask worker, computing xarray's lazy
    # arrays would otherwise go back to the cluster as tasks of their own, and the waiting task would
    # leave its thread to another section (oversubscribing the worker's cores and memory)
    with in_this_thread():
        return _process_section(store, dive, section, stage, model=model, force=force, inputs=inputs)


def _process_section(store: CruiseStore | str | Path, dive: str, section: int, stage: str, *,
                     model: str | None = None, force: bool = False, inputs: dict[str, Any] | None = None) -> dict[str, Any]:
    store = store if isinstance(store, CruiseStore) else CruiseStore(store)
    if stage not in STAGES:
        raise CrustflowError(f"unknown stage {stage!r}; stages are {STAGES}")
    started = time.time()
    base = {"dive": dive, "section": section, "stage": stage, "crustflow": __version__}
    try:
        config = store.config()
        loaded = _model(store, model) if stage == "visual" else None
        ref = _model_id(loaded) if loaded is not None else None
        if inputs is None or inputs.get("model") != ref:
            inputs = stage_inputs(store, dive, section, stage, ref)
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
        write_record(store, dive, stage, section, record)
        return record
    record = {**base, "status": "done", "key": key, "inputs": inputs, "config_hash": config.config_hash(),
              "model": inputs.get("model"), "summary": summary, "finished_at": time.time(),
              "seconds": time.time() - started, "peak_rss_mib": peak_rss_mib()}
    write_record(store, dive, stage, section, record)
    return record


# --- the whole chain, one wave per stage -----------------------------------------
def plan(store: CruiseStore, dives: list[str] | None = None) -> list[tuple[str, int]]:
    """Every (dive, section) of ``dives`` (default: every dive that can be processed, ``store.usable``; the
    others are listed as missing by the summary). A dive asked for by name that cannot be is an error."""
    for dive in dives or []:
        if not store.usable(dive):
            raise StoreError(f"{store.path}: dive {dive!r} cannot be processed: its dive.toml or nav.csv is not "
                             "ingested, or was withdrawn by a correction that failed (see `crustflow status`)")
    return [(dive, k) for dive in dives or store.usable_dives() for k in range(store.n_sections(dive))]


def process_sections(store: CruiseStore | str | Path, dive: str, sections: list[int], stage: str, *,
                     model: str | None = None, planned: Planned | None = None) -> list[dict[str, Any]]:
    """:func:`process_section` for each of ``sections`` (a batch, see :func:`batches`), in order, in this process,
    with the inputs ``planned`` for them (:func:`run_waves`)."""
    store = store if isinstance(store, CruiseStore) else CruiseStore(store)
    planned = planned or {}
    return [process_section(store, dive, k, stage, model=model, inputs=planned.get((dive, k))) for k in sections]


def batches(store: CruiseStore, work: list[tuple[str, int]]) -> list[tuple[str, list[int]]]:
    """``work`` cut into batches of a dive's consecutive sections that start in the same acoustic frame: one
    task of a cluster each. A frame is then processed once however short the sections (a worker keeps the
    last frames it computed), and a task's fixed cost (scheduling, opening the dive) is paid once per frame
    rather than once per section. Sections as long as the frames or longer are batches of one."""
    frame_m = store.config().acoustic_frame_m
    out: list[tuple[str, list[int]]] = []
    last = None
    for dive, k in work:
        starts = store.section_bounds(dive).s_start_m
        frame = (dive, int(np.floor(float(starts[k]) / frame_m)))
        if frame == last and out[-1][1][-1] == k - 1:
            out[-1][1].append(k)
        else:
            out.append((dive, [k]))
        last = frame
    return out


def sequential(store: CruiseStore) -> Callable:
    """Run a stage's sections one after another in this process (what ``run_waves`` does by default;
    the flows pass a function that maps :func:`batches` over a dask cluster instead). Each runner is called as
    ``run(stage, work, model_path, planned)``: ``planned`` holds the stage inputs that ``run_waves`` found for
    ``work``, which a runner may hand on (:func:`process_section`) or leave to be found again."""
    def run(stage: str, work: list[tuple[str, int]], model_path: str, planned: Planned | None = None):
        planned = planned or {}
        for dive, k in work:
            yield process_section(store, dive, k, stage, model=model_path, inputs=planned.get((dive, k)))

    return run


def on_dask(client, store: str) -> Callable:
    """Run a stage's batches as tasks of a dask ``distributed.Client`` (without Prefect); yields the records
    as batches finish. A task that fails on the store's IO (``OSError``) is retried three times."""
    def run(stage: str, work: list[tuple[str, int]], model_path: str, planned: Planned | None = None):
        from distributed import as_completed

        planned = planned or {}
        futures = [client.submit(process_sections, store, dive, ks, stage, model=model_path, retries=3,
                                 planned={(dive, k): planned[(dive, k)] for k in ks if (dive, k) in planned},
                                 key=f"{stage}-{dive}-s{ks[0]:05d}-{len(ks)}-{time.time_ns()}", pure=False)
                   for dive, ks in batches(CruiseStore(store), work)]
        for future in as_completed(futures):
            yield from future.result()

    return run


# --- what is left to do, decided from the records alone -----------------------------
def pending(store: CruiseStore, dives: list[str] | None = None, model: str | None = None) -> int:
    """How many stages of sections a run would compute now, decided from the records alone: 0 when every
    section is done with these inputs (then ``crustflow process`` starts no server and no cluster; the dives'
    maps and the summary, made in the calling process anyway, are remade only when their records are stale).
    Counted wave by wave as ``run_waves`` would, stopping at the first wave with work (what follows depends
    on it)."""
    return pending_work(store, dives, model)[0]


def pending_work(store: CruiseStore, dives: list[str] | None = None, model: str | None = None) -> tuple[int, float]:
    """(:func:`pending`, the seconds of dive those stages cover): how big the run is, in the data it reads
    (points and pings come at a fixed rate in time), whatever the section length."""
    dives = dives or store.usable_dives()
    ref = model_ref(resolve_model(store, model))
    work = plan(store, dives)
    with records_snapshot():
        for stage in STAGES:
            todo = [(dive, k) for dive, k in work if not _up_to_date(store, dive, k, stage, ref)]
            if todo:
                return len(todo), sum(_span_s(store, dive, k) for dive, k in todo)
    return 0, 0.0


def _span_s(store: CruiseStore, dive: str, k: int) -> float:
    sections = store.section_bounds(dive)
    return float(sections.t_end[k] - sections.t_start[k])


def products_stale(store: CruiseStore, dives: list[str] | None = None) -> list[str]:
    """Which of the dives' maps and the summary are not up to date with the sections' records."""
    with records_snapshot():
        stale = [f"{d} maps" for d in dives or store.usable_dives()
                 if read_product_record(store, "maps", d) != maps_key(store, d)]
        return stale + (["summary"] if read_product_record(store, "summary") != summary_key(store) else [])


def _up_to_date(store: CruiseStore, dive: str, k: int, stage: str, ref: str) -> bool:
    old = read_record(store, dive, stage, k)
    return bool(old) and old["status"] == "done" and old["key"] == current_key(store, dive, k, stage, ref)


def maps_key(store: CruiseStore, dive: str) -> dict[str, Any] | None:
    """The record the dive's maps are written under: the keys of its sections' fusion records and the constants
    the maps read (None while any section's fusion is not done)."""
    keys = []
    for k in range(store.n_sections(dive)):
        rec = read_record(store, dive, "fusion", k)
        if not rec or rec["status"] != "done":
            return None
        keys.append(rec["key"])
    constants = store.config().stage_hash("maps")
    return {"status": "done", "key": _key({"fusion": keys, "constants": constants, "crustflow": __version__})}


def summary_key(store: CruiseStore) -> dict[str, Any]:
    """The record the cruise summary is written under: the fused sections of every fully processed dive, the
    samples and the config (what ``crustflow.products.summary`` computes it from)."""
    dives = {d: maps_key(store, d) for d in processed_dives(store)}
    # the manifest too: the summary says what it stands on (files pending, quarantined, COMPLETE markers)
    manifest = hashlib.sha256(json.dumps(store.manifest(), sort_keys=True).encode()).hexdigest()
    inputs = {"fusion": dives, "samples": store.samples_part(), "config_hash": store.config().config_hash(),
              "manifest": manifest, "crustflow": __version__}
    return {"status": "done", "key": _key(inputs)}


def run_waves(store: CruiseStore, dives: list[str] | None = None, *, model: str | None = None,
              rerun_failed: bool = True, progress: Callable[[dict[str, Any]], None] | None = None,
              run_stage: Callable | None = None) -> dict[str, Any]:
    """Every stage of every section (a wave per stage), then, when none failed, the dives' 0.5 m maps.

    ``run_stage(stage, [(dive, section), ...], model_path, planned)`` yields each section's record as it finishes
    (default: :func:`sequential`; ``planned``: the sections' stage inputs as found here, which it may hand on);
    ``progress`` gets every record. With ``rerun_failed=False`` sections whose last run failed are left as they are. Returns counts per outcome, the failures and the number of
    sections. The caller holds the store's process lock (``crustflow.products.summary.process_cruise``).
    """
    dives = dives or store.usable_dives()
    model_path = resolve_model(store, model)
    attrs = model_attrs(model_path)    # read once: deciding what to do loads no model
    ref = model_id_of(attrs)
    store.keep_model_card(ref, attrs)  # how it was validated, for the summary and the report
    store.prepare_results(dives)
    work = plan(store, dives)
    run_stage = run_stage or sequential(store)
    counts = {"done": 0, "skipped": 0, "failed": 0}
    failures: list[dict[str, Any]] = []
    for stage in STAGES:
        todo, planned = [], {}
        # checked here, once the wave before has finished (no section runs meanwhile): no task for what is done
        with records_snapshot():
            for dive, k in work:
                old = read_record(store, dive, stage, k)
                if not rerun_failed and old and old["status"] == "failed":
                    _count(old, counts, failures)
                    continue
                inputs = current_inputs(store, dive, k, stage, ref)
                if old and old["status"] == "done" and inputs is not None and old["key"] == _key(inputs):
                    _count({**old, "skipped": True}, counts, failures)
                    if progress:
                        progress({**old, "skipped": True})
                else:
                    todo.append((dive, k))
                    if inputs is not None:      # else the section finds out, and records, why they are not ready
                        planned[(dive, k)] = inputs
        for record in run_stage(stage, todo, model_path, planned):
            _count(record, counts, failures)
            if progress:
                progress(record)
    if not failures:
        for dive in dives:              # maps again only when a section's fusion changed since they were written
            key = maps_key(store, dive)
            if key is not None and read_product_record(store, "maps", dive) != key:
                from .stages.fusion import write_dive_maps

                with in_this_thread():
                    write_dive_maps(store, dive)
                write_product_record(store, "maps", dive, key)
    return {"counts": counts, "failures": failures, "sections": len(work)}


@contextlib.contextmanager
def in_this_thread() -> Iterator[None]:
    """xarray's lazy (dask) arrays computed by the calling thread, as a section's are (:func:`process_section`).
    Without it each ``load()`` hands the chunks to a thread pool, after asking ``distributed`` for a client. The
    scheduler is given as dask's synchronous function rather than by its name, which dask resolves by importing
    ``distributed`` (~0.3 s CPU once per process, #18). dask's setting is process-wide."""
    import dask
    from dask.local import get_sync

    with dask.config.set(scheduler=get_sync):
        yield


def _count(record: dict[str, Any], counts: dict[str, int], failures: list) -> None:
    if record.get("skipped"):
        counts["skipped"] += 1
    elif record["status"] == "done":
        counts["done"] += 1
    else:
        counts["failed"] += 1
        failures.append({k: record[k] for k in ("dive", "section", "stage", "error")})
