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
  the manifest entry that makes it visible is written last (atomically);
* honest (issue #15): only regular files are read (symbolic links only with
  ``follow_symlinks``), a file with the content of another file of the same
  dive and kind is a duplicate, part names are unique per file path, parts
  are removed only when no entry uses them, lost parts are re-ingested, and
  files that parse but cannot be right (``plausibility``) are quarantined.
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

from ..errors import InputError, StoreError
from ..io.files import is_dir_here, refusal
from ..io.meta import DiveMeta, check_id, read_cruise_toml, read_dive_toml
from ..io.points import NO_COLOUR_MESSAGE
from ..io.plausibility import check_same_crs, items_held
from ..store import CruiseStore, StoreLock, atomic_write_text, layout
from .ingest_parts import SEGY_SUFFIXES, Track, labels_part, nav_part, pings_part, points_part, samples_part

TILE_SUFFIXES = (".ply", ".las", ".laz")
PING_SUFFIXES = (".nc", *SEGY_SUFFIXES)
Progress = Callable[[str, str, str], None]   # (event, dive or "", file, detail) -> None


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def is_cruise_folder(path: Path) -> bool:
    return (path / "cruise.toml").exists() or any((d / "dive.toml").exists() for d in path.iterdir()
                                                  if d.is_dir() and not d.is_symlink())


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
    skipped: dict[str, str] = field(default_factory=dict)       # files not read (links, FIFOs, devices) and why
    duplicates: dict[str, str] = field(default_factory=dict)    # file -> the ingested file with the same content
    repaired: list[str] = field(default_factory=list)          # entries whose part was missing, dropped to re-ingest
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


def _sha256(path: Path, size: int) -> str:
    """SHA-256 of the first ``size`` bytes (the size seen by ``stat``); a file that holds more is still growing."""
    digest = hashlib.sha256()
    left = size
    with open(path, "rb") as stream:
        while left > 0:
            block = stream.read(min(left, 1 << 22))
            if not block:
                raise _Pending("changed while being read (shorter than its size)")
            digest.update(block)
            left -= len(block)
        if stream.read(1):
            raise _Pending("changed while being read (grew)")
    return digest.hexdigest()


def _part_name(dive: str | None, kind: str, name: str, sha: str, deps: dict[str, Any]) -> str:
    # the file's name is in the key: two names never share a part (tile_0.ply and tile.0.ply have one stem)
    key = hashlib.sha256(f"{name}|{sha}|{json.dumps(deps, sort_keys=True)}".encode()).hexdigest()[:12]
    return layout.part(dive, kind, Path(name).name.replace(".", "_"), key)


class _Pending(Exception):
    """The file is not ready yet; the message says why."""


