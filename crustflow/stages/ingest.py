"""Safe, incremental ingestion of ship folders into cruise stores.

Rules (the README's ingest section and ``docs/formats.md``):

* idempotent: files whose content (and inputs they depend on) the manifest
  already lists are skipped, and the manifest is only rewritten on a change;
* incremental: a file still being written (modified less than ``settle_s``
  ago, or changing while read) or failing to parse while its dive has no
  ``COMPLETE`` marker stays pending; after ``COMPLETE`` a failing file is
  quarantined (copied into the store with its error);
* re-sent files with the same content are no-ops, corrected files replace
  the old part and the manifest keeps the old hash in ``history``;
* crash-safe: each file becomes an immutable part under a fresh name and
  the manifest entry that makes it visible is written last (atomically).
"""
from __future__ import annotations

import datetime
import hashlib
import json
import shutil
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import InputError, StoreError
from ..io.labels import read_labels
from ..io.meta import DiveMeta, check_id, read_cruise_toml, read_dive_toml
from ..io.nav import read_nav
from ..io.pings import read_pings
from ..io.points import NO_COLOUR_MESSAGE, read_tile
from ..io.samples import read_samples
from ..io.segy import read_segy_pings
from ..sections import section_table
from ..store import POINT_CHUNK, CruiseStore, StoreLock, atomic_write_text, layout

TILE_SUFFIXES = (".ply", ".las", ".laz")
PING_SUFFIXES = (".nc", ".sgy", ".segy")
SEGY_SUFFIXES = (".sgy", ".segy")
Progress = Callable[[str, str, str], None]   # (event, dive or "", file, detail) -> None


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def is_cruise_folder(path: Path) -> bool:
    return (path / "cruise.toml").exists() or any((d / "dive.toml").exists() for d in path.iterdir() if d.is_dir())


def find_cruises(incoming: Path) -> list[Path]:
    """``incoming`` itself if it is a cruise folder, else its cruise subfolders."""
    incoming = Path(incoming)
    if not incoming.is_dir():
        raise InputError(incoming, "folder", "expected a cruise folder or a folder of cruises")
    if is_cruise_folder(incoming):
        return [incoming]
    return sorted(d for d in incoming.iterdir() if d.is_dir() and not d.name.startswith(".") and is_cruise_folder(d))


@dataclass
class IngestReport:
    store: str
    ingested: list[str] = field(default_factory=list)
    replaced: list[str] = field(default_factory=list)
    unchanged: int = 0
    pending: dict[str, str] = field(default_factory=dict)
    quarantined: dict[str, str] = field(default_factory=dict)
    garbage_removed: list[str] = field(default_factory=list)
    completed: list[str] = field(default_factory=list)      # dives whose COMPLETE marker appeared in this run
    complete: list[str] = field(default_factory=list)       # every dive with its marker, after this run
    warnings: dict[str, str] = field(default_factory=dict)  # ingested, but with something the later stages lack

    def as_dict(self) -> dict[str, Any]:
        return self.__dict__.copy()

    def ready_dives(self) -> list[str]:
        """Complete dives that this run changed: newly complete, or complete and given new or corrected
        files (what a scheduled ingest hands on to ``process``)."""
        changed = {label.split("/", 1)[0] for label in self.ingested if "/" in label}
        return sorted(set(self.completed) | (changed & set(self.complete)))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


def _part_name(dive: str | None, kind: str, name: str, sha: str, deps: dict[str, Any]) -> str:
    key = hashlib.sha256(f"{sha}|{json.dumps(deps, sort_keys=True)}".encode()).hexdigest()[:12]
    return layout.part(dive, kind, Path(name).name.replace(".", "_"), key)


class _Pending(Exception):
    """The file is not ready yet; the message says why."""


