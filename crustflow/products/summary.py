"""The cruise summary: computed from the stored results in one place and written to ``summary.json`` by
one function (``crustflow process`` after its last wave, ``crustflow summary``, the report)."""
from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ContextManager

import numpy as np

from ..config import Config
from ..errors import IncompleteDataError
from ..pipeline import in_this_thread, run_waves, summary_key
from ..store import (CruiseStore, StoreLock, atomic_write_text, processed_dives, read_product_record, read_record,
                     records_snapshot, write_product_record)
from ..stages.inputs import NO_PROBE_NOTE
from .completeness import (EVERY_DIVE, PING_GAP, Measurements, covered_by_pings, cruise_completeness, dive_ping_gaps,
                           dumps_strict, far_samples, gaps_leave_out_ground, held_back_ping_files, partial_entries,
                           ping_gap_areas_m2, ping_gap_entries, sample_bias_entries)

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
    per_dive, measured, gap_entries, all_cells_m2_of = [], {}, {}, {}
    for dive in names:
        cells, windows = dive_results(store, dive)
        usable, faults = usable_pings(windows)
        seen, all_cells_m2, in_reach, seen_cell = _cells_the_pings_saw(store, dive, cells, windows, usable, config)
        gap_entries[dive] = _ping_gap_entries(store, dive, cells, seen_cell, config)
        # a window stands for the ground where a ping could measure; on a complete dive that is every window
        kept = windows if in_reach.all() else windows.isel(ping=np.flatnonzero(in_reach))
        estimate = transect_estimate(dive, seen, kept, store.track_length_m(dive), config)
        estimate["row"]["area_m2_all_cells"] = all_cells_m2_of[dive] = all_cells_m2
        unusable = int((~usable).sum())
        estimate["ping_counts"].update(total=int(windows.sizes["ping"]), unusable=unusable)
        estimate["row"]["pings_unusable"] = unusable
        per_dive.append(estimate)
        gap_area_m2 = sum(e["area_m2"] for e in gap_entries[dive])
        measured[dive] = partial_entries(dive, dive_measurements(store, dive, estimate["row"], seen, faults,
                                                                 gap_area_m2), config)
    samples, far = _samples_near_transects(store, names, config)
    facts = cruise_estimate(per_dive, samples, config, confusion=model_confusion(store, names))
    state = cruise_completeness(store, scope or names)
    for dive, entries in gap_entries.items():       # the gaps in the pings, said with the area they leave
        _replace_ping_gaps(state, dive, entries if gaps_leave_out_ground(entries, all_cells_m2_of[dive], config) else [])
    for dive, entries in measured.items():          # what the results say they lack (#15, the hostile-input audit)
        if entries and dive in state["dives"]:
            state["dives"][dive]["missing"] += entries
            state["dives"][dive]["complete"] = False
            state["missing"] += entries
            state["complete"] = False
    # doubtful for every dive: said once, for the cruise
    bias = sample_bias_entries(facts.get("sample_bias"), (facts.get("thickness_mm") or {}).get("uncertainty"))
    if bias:
        state["missing"] += bias
        state["complete"] = False
        for dive_facts in state["dives"].values():
            dive_facts["missing"] += bias
            dive_facts["complete"] = False
    for row in facts["transects"]:
        row["complete"] = state["dives"][row["dive"]]["complete"] if row["dive"] in state["dives"] else None
    facts.update(complete=state["complete"], missing=state["missing"], samples_far=far)
    return facts


def usable_pings(windows: xr.Dataset) -> tuple[np.ndarray, dict[str, int]]:
    """Which of a dive's pings (its windows) could measure, and how many pings each fault took: a usable ping has a
    footprint (a pose, and a beam that met the terrain) and a record that was not dropped (all zeros). A probe that
    recorded zeros, or a gimbal that read NaN for a minute, leaves pings whose windows hold the fused map of
    others' picks, not a measurement (#15). A ping without an echo timed is usable: it is common over sediment,
    and its window's cover is the camera's."""
    footprint = np.isfinite(windows.hit_x.values)
    dropped = windows.dropped.values.astype(bool) if "dropped" in windows else np.zeros(len(footprint), bool)
    faults = {"without a footprint (bad pose)": int((~footprint).sum()), "dropped (all zeros)": int((dropped & footprint).sum())}
    return footprint & ~dropped, faults


def _cells_the_pings_saw(store: CruiseStore, dive: str, cells: xr.Dataset, windows: xr.Dataset, usable: np.ndarray,
                         config: Config) -> tuple[xr.Dataset, float, np.ndarray, np.ndarray]:
    """The cells within d_th along track of a usable ping (all of them on a complete dive), the area of every valid
    cell, which windows lie within that reach, and which cells do; a lost ping file, or a stretch of pings that could not measure,
    takes its track out of the area (completeness) and its windows out of the series."""
    track = store.nav_track(dive)
    along = np.interp(windows["time"].values, track["time"].values, track["along_track_m"].values)
    seen = covered_by_pings(cells["along_track_m"].values, along[usable], radius_m=config.window_of_influence_m)
    in_reach = covered_by_pings(along, along[usable], radius_m=config.window_of_influence_m)
    all_cells_m2 = float((cells.class_code.values >= 0).sum() * config.cell_size_m ** 2)
    return (cells if seen.all() else cells.isel(cell=np.flatnonzero(seen))), all_cells_m2, in_reach, seen