class _CruiseIngest:
    def __init__(self, cruise_dir: Path, store: CruiseStore, *, settle_s: float, progress: Progress | None,
                 follow_symlinks: bool = False):
        self.cruise_dir = cruise_dir
        self.store = store
        self.settle_s = settle_s
        self.follow_symlinks = follow_symlinks
        self._tracks: dict[str, Track] = {}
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
        """The file's SHA-256, from the cache when size, mtime, ctime and inode are all unchanged: restoring
        an mtime (touch -r, rsync -t) changes the ctime, so a same-size correction is always re-read."""
        key = str(path.resolve())
        facts = [stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns, stat.st_ino]
        cached = self.stat_cache.get(key)
        if cached and cached[:-1] == facts:
            return cached[-1]
        sha = _sha256(path, stat.st_size)
        self.stat_cache[key] = [*facts, sha]
        return sha

    def _settled_stat(self, path: Path, complete: bool):
        """The file's stat once it has not changed for ``settle_s``. Before ``COMPLETE`` a fresh file stays
        pending; after it, ingest waits out the rest of the settle time (a file may still be arriving)."""
        stat = path.stat()
        for _ in range(3):
            age = _time.time() - stat.st_mtime
            if age >= self.settle_s:
                return stat
            if not complete:
                break
            _time.sleep(min(self.settle_s - age, self.settle_s))
            stat = path.stat()
        raise _Pending(f"still being written (modified {_time.time() - stat.st_mtime:.1f} s ago)")

    def _extra_state(self, dive: str | None, what: str) -> dict:
        """``skipped`` or ``duplicates`` of a dive (or of the cruise), created on first use."""
        holder = self.manifest.setdefault("cruise_state", {"pending": {}, "quarantined": {}}) if dive is None \
            else self.manifest["dives"][dive]
        return holder.setdefault(what, {})

    def _skip(self, dive: str | None, name: str, why: str) -> None:
        skipped = self._extra_state(dive, "skipped")
        if skipped.get(name) != why:
            skipped[name] = why
            self._commit()
        self.report.skipped[self._label(dive, name)] = why
        self.progress("skipped", dive or "", name, why)

    def _duplicate_of(self, files: dict, name: str, kind: str, sha: str) -> str | None:
        return next((other for other, e in sorted(files.items())
                     if other != name and e["kind"] == kind and e["sha256"] == sha), None)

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
        why = refusal(path, follow_symlinks=self.follow_symlinks)
        if why is not None:
            pending.pop(name, None)
            self._skip(dive, name, why)
            return False
        if self._extra_state(dive, "skipped").pop(name, None) is not None:
            self._commit()
        duplicates = self._extra_state(dive, "duplicates")
        try:
            stat = self._settled_stat(path, complete)
            sha = self._hash(path, stat)
            old = files.get(name)
            original = None if old and old["sha256"] == sha else self._duplicate_of(files, name, kind, sha)
            if original is not None:
                self._mark_duplicate(dive, name, original, sha, old)
                return old is not None
            if duplicates.pop(name, None) is not None:
                self._commit()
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
                self._quarantine(dive, name, path, sha, str(exc), kind, deps_before)
                return True
            after = path.stat()
            if (after.st_size, after.st_mtime_ns) != (stat.st_size, stat.st_mtime_ns):
                raise _Pending("changed while being read")
        except _Pending as why:
            self._mark_pending(dive, name, str(why))
            return False
        except OSError as exc:          # a ship file we may not read (permissions, a vanished file)
            if str(exc.filename or "").startswith(str(self.store.path)):
                raise                   # the store's own: a one-line StoreError from ingest_cruise
            self._mark_pending(dive, name, f"cannot be read ({exc.strerror or exc})")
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
        if old and old["part"] != part and old["part"] not in self.store.visible_parts(self.manifest):
            self.store.remove_part(old["part"])
        self.report.ingested.append(label)
        self.progress("ingested", dive or "", name, ", ".join(f"{k}={v}" for k, v in facts.items() if k in ("n", "time_source")))
        return True

    def _mark_duplicate(self, dive: str | None, name: str, original: str, sha: str, old: dict | None) -> None:
        """Same bytes as an ingested file of the same dive and kind: listed, not ingested (counted once)."""
        files, pending, quarantined = self._files_state(dive)
        duplicates = self._extra_state(dive, "duplicates")
        record = {"sha256": sha, "of": original}
        changed = duplicates.get(name) != record or old is not None or name in pending or name in quarantined
        duplicates[name] = record
        for holder in (files, pending, quarantined):
            holder.pop(name, None)
        if changed:
            self._commit()
        if old and old["part"] not in self.store.visible_parts(self.manifest):
            self.store.remove_part(old["part"])
        self.report.duplicates[self._label(dive, name)] = original
        self.progress("duplicate", dive or "", name, f"same content as {original}")

    def _deps_current(self, entry: dict) -> bool:
        deps = entry.get("deps", {})
        if "nav" in deps:
            dive = entry["part"].split("/")[1]
            nav = self.manifest["dives"].get(dive, {}).get("files", {}).get("nav.csv")
            return nav is not None and nav["sha256"] == deps["nav"]
        return True

    def _quarantine(self, dive: str | None, name: str, path: Path, sha: str, error: str, kind: str,
                    deps: dict[str, Any] | None = None) -> None:
        files, pending, quarantined = self._files_state(dive)
        target = layout.quarantine_copy(self.store.path, dive, name, sha)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        atomic_write_text(target.with_name(target.name + ".error.txt"), error + "\n")
        quarantined[name] = {"sha256": sha, "error": error, "copy": target.relative_to(self.store.path).as_posix(),
                             "at": _now(), "kind": kind, "held": items_held(path, kind), **({"deps": deps} if deps else {})}
        pending.pop(name, None)
        self._commit()
        self.report.quarantined[self._label(dive, name)] = error
        self.progress("quarantined", dive or "", name, error)

    # --- cruise -------------------------------------------------------------
    def run(self) -> IngestReport:
        toml = self.cruise_dir / "cruise.toml"
        why = refusal(toml, follow_symlinks=self.follow_symlinks) if toml.is_symlink() or toml.exists() else None
        if why is not None:
            raise InputError(toml, "file", f"expected a regular file, got a {why}")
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
        for dive_dir in sorted(d for d in self.cruise_dir.iterdir() if not d.name.startswith(".")):
            if is_dir_here(dive_dir, follow_symlinks=self.follow_symlinks):
                self._dive(dive_dir)
            elif dive_dir.is_symlink() and dive_dir.is_dir():
                self.report.skipped[dive_dir.name] = "symbolic link to a folder (pass --follow-symlinks to read it)"
                self.progress("skipped", dive_dir.name, "", self.report.skipped[dive_dir.name])
        samples = self.cruise_dir / "samples.csv"
        if samples.exists() or samples.is_symlink():
            crs = meta.crs or next((d["meta"]["crs"] for _, d in sorted(self.manifest["dives"].items()) if d.get("meta")), None)
            self._handle(None, "samples.csv", samples, "samples", True, lambda p: samples_part(p, crs),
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
        self._tracks.pop(dive, None)
        complete = (dive_dir / "COMPLETE").exists()
        if complete != info["complete"]:
            info["complete"] = complete
            if complete:
                self.report.completed.append(dive)
            self._commit()
        if complete:
            self.report.complete.append(dive)
        toml = dive_dir / "dive.toml"
        if not (toml.exists() or toml.is_symlink()):
            self._mark_pending(dive, "dive.toml", "waiting for dive.toml")
            return
        meta_holder: dict[str, DiveMeta] = {}

        def build_meta(path: Path):
            meta = read_dive_toml(path, folder_name=dive)
            if meta.cruise != self.manifest["cruise"]["id"]:
                raise InputError(path, "[dive].cruise", f"expected the cruise id {self.manifest['cruise']['id']!r}, got {meta.cruise!r}")
            check_same_crs(path, meta.crs, self.manifest["cruise"].get("crs"))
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
        if nav_path.exists() or nav_path.is_symlink():
            deps = {"section_length_m": self.config.section_length_m, "crs": meta.crs}
            self._handle(dive, "nav.csv", nav_path, "nav", complete, lambda p: nav_part(p, dive, meta, self.config, deps), deps)
        else:
            self._mark_pending(dive, "nav.csv", "waiting for nav.csv")
        for sub, kind, suffixes in (("points", "points", TILE_SUFFIXES), ("pings", "pings", PING_SUFFIXES)):
            folder = dive_dir / sub
            if not is_dir_here(folder, follow_symlinks=self.follow_symlinks):
                if folder.is_symlink():
                    self._skip(dive, sub + "/", "symbolic link to a folder (pass --follow-symlinks to read it)")
                continue
            for path in sorted(folder.iterdir()):
                if path.name.startswith(".") or path.suffix.lower() not in suffixes:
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
        if labels.exists() or labels.is_symlink():
            self._handle(dive, "labels.geojson", labels, "labels", complete, labels_part)

    def _mark_pending(self, dive: str | None, name: str, reason: str) -> None:
        pending = self._files_state(dive)[1]
        if pending.get(name) != {"reason": reason}:
            pending[name] = {"reason": reason}
            self._commit()
        self.report.pending[self._label(dive, name)] = reason
        self.progress("pending", dive or "", name, reason)

    # --- what each file becomes (crustflow.stages.ingest_parts) ----------------
    def _track(self, dive: str, what: str) -> Track:
        """The dive's ingested navigation (sha, time, x, y), read once per run; tiles and pings wait for it."""
        nav_entry = self.manifest["dives"][dive]["files"].get("nav.csv")
        if nav_entry is None:
            raise _Pending(f"waits for nav.csv ({what} are checked against the track)")
        cached = self._tracks.get(dive)
        if cached is None or cached[0] != nav_entry["sha256"]:
            nav = self.store.nav_arrays(dive)
            cached = (nav_entry["sha256"], nav["time"], nav["x"], nav["y"])
            self._tracks[dive] = cached
        return cached

    def _build_points(self, path: Path, dive: str):
        part = points_part(path, self._track(dive, "point times and positions"))
        if part[1].get("has_colour") is False:          # ingested, but the classifier will lack its colours
            self.report.warnings[f"{dive}/points/{path.name}"] = NO_COLOUR_MESSAGE
            self.progress("warning", dive, f"points/{path.name}", NO_COLOUR_MESSAGE)
        return part

    def _build_pings(self, path: Path, dive: str, segy: dict | None = None, deps: dict | None = None):
        return pings_part(path, self.config, self._track(dive, "ping times"), segy=segy, deps=deps)


def ingest_cruise(cruise_dir: str | Path, store_path: str | Path, *, settle_s: float = 2.0, wait_s: float = 0.0,
                  progress: Progress | None = None, follow_symlinks: bool = False) -> IngestReport:
    """Ingest one cruise folder into its store (created if needed), under the store's write lock.

    A store that cannot be written (read-only file system, full disk, no permission) is a
    :class:`StoreError` of one line.
    """
    cruise_dir, store_path = Path(cruise_dir), Path(store_path)
    try:
        with StoreLock(store_path, wait_s=wait_s):
            store = CruiseStore.create(store_path)
            for leftover in store.path.glob(".manifest.json.*.tmp"):
                leftover.unlink(missing_ok=True)
            garbage = store.collect_garbage()
            repaired = store.drop_lost_parts()
            run = _CruiseIngest(cruise_dir, store, settle_s=settle_s, progress=progress, follow_symlinks=follow_symlinks)
            report = run.run()
            report.repaired = repaired
            report.garbage_removed = garbage + store.collect_garbage()
            if report.ingested or report.quarantined or report.garbage_removed or repaired \
                    or not (store.path / "dives" / "zarr.json").exists():
                store.consolidate()                   # a rerun that changes nothing writes nothing
            return report
    except OSError as exc:
        raise StoreError(f"{store_path}: cannot write the store ({exc.strerror or exc}"
                         f"{': ' + exc.filename if getattr(exc, 'filename', None) else ''})") from None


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
