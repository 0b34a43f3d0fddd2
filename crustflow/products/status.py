"""What a store holds, per dive: the facts behind ``crustflow status``."""
from __future__ import annotations

from typing import Any

from ..stages.training import list_models
from .completeness import dive_ping_gaps, is_stale, overlap_of
from ..store import CruiseStore, read_record, records_snapshot, section_states
from ..store.layout import STAGES
from .watch_state import WAITING_FOR_MODEL, read_watch_state, watcher_status


def _processing(store: CruiseStore, dive: str, nav) -> dict[str, Any]:
    """Sections done / failed / pending per stage, and of the done ones those stale (their inputs changed since:
    ``process`` computes them again); the sections with a stale stage, and the failures with their errors."""
    if not nav:
        return {"stages": {}, "stale_sections": 0, "failed_sections": []}
    with records_snapshot():        # each record once, not again for each neighbour's key
        states = section_states(store, dive)
        stale = [{stage for stage in STAGES if row[stage] == "done" and
                  is_stale(store, dive, row["section"], stage, read_record(store, dive, stage, row["section"]))}
                 for row in states]
    stages = {stage: {**{s: sum(row[stage] == s for row in states) for s in ("done", "failed", "pending")},
                      "stale": sum(stage in of for of in stale)} for stage in STAGES}
    failed = [{"section": row["section"], "stage": stage, "error": error}
              for row in states for stage, error in row.get("errors", {}).items()]
    return {"stages": stages, "stale_sections": sum(bool(of) for of in stale), "failed_sections": failed}


def _watch(entry: dict[str, Any] | None, complete: bool, stages: dict, has_model: bool) -> dict[str, Any] | None:
    """The watcher's state of a dive; without one, a complete unprocessed dive of a store without a model
    is waiting for a model too (what `process` would say)."""
    if entry is not None:
        return {k: entry[k] for k in ("state", "reason", "error", "attempts", "next_try", "at", "exit_code") if k in entry}
    fusion = stages.get("fusion", {})
    unprocessed = not stages or fusion["done"] < sum(fusion[s] for s in ("done", "failed", "pending"))
    if complete and unprocessed and not has_model:
        return {"state": WAITING_FOR_MODEL, "reason": "no trained model in the store"}
    return None


def _ping_gaps(store: CruiseStore, dive: str) -> dict[str, Any]:
    """How many stretches of the dive's navigated track have no ping (a ping file missing?), the longest, and each."""
    gaps = dive_ping_gaps(store, dive)
    return {"ping_gaps": len(gaps), "longest_ping_gap_s": max((g["duration_s"] for g in gaps), default=None),
            "ping_gap_spans": [[g["t_start"], g["t_end"]] for g in gaps]}


def store_status(store: CruiseStore) -> dict[str, Any]:
    """Per dive: files ingested / pending / quarantined, counts, time span, track length, sections, and the
    sections' stages done (stale among them), failed or pending."""
    manifest = store.manifest()
    cruise = manifest.get("cruise") or {}
    watch_state, has_model = read_watch_state(store), bool(list_models(store))
    dives = []
    for dive, info in sorted(manifest["dives"].items()):
        files = info["files"]
        by_kind = lambda kind: [e for e in files.values() if e["kind"] == kind]  # noqa: E731
        timed = [e for e in files.values() if "t_min" in e]
        nav = files.get("nav.csv")
        dives.append({
            "dive": dive,
            "complete": info["complete"],
            "files_ingested": len(files),
            "files_pending": len(info["pending"]),
            "files_quarantined": len(info["quarantined"]),
            "pending": {name: p["reason"] for name, p in sorted(info["pending"].items())},
            "quarantined": {name: q["error"] for name, q in sorted(info["quarantined"].items())},
            "skipped": dict(sorted(info.get("skipped", {}).items())),
            "duplicates": {name: d["of"] for name, d in sorted(info.get("duplicates", {}).items())},
            "overlaps": {name: overlap_of(q) for name, q in sorted(info["quarantined"].items()) if overlap_of(q)},
            "point_tiles": len(by_kind("points")),
            "points": sum(e["n"] for e in by_kind("points")),
            "ping_files": len(by_kind("pings")),
            "pings": sum(e["n"] for e in by_kind("pings")),
            **_ping_gaps(store, dive),
            "t_start": min((e["t_min"] for e in timed), default=None),
            "t_end": max((e["t_max"] for e in timed), default=None),
            "track_length_m": nav["track_length_m"] if nav else None,
            "sections": nav["n_sections"] if nav else 0,
            "labels": "labels.geojson" in files,
            **_processing(store, dive, nav),
        })
        dives[-1]["watch"] = _watch(watch_state["dives"].get(dive), info["complete"], dives[-1]["stages"], has_model)
    cruise_state = manifest.get("cruise_state", {"pending": {}, "quarantined": {}})
    return {
        "store": str(store.path),
        "cruise": cruise.get("id"),
        "crs": cruise.get("crs"),
        "config_hash": cruise.get("config_hash"),
        "samples": (manifest["cruise_files"].get("samples.csv") or {}).get("n", 0),
        "cruise_pending": {k: v["reason"] for k, v in cruise_state["pending"].items()},
        "cruise_quarantined": {k: v["error"] for k, v in cruise_state["quarantined"].items()},
        "dives": dives,
        "watcher": watcher_status(store),
        "training": watch_state["training"],
    }
