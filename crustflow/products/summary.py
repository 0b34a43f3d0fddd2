"""The cruise summary: computed from the stored results in one place and written to ``summary.json`` by
one function (``crustflow process`` after its last wave, ``crustflow summary``, the report)."""
from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ContextManager

import numpy as np

from ..config import Config
from ..errors import CrustflowError, IncompleteDataError
from ..pipeline import in_this_thread, run_waves, summary_key
from ..store import (CruiseStore, StoreLock, atomic_write_text, has_pings, processed_dives, read_product_record,
                     read_record, write_product_record)
from .completeness import covered_by_pings, cruise_completeness, dumps_strict, far_samples

if TYPE_CHECKING:
    import xarray as xr

# the estimates' science (scipy, xarray, the fusion stage) is imported by the functions that compute a summary:
# a rerun that finds it up to date reads summary.json and needs none of it (#18)


def cruise_summary(store: CruiseStore, dives: list[str] | None = None, *,
                   scope: list[str] | None = None) -> dict[str, Any]:
    """Per-transect rows and the cruise estimate of ``dives`` (default: all) from their fused results, with
    what they stand on (issue #15): ``complete`` and ``missing`` over the dives of ``scope`` (default: the
    same dives), the area the surviving pings saw, and the samples too far from every transect to be used."""
    from ..fusion.estimates import cruise_estimate, transect_estimate
    from ..stages.fusion import dive_results

    config = store.config()
    names = dives or store.dives()
    if not names:
        raise IncompleteDataError(f"{store.path}: the store has no dive yet; `crustflow ingest` the ship's folder")
    per_dive, measured = [], {}
    for dive in names:
        cells, windows = dive_results(store, dive)
        usable, faults = usable_pings(store, dive, windows)
        seen, all_cells_m2 = _cells_the_pings_saw(store, dive, cells, windows, usable, config)
        kept = windows if usable.all() else windows.isel(ping=np.flatnonzero(usable))
        estimate = transect_estimate(dive, seen, kept, store.track_length_m(dive), config)
        estimate["row"]["area_m2_all_cells"] = all_cells_m2
        estimate["ping_counts"].update(total=int(windows.sizes["ping"]), unusable=int((~usable).sum()))
        estimate["row"]["pings_unusable"] = int((~usable).sum())
        per_dive.append(estimate)
        measured[dive] = measurement_entries(store, dive, estimate["row"], seen, faults, config)
    samples, far = _samples_near_transects(store, names, config)
    facts = cruise_estimate(per_dive, samples, config, confusion=model_confusion(store, names))
    state = cruise_completeness(store, scope or names)
    for dive, entries in measured.items():          # what the results say they lack (#15, the hostile-input audit)
        if entries and dive in state["dives"]:
            state["dives"][dive]["missing"] += entries
            state["dives"][dive]["complete"] = False
            state["missing"] += entries
            state["complete"] = False
    for row in facts["transects"]:
        row["complete"] = state["dives"][row["dive"]]["complete"] if row["dive"] in state["dives"] else None
    facts.update(complete=state["complete"], missing=state["missing"], samples_far=far)
    return facts


def usable_pings(store: CruiseStore, dive: str, windows: xr.Dataset) -> tuple[np.ndarray, dict[str, int]]:
    """Which of a dive's pings (its windows, in order) could measure: a footprint (so a pose), and a record
    that was neither dropped (all zeros) nor empty (no echo over its noise); and how many pings each fault
    took. A probe that failed, or a gimbal that read NaN for a minute, leaves footprints on the terrain (#14)
    whose windows hold the fused map, not a measurement: they neither stand for the area nor enter the series."""
    usable = np.isfinite(windows.hit_x.values)
    faults = {"without a footprint (bad pose)": int((~usable).sum())}
    sections = [k for k in range(store.n_sections(dive)) if has_pings(store, dive, k)]
    if not sections:
        return usable, faults
    try:
        flags = store.section_results(dive, "acoustic", sections, "ping", "pings", names=["dropped", "empty"])
    except (KeyError, FileNotFoundError):        # results written before these flags: footprints alone
        return usable, faults
    if flags.sizes["ping"] != windows.sizes["ping"]:
        raise CrustflowError(f"{store.path}: dive {dive!r} has {windows.sizes['ping']} fused windows but "
                             f"{flags.sizes['ping']} acoustic pings: run `crustflow process` again")
    for name, what in (("dropped", "dropped (all zeros)"), ("empty", "without an echo")):
        bad = flags[name].values.astype(bool) & usable
        faults[what] = int(bad.sum())
        usable &= ~bad
    return usable, faults