class _CruiseIngest:
    def __init__(self, cruise_dir: Path, store: CruiseStore, *, settle_s: float, progress: Progress | None):
        self.cruise_dir = cruise_dir
        self.store = store
        self.settle_s = settle_s
        self.progress = progress or (lambda *a: None)
        self.manifest = store.manifest()
        self.report = IngestReport(str(store.path))
        self.cache_path = store.path / layout.STAT_CACHE
        try:
            self.stat_cache: dict[str, list] = json.loads(self.cache_path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            self.stat_cache = {}

    # --- helpers ------------------------------------------------------------
    def _commit(self) -> None:
        self.store.write_manifest(self.manifest)

    def _hash(self, path: Path, stat) -> str:
        key = str(path.resolve())
        cached = self.stat_cache.get(key)
        if cached and cached[0] == stat.st_size and cached[1] == stat.st_mtime_ns:
            return cached[2]
        sha = _sha256(path)
        self.stat_cache[key] = [stat.st_size, stat.st_mtime_ns, sha]
        return sha

    def _settled_stat(self, path: Path, complete: bool):
        stat = path.stat()
        age = _time.time() - stat.st_mtime
        if not complete and age < self.settle_s:
            raise _Pending(f"still being written (modified {age:.1f} s ago)")
        return stat

    def _files_state(self, dive: str | None) -> tuple[dict, dict, dict]:
        if dive is None:
            holder = self.manifest.setdefault("cruise_state", {"pending": {}, "quarantined": {}})
            return self.manifest["cruise_files"], holder["pending"], holder["quarantined"]
        info = self.manifest["dives"][dive]
        return info["files"], info["pending"], info["quarantined"]

    def _label(self, dive: str | None, name: str) -> str:
        return f"{dive}/{name}" if dive else name

    def _handle(self, dive: str | None, name: str, path: Path, kind: str, complete: bool,
                build: Callable[[Path], tuple[dict, dict, dict, dict]], deps_before: dict[str, Any] | None = None) -> bool:
        """Ingest one file. ``build(path)`` -> (arrays, attrs, entry facts, deps). Returns True if it changed the store."""
        files, pending, quarantined = self._files_state(dive)
        label = self._label(dive, name)
        try:
            stat = self._settled_stat(path, complete)
            sha = self._hash(path, stat)
            old = files.get(name)
            if old and old["sha256"] == sha and (deps_before is None or old.get("deps", {}) == deps_before) \
                    and self._deps_current(old):
                pending.pop(name, None)
                self.report.unchanged += 1
                return False
            if name in quarantined and quarantined[name]["sha256"] == sha \
                    and quarantined[name].get("deps", {}) == (deps_before or {}):
                self.report.quarantined[label] = quarantined[name]["error"]
                return False
            try:
                arrays, attrs, facts, deps = build(path)
            except InputError as exc:
                if not complete:
                    raise _Pending(f"does not parse yet: {exc}") from None
                self._quarantine(dive, name, path, sha, str(exc), deps_before)
                return True
            after = path.stat()
            if (after.st_size, after.st_mtime_ns) != (stat.st_size, stat.st_mtime_ns):
                raise _Pending("changed while being read")
        except _Pending as why:
            self._mark_pending(dive, name, str(why))
            return False
        part = _part_name(dive, kind, name, sha, deps)
        self.store.write_part(part, arrays, attrs)
        entry = {"kind": kind, "sha256": sha, "size": stat.st_size, "part": part, "deps": deps,
                 "ingested_at": _now(), **facts}
        if old:
            history = list(old.get("history", []))
            if old["sha256"] != sha:
                history.append({"sha256": old["sha256"], "size": old["size"], "replaced_at": _now()})
                self.report.replaced.append(label)
            entry["history"] = history
        files[name] = entry
        pending.pop(name, None)
        quarantined.pop(name, None)
        self._commit()                                  # the part becomes visible here
        if old and old["part"] != part:
            self.store.remove_part(old["part"])
        self.report.ingested.append(label)
        self.progress("ingested", dive or "", name, ", ".join(f"{k}={v}" for k, v in facts.items() if k in ("n", "time_source")))
        return True

    def _deps_current(self, entry: dict) -> bool:
        deps = entry.get("deps", {})
        if "nav" in deps:
            dive = entry["part"].split("/")[1]
            nav = self.manifest["dives"].get(dive, {}).get("files", {}).get("nav.csv")
            return nav is not None and nav["sha256"] == deps["nav"]
        return True

    def _quarantine(self, dive: str | None, name: str, path: Path, sha: str, error: str,
                    deps: dict[str, Any] | None = None) -> None:
        files, pending, quarantined = self._files_state(dive)
        target = layout.quarantine_copy(self.store.path, dive, name, sha)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        atomic_write_text(target.with_name(target.name + ".error.txt"), error + "\n")
        quarantined[name] = {"sha256": sha, "error": error, "copy": target.relative_to(self.store.path).as_posix(),
                             "at": _now(), **({"deps": deps} if deps else {})}
        pending.pop(name, None)
        self._commit()
        self.report.quarantined[self._label(dive, name)] = error
        self.progress("quarantined", dive or "", name, error)

    # --- cruise -------------------------------------------------------------
    def run(self) -> IngestReport:
        toml = self.cruise_dir / "cruise.toml"
        try:
            meta = read_cruise_toml(toml if toml.exists() else None, folder_name=self.cruise_dir.name)
        except InputError as exc:
            raise InputError(toml, exc.where, exc.expected + " (the whole cruise waits for a valid cruise.toml)") from None
        cruise = self.manifest.get("cruise")
        if cruise and cruise["id"] != meta.id:
            raise StoreError(f"{self.store.path}: holds cruise {cruise['id']!r}, not {meta.id!r}; use one store per cruise")
        record = {"id": meta.id, "crs": meta.crs, **meta.config.as_record()}
        if cruise != record:
            self.manifest["cruise"] = record
            self._commit()
        self.config = meta.config
        for dive_dir in sorted(d for d in self.cruise_dir.iterdir() if d.is_dir() and not d.name.startswith(".")):
            self._dive(dive_dir)
        samples = self.cruise_dir / "samples.csv"
        if samples.exists():
            crs = meta.crs or next((d["meta"]["crs"] for _, d in sorted(self.manifest["dives"].items()) if d.get("meta")), None)
            self._handle(None, "samples.csv", samples, "samples", True, lambda p: self._build_samples(p, crs),
                         {"crs": crs})
        self._save_cache()
        return self.report

    def _save_cache(self) -> None:
        atomic_write_text(self.cache_path, json.dumps(self.stat_cache))

    # --- dive ---------------------------------------------------------------
    def _dive(self, dive_dir: Path) -> None:
        try:
            dive = check_id(dive_dir.name, dive_dir, "dive folder name")
        except InputError as exc:
            self.report.quarantined[dive_dir.name] = str(exc)
            self.progress("quarantined", dive_dir.name, "", str(exc))
            return
        info = self.manifest["dives"].setdefault(dive, {"meta": None, "complete": False, "files": {},
                                                         "pending": {}, "quarantined": {}})
        complete = (dive_dir / "COMPLETE").exists()
        if complete != info["complete"]:
            info["complete"] = complete
            if complete:
                self.report.completed.append(dive)
            self._commit()
        if complete:
            self.report.complete.append(dive)
        toml = dive_dir / "dive.toml"
        if not toml.exists():
            self._mark_pending(dive, "dive.toml", "waiting for dive.toml")
            return
        meta_holder: dict[str, DiveMeta] = {}

        def build_meta(path: Path):
            meta = read_dive_toml(path, folder_name=dive)
            if meta.cruise != self.manifest["cruise"]["id"]:
                raise InputError(path, "[dive].cruise", f"expected the cruise id {self.manifest['cruise']['id']!r}, got {meta.cruise!r}")
            meta_holder["meta"] = meta
            return {}, meta.to_attrs(), {"meta": meta.to_attrs()}, {}

        self._handle(dive, "dive.toml", toml, "meta", complete, build_meta)
        entry = info["files"].get("dive.toml")
        if entry is None:
            return                                      # pending or quarantined: nothing else can be trusted
        if info["meta"] != entry["meta"]:
            info["meta"] = entry["meta"]
            self._commit()
        meta = DiveMeta.from_attrs(info["meta"])
        nav_path = dive_dir / "nav.csv"
        if nav_path.exists():
            deps = {"section_length_m": self.config.section_length_m, "crs": meta.crs}
            self._handle(dive, "nav.csv", nav_path, "nav", complete, lambda p: self._build_nav(p, dive, meta, deps), deps)
        else:
            self._mark_pending(dive, "nav.csv", "waiting for nav.csv")
        for sub, kind, suffixes in (("points", "points", TILE_SUFFIXES), ("pings", "pings", PING_SUFFIXES)):
            folder = dive_dir / sub
            if not folder.is_dir():
                continue
            for path in sorted(folder.iterdir()):
                if path.name.startswith(".") or path.suffix.lower() not in suffixes or not path.is_file():
                    continue
                name = f"{sub}/{path.name}"
                if kind == "pings" and path.suffix.lower() in SEGY_SUFFIXES:
                    # the [pings.segy] mapping of dive.toml is an input: a changed mapping re-reads the file
                    deps = {"segy": meta.segy}
                    self._handle(dive, name, path, kind, complete,
                                 lambda p, d=deps: self._build_pings(p, dive, meta.segy, d), deps)
                    continue
                builder = self._build_points if kind == "points" else self._build_pings
                self._handle(dive, name, path, kind, complete, lambda p, b=builder: b(p, dive))
        labels = dive_dir / "labels.geojson"
        if labels.exists():
            self._handle(dive, "labels.geojson", labels, "labels", complete, self._build_labels)

    def _mark_pending(self, dive: str | None, name: str, reason: str) -> None:
        pending = self._files_state(dive)[1]
        if pending.get(name) != {"reason": reason}:
            pending[name] = {"reason": reason}
            self._commit()
        self.report.pending[self._label(dive, name)] = reason
        self.progress("pending", dive or "", name, reason)

    # --- builders: file -> (arrays, attrs, facts, deps) ----------------------
    def _build_nav(self, path: Path, dive: str, meta: DiveMeta, deps: dict):
        nav = read_nav(path, meta.crs)
        s = nav.along_track_m()
        table = section_table(dive, nav.time, s, self.config.section_length_m)
        arrays = {name: (values, ("fix",), None) for name, values in nav.arrays().items()}
        arrays["along_track_m"] = (s, ("fix",), None)
        arrays["section_index"] = (table.index, ("section",), None)
        for name in ("t_start", "t_end", "s_start_m", "s_end_m"):
            arrays[name] = (getattr(table, name), ("section",), None)
        attrs = {"section_ids": table.ids, "section_length_m": self.config.section_length_m, "crs": meta.crs,
                 "units": {"time": "s", "x": "m", "y": "m", "depth": "m", "altitude": "m",
                           "roll": "deg", "pitch": "deg", "heading": "deg"}}
        facts = {"n": len(nav), "t_min": float(nav.time[0]), "t_max": float(nav.time[-1]),
                 "track_length_m": round(float(s[-1]), 3), "n_sections": len(table)}
        return arrays, attrs, facts, deps

    def _build_points(self, path: Path, dive: str):
        tile = read_tile(path)
        deps: dict[str, Any] = {}
        time = tile.time
        if time is None:
            nav_entry = self.manifest["dives"][dive]["files"].get("nav.csv")
            if nav_entry is None:
                raise _Pending("has no point times and waits for nav.csv to assign them")
            from scipy.spatial import cKDTree

            nav = self.store.nav(dive)
            tree = cKDTree(np.column_stack([nav["x"].values, nav["y"].values]))
            _, nearest = tree.query(np.column_stack([tile.x, tile.y]))
            time = nav["time"].values[nearest]
            deps = {"nav": nav_entry["sha256"]}
        order = np.argsort(time, kind="stable")
        columns = {name: getattr(tile, name) for name in ("x", "y", "z", "red", "green", "blue")}
        if not tile.has_colour:                       # zeros in the store; the part and manifest say it has none
            columns.update({c: np.zeros(len(tile), np.uint8) for c in ("red", "green", "blue")})
            self.report.warnings[f"{dive}/points/{path.name}"] = NO_COLOUR_MESSAGE
            self.progress("warning", dive, f"points/{path.name}", NO_COLOUR_MESSAGE)
        arrays = {name: (values[order], ("point",), (POINT_CHUNK,)) for name, values in columns.items()}
        arrays["time"] = (time[order], ("point",), (POINT_CHUNK,))
        facts = {"n": len(tile), "t_min": float(time[order[0]]), "t_max": float(time[order[-1]]),
                 "time_source": "file" if not deps else "nav", **({} if tile.has_colour else {"colour": False})}
        attrs = {"source": path.name, "units": {"x": "m", "y": "m", "z": "m", "time": "s"},
                 **({} if tile.has_colour else {"has_colour": False})}
        return arrays, attrs, facts, deps

    def _build_pings(self, path: Path, dive: str, segy: dict | None = None, deps: dict | None = None):
        if path.suffix.lower() in SEGY_SUFFIXES:
            pings = read_segy_pings(path, segy, self.config)
        else:
            pings = read_pings(path, self.config)
        n, n_samples = pings.amplitude.shape
        arrays = {"time": (pings.time, ("ping",), None),
                  "amplitude": (pings.amplitude, ("ping", "sample"), (n, n_samples)),
                  "gimbal_roll": (pings.gimbal_roll, ("ping",), None),
                  "gimbal_pitch": (pings.gimbal_pitch, ("ping",), None)}
        if pings.pulse is not None:
            arrays["pulse"] = (pings.pulse, ("pulse_sample",), None)
        attrs = {"source": path.name, "sample_rate_hz": pings.sample_rate_hz, "record_delay_s": pings.record_delay_s,
                 "pulse_frequency_hz": pings.pulse_frequency_hz, "has_pulse": pings.pulse is not None,
                 "units": {"time": "s", "amplitude": "ADC counts", "gimbal_roll": "deg", "gimbal_pitch": "deg"}}
        facts = {"n": n, "t_min": float(pings.time[0]), "t_max": float(pings.time[-1])}
        return arrays, attrs, facts, deps or {}

    def _build_labels(self, path: Path):
        labels = read_labels(path)
        return {}, {"geojson": labels.to_geojson()}, {"n": len(labels.classes)}, {}

    def _build_samples(self, path: Path, crs):
        samples = read_samples(path, crs)
        arrays = {name: (getattr(samples, name), ("sample",), None)
                  for name in ("x", "y", "depth", "thickness_mm", "weight_kg")}
        return arrays, {**samples.to_attrs(), "crs": crs}, {"n": len(samples)}, {"crs": crs}


def ingest_cruise(cruise_dir: str | Path, store_path: str | Path, *, settle_s: float = 2.0, wait_s: float = 0.0,
                  progress: Progress | None = None) -> IngestReport:
    """Ingest one cruise folder into its store (created if needed), under the store's write lock."""
    cruise_dir, store_path = Path(cruise_dir), Path(store_path)
    with StoreLock(store_path, wait_s=wait_s):
        store = CruiseStore.create(store_path)
        for leftover in store.path.glob(".manifest.json.*.tmp"):
            leftover.unlink(missing_ok=True)
        garbage = store.collect_garbage()
        report = _CruiseIngest(cruise_dir, store, settle_s=settle_s, progress=progress).run()
        report.garbage_removed = garbage + store.collect_garbage()
        if report.ingested or report.quarantined or report.garbage_removed or not (store.path / "dives" / "zarr.json").exists():
            store.consolidate()                       # a rerun that changes nothing writes nothing
        return report


def cruise_stores(incoming: str | Path, store: str | Path) -> list[tuple[Path, Path]]:
    """(cruise folder, its store): ``incoming`` into ``store``, or each cruise of a folder of cruises into
    ``store/<cruise>.zarr``."""
    incoming = Path(incoming)
    cruises = find_cruises(incoming)
    if not cruises:
        raise InputError(incoming, "folder", "expected a cruise folder (cruise.toml or <dive>/dive.toml) or a folder of them")
    if cruises == [incoming]:
        return [(incoming, Path(store))]
    return [(c, Path(store) / f"{c.name}.zarr") for c in cruises]


def ingest(incoming: str | Path, store: str | Path, **options) -> list[IngestReport]:
    """Ingest a cruise folder into ``store``, or a folder of cruises into ``store/<cruise>.zarr`` each."""
    return [ingest_cruise(cruise, path, **options) for cruise, path in cruise_stores(incoming, store)]