def _ping_gap_entries(store: CruiseStore, dive: str, cells: xr.Dataset, seen_cell: np.ndarray,
                      config: Config) -> list[dict[str, Any]]:
    """The ``missing`` entries of the dive's gaps in the pings, each with the area of valid cells it leaves
    without a ping within d_th (the valid cells no usable ping saw, along track between the gap's ends)."""
    gaps = dive_ping_gaps(store, dive)
    if not gaps:
        return []
    track = store.nav_track(dive)
    ends = [tuple(np.interp([g["t_start"], g["t_end"]], track["time"].values, track["along_track_m"].values))
            for g in gaps]
    unseen = (cells.class_code.values >= 0) & ~seen_cell
    areas = ping_gap_areas_m2(cells["along_track_m"].values[unseen], ends, cell_area_m2=config.cell_size_m ** 2)
    return ping_gap_entries(dive, gaps, config.ping_rate_hz, areas,
                            held_back=held_back_ping_files(store.manifest()["dives"][dive]))


def _replace_ping_gaps(state: dict[str, Any], dive: str, entries: list[dict[str, Any]]) -> None:
    """The dive's gap entries of ``state`` (said from the manifest, without an area) replaced, in place, by
    ``entries`` (the same gaps, with their areas; none when they leave out no ground worth saying,
    :func:`~crustflow.products.completeness.gaps_leave_out_ground`), and whether the dive and the cruise are
    complete said again."""
    def replaced(missing: list[dict[str, Any]]) -> list[dict[str, Any]]:
        out, placed = [], False
        for m in missing:
            if m.get("dive") == dive and m["what"] == PING_GAP:
                out += [] if placed else entries        # where the first was
                placed = True
            else:
                out.append(m)
        return out

    state["missing"] = replaced(state["missing"])
    state["complete"] = not state["missing"]
    if dive in state["dives"]:
        state["dives"][dive]["missing"] = replaced(state["dives"][dive]["missing"])
        state["dives"][dive]["complete"] = not state["dives"][dive]["missing"]


def dive_measurements(store: CruiseStore, dive: str, row: dict[str, Any], seen: xr.Dataset,
                      faults: dict[str, int], gap_area_m2: float = 0.0) -> Measurements:
    """What :func:`crustflow.products.completeness.partial_entries` judges a processed dive by, read from its
    records and results (each section's results once per process, given its record's key)."""
    n = store.n_sections(dive)
    acoustic = [read_record(store, dive, "acoustic", k) or {} for k in range(n)]
    visual = {str(k): (read_record(store, dive, "visual", k) or {}).get("key") for k in range(n)}
    cells = store.section_results(dive, "visual", list(range(n)), "cell", names=["valid", "class_code"],
                                  keys={k: v for k, v in visual.items() if v})
    valid = cells.valid.values.astype(bool)
    crust = seen.class_code.values == 0
    return Measurements(
        pings_ingested=sum(int(e.get("n") or 0) for e in store.entries(dive, "pings")),
        pings_used=sum(int((r.get("summary") or {}).get("pings") or 0) for r in acoustic),
        no_probe=any((r.get("summary") or {}).get("note") == NO_PROBE_NOTE for r in acoustic),
        area_m2_all_cells=row["area_m2_all_cells"], area_m2=row["area_m2"], area_m2_ping_gaps=gap_area_m2,
        ping_faults=faults,
        crust_cells=int(crust.sum()), crust_unknown=int((crust & ~np.isfinite(seen.thickness_mm.values)).sum()),
        valid_cells=int(valid.sum()), unclassified_cells=int((valid & (cells.class_code.values < 0)).sum()))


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
    split's), with where it comes from; None when the sections used several models, or when neither the copy of
    its attributes that processing keeps nor the store's model of its name is that model."""
    used = {(read_record(store, d, "visual", k) or {}).get("model") or ""
            for d in dives for k in range(store.n_sections(d))} - {""}
    if len(used) != 1:
        return None
    model_id = used.pop()
    from ..stages.inputs import used_model_card

    card = used_model_card(store, model_id)
    if card is None:
        return None
    meta = card.get("metadata") or {}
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
    with records_snapshot():
        facts = _stored_summary(store, summary_key(store))
        if facts is None:
            with in_this_thread():
                facts = cruise_summary(store, processed_dives(store), scope=store.dives())
    return facts


def _stored_summary(store: CruiseStore, key: dict[str, Any]) -> dict[str, Any] | None:
    """``summary.json`` when it was written under ``key`` (``crustflow.pipeline.summary_key``), else None."""
    if read_product_record(store, "summary") == key and store.summary_path.exists():
        return json.loads(store.summary_path.read_text())
    return None


def dive_state(facts: dict[str, Any], dive: str) -> dict[str, Any]:
    """``{"complete", "missing"}`` of one dive in a summary's facts (the cruise's own entries, e.g. a quarantined
    samples.csv, are the cruise's, not the dive's; those that every dive stands on, a significant sample bias,
    are each dive's too)."""
    missing = [m for m in facts.get("missing", []) if m.get("dive") == dive or m.get("applies_to") == EVERY_DIVE]
    return {"dive": dive, "complete": not missing, "missing": missing}


def dives_state(states: list[dict[str, Any]]) -> dict[str, Any]:
    """``{"complete", "missing"}`` of several dives together (their :func:`dive_state`): an entry that every dive
    stands on (a significant sample bias) listed once."""
    missing, seen = [], set()
    for m in (m for state in states for m in state["missing"]):
        key = json.dumps(m, sort_keys=True, default=str)
        if key not in seen:
            seen.add(key)
            missing.append(m)
    return {"complete": all(state["complete"] for state in states), "missing": missing}


def _summary_once(store: CruiseStore) -> dict[str, Any]:
    """The store's summary, computed again only when what it is made from changed since it was written."""
    with records_snapshot():            # the caller holds the process lock: no record changes meanwhile
        key = summary_key(store)
        facts = _stored_summary(store, key)
        if facts is not None:
            return facts
        with in_this_thread():
            facts = summarise_store(store)
    write_product_record(store, "summary", None, key)
    return facts