def _cells_the_pings_saw(store: CruiseStore, dive: str, cells: xr.Dataset, windows: xr.Dataset, usable: np.ndarray,
                         config: Config) -> tuple[xr.Dataset, float]:
    """The cells within d_th along track of a usable ping (all of them on a complete dive), and the area of every
    valid cell; a lost ping file, or a stretch of pings that could not measure, takes its track out of the area
    (completeness)."""
    track = store.nav_track(dive)
    ping_along = np.interp(windows["time"].values[usable], track["time"].values, track["along_track_m"].values)
    seen = covered_by_pings(cells["along_track_m"].values, ping_along, radius_m=config.window_of_influence_m)
    all_cells_m2 = float((cells.class_code.values >= 0).sum() * config.cell_size_m ** 2)
    return (cells if seen.all() else cells.isel(cell=np.flatnonzero(seen))), all_cells_m2


def measurement_entries(store: CruiseStore, dive: str, row: dict[str, Any], seen: xr.Dataset,
                        faults: dict[str, int], config: Config) -> list[dict[str, Any]]:
    """What a processed dive's results lack, as ``missing`` entries (``crustflow.products.completeness``): every
    file may be in and every section done, and still the estimate stands on partial data. A dive is partial when
    - its pings were not used: dive.toml has no probe (no lever arm), or some lie outside the sections (beyond
      the navigation's first or last fix);
    - a stretch of its track has no usable ping (``usable_pings``): more than ``partial_unseen_area_pct`` of its
      valid cells are left out of the area;
    - more than ``partial_unknown_crust_pct`` of the crust in its area has no thickness measured near it;
    - more than ``partial_unclassified_pct`` of its cells with enough points have no class."""
    out = []

    def entry(what: str, reason: str, held: int | None = None, kind: str | None = None) -> None:
        out.append({"dive": dive, "what": what, "reason": reason, "held": held, "kind": kind})

    n = store.n_sections(dive)
    ingested = sum(int(e.get("n") or 0) for e in store.entries(dive, "pings"))
    records = [read_record(store, dive, "acoustic", k) or {} for k in range(n)]
    used = sum(int((r.get("summary") or {}).get("pings") or 0) for r in records)
    no_probe = any((r.get("summary") or {}).get("note") == "no acoustic probe in dive.toml" for r in records)
    if no_probe:
        entry("pings not used" if ingested else "no acoustic probe",
              "dive.toml has no [probe] section (lever_arm_m): " + ("its ingested pings cannot be placed on the seafloor"
                                                                    if ingested else "the dive has no thickness") +
              ", so it is not in the area or the tonnes", ingested or None, "pings" if ingested else None)
    elif ingested > used:
        entry("pings outside the sections", f"{ingested - used:,} of the {ingested:,} ingested pings lie outside the "
                                             "track's sections (before the navigation's first fix or after its last) "
                                             "and are not used", ingested - used, "pings")
    all_m2, area_m2 = row["area_m2_all_cells"], row["area_m2"]
    if all_m2 > 0 and 100 * (all_m2 - area_m2) / all_m2 > config.partial_unseen_area_pct and not no_probe:
        took = ", ".join(f"{v:,} {k}" for k, v in faults.items() if v) or "no pings there"
        entry("track without usable pings", f"{all_m2 - area_m2:.1f} m² of the dive's {all_m2:.1f} m² of valid cells "
                                            f"lie beyond d_th along track of every usable ping ({took}); they are "
                                            "left out of the area, and those pings out of the windows",
              sum(faults.values()), "pings")
    crust = seen.class_code.values == 0
    unknown = crust & ~np.isfinite(seen.thickness_mm.values)
    if crust.any() and 100 * unknown.sum() / crust.sum() > config.partial_unknown_crust_pct:
        entry("crust of unknown thickness", f"{100 * unknown.sum() / crust.sum():.0f} % of the crust cells in the area "
                                           "have no thickness measured within d_th: the mass per unit area leaves "
                                           "them out (eq. 3.19), so it stands on the rest", int(unknown.sum()), "cells")
    visual = store.section_results(dive, "visual", list(range(n)), "cell", names=["valid", "class_code"])
    valid = visual.valid.values.astype(bool)
    unclassified = valid & (visual.class_code.values < 0)
    if valid.any() and 100 * unclassified.sum() / valid.sum() > config.partial_unclassified_pct:
        entry("cells not classified", f"{int(unclassified.sum()):,} of the {int(valid.sum()):,} cells with enough "
                                     "points have no class (points of tiles without colour, for a model that uses "
                                     "colour: see `crustflow status`); they are left out of the area",
              int(unclassified.sum()), "cells")
    return out


def _samples_near_transects(store: CruiseStore, dives: list[str], config: Config):
    """The samples within ``sample_radius_m`` of a transect's track (used), and the others (listed, not used)."""
    samples = store.samples()
    if samples is None:
        return None, []
    samples = samples.load()
    tracks = [(t["x"].values, t["y"].values) for t in (store.nav_track(d) for d in dives)]
    far = far_samples(samples.x.values, samples.y.values, tracks, radius_m=config.sample_radius_m)
    listed = [{"sample_id": str(samples.sample_id.values[i]), "x": float(samples.x.values[i]),
               "y": float(samples.y.values[i])} for i in np.flatnonzero(far)]
    return samples.isel(sample=np.flatnonzero(~far)), listed


def model_confusion(store: CruiseStore, dives: list[str]) -> dict[str, Any] | None:
    """The held-out confusion matrix of the model that classified the dives (its CV dive's, else its test
    split's), with where it comes from; None when the sections used several models or the model is gone."""
    used = {(read_record(store, d, "visual", k) or {}).get("model") or ""
            for d in dives for k in range(store.n_sections(d))} - {""}
    if len(used) != 1:
        return None
    model_id = used.pop()
    from ..stages.training import load_model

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
    """The one writer of a ``summary.json`` (the store's, or a copy beside a report): strict JSON, null for
    what is not known (never a bare NaN)."""
    atomic_write_text(Path(path), dumps_strict(facts, indent=1))
    return Path(path)


def summarise_store(store: CruiseStore) -> dict[str, Any]:
    """The summary of every fully processed dive, written to the store's ``summary.json``; whether it is
    complete is judged over every dive of the store (a dive not processed yet is missing)."""
    facts = cruise_summary(store, processed_dives(store), scope=store.dives())
    write_summary(facts, store.summary_path)
    return facts


def process_cruise(store: CruiseStore, dives: list[str] | None = None, *, model: str | None = None,
                   rerun_failed: bool = True, progress: Callable[[dict[str, Any]], None] | None = None,
                   run_stage: Callable | None = None,
                   runner: Callable[[], ContextManager[Callable]] | None = None) -> dict[str, Any]:
    """Every stage of every section and the dives' maps (``crustflow.pipeline.run_waves``), then the
    cruise summary when no section failed (None otherwise). One run at a time per store (the process lock).

    The stages run with ``run_stage``, or with the one ``runner()`` yields: a context (a dask cluster, say)
    entered only once the lock is held, so that a store in use fails before any cluster is started."""
    with StoreLock(store.path, what="process"), \
            (runner() if runner else contextlib.nullcontext(run_stage)) as run_stage:
        result = run_waves(store, dives, model=model, rerun_failed=rerun_failed, progress=progress,
                           run_stage=run_stage)
        result["summary"] = None if result["failures"] else _summary_once(store)
        store.consolidate(only_if_changed=True)       # other readers see this run's results
    return result


def current_summary(store: CruiseStore) -> dict[str, Any]:
    """The store's summary as it stands now: ``summary.json`` when its record is current, else computed here
    (not written: the process lock's holder writes it)."""
    key = summary_key(store)
    if read_product_record(store, "summary") == key and store.summary_path.exists():
        return json.loads(store.summary_path.read_text())
    with in_this_thread():
        return cruise_summary(store, processed_dives(store), scope=store.dives())


def dive_state(facts: dict[str, Any], dive: str) -> dict[str, Any]:
    """``{"complete", "missing"}`` of one dive in a summary's facts (the cruise's own entries, e.g. a quarantined
    samples.csv, are the cruise's, not the dive's)."""
    missing = [m for m in facts.get("missing", []) if m.get("dive") == dive]
    return {"dive": dive, "complete": not missing, "missing": missing}


def _summary_once(store: CruiseStore) -> dict[str, Any]:
    """The store's summary, computed again only when what it is made from changed since it was written."""
    key = summary_key(store)
    if read_product_record(store, "summary") == key and store.summary_path.exists():
        return json.loads(store.summary_path.read_text())
    with in_this_thread():
        facts = summarise_store(store)
    write_product_record(store, "summary", None, key)
    return facts
