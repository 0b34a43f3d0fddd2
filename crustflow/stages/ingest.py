"""Safe, incremental ingestion of ship folders into cruise stores.

Rules (the README's ingest section and ``docs/formats.md``):

* idempotent: files whose content (and inputs they depend on) the manifest
  already lists are skipped, and the manifest is only rewritten on a change;
* incremental: a file still being written (modified less than ``settle_s``
  ago, or changing while read) or failing to parse while its dive has no
  ``COMPLETE`` marker stays pending; after ``COMPLETE`` a failing file is
  quarantined (copied into the store with its error);
* re-sent files with the same content are no-ops, corrected files replace
  the old part and the manifest keeps the old hash in ``history``; a
  correction that fails after ``COMPLETE`` withdraws the old version from use;
* tiles and pings are checked against the dive's nav: a corrected nav.csv
  checks them again (and re-times tiles timed from it);
* crash-safe: each file becomes an immutable part under a fresh name and
  the manifest entry that makes it visible is written last (atomically);
* honest (issue #15): only regular files are read (symbolic links only with
  ``follow_symlinks``), a file with the content of another file of the same
  dive and kind is a duplicate, part names are unique per file path, parts
  are removed only when no entry uses them, lost parts are re-ingested, and
  files that parse but cannot be right (``plausibility``) are quarantined.

The rules for one file are :mod:`crustflow.stages.ingest_files`; what each kind of file becomes,
:mod:`crustflow.stages.ingest_parts`.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from ..errors import CrustflowError, InputError, StoreError
from ..io.files import is_dir_here, refusal
from ..io.meta import DiveMeta, check_id, read_cruise_toml, read_dive_toml
from ..io.points import NO_COLOUR_MESSAGE
from ..io.plausibility import check_same_crs, dives_overlap, shared_time_s
from ..store import CruiseStore, StoreLock
from .ingest_files import FileIngest, IngestReport, OverlapError, Pending, Progress
from .ingest_parts import SEGY_SUFFIXES, TRACK_FIELDS, Track, labels_part, nav_part, pings_part, points_part, samples_part

__all__ = ["IngestReport", "cruise_stores", "find_cruises", "ingest", "ingest_cruise", "is_cruise_folder"]

TILE_SUFFIXES = (".ply", ".las", ".laz")
PING_SUFFIXES = (".nc", *SEGY_SUFFIXES)


def is_cruise_folder(path: Path) -> bool:
    return (path / "cruise.toml").exists() or any((d / "dive.toml").exists() for d in path.iterdir()
                                                  if d.is_dir() and not d.is_symlink())


def find_cruises(incoming: Path) -> list[Path]:
    """``incoming`` itself if it is a cruise folder, else its cruise subfolders."""
    incoming = Path(incoming)
    if not incoming.exists():
        raise CrustflowError(f"{incoming}: no such folder (expected a cruise folder, or a folder of cruises)")
    if not incoming.is_dir():
        raise CrustflowError(f"{incoming}: not a folder; expected a cruise folder or a folder of cruises")
    if is_cruise_folder(incoming):
        return [incoming]
    return sorted(d for d in incoming.iterdir() if d.is_dir() and not d.name.startswith(".") and is_cruise_folder(d))


class _CruiseIngest(FileIngest):
    """The walk over one cruise folder: cruise.toml, each dive (dive.toml, nav.csv, tiles, pings, labels),
    samples.csv; each file through :meth:`FileIngest.handle`."""

    def __init__(self, cruise_dir: Path, store: CruiseStore, *, settle_s: float, progress: Progress | None,
                 follow_symlinks: bool = False):
        super().__init__(store, settle_s=settle_s, progress=progress, follow_symlinks=follow_symlinks)
        self.cruise_dir = cruise_dir
        self._tracks: dict[str, Track] = {}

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
            if cruise:                                  # said: the results that read them are stale now
                self.report.constants_changed = changed_constants(cruise.get("config") or {}, record["config"])
            self.manifest["cruise"] = record
            self.commit()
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
            self.handle(None, "samples.csv", samples, "samples", True, lambda p: samples_part(p, crs),
                         {"crs": crs})
        self.report.usable = self.store.usable_dives()      # what a hand-off to ``process`` may name
        self.save_cache()
        return self.report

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
            self.commit()
        if complete:
            self.report.complete.append(dive)
        toml = dive_dir / "dive.toml"
        if not (toml.exists() or toml.is_symlink()):
            self.mark_pending(dive, "dive.toml", "waiting for dive.toml")
            return

        def build_meta(path: Path):
            meta = read_dive_toml(path, folder_name=dive, config=self.config)
            if meta.cruise != self.manifest["cruise"]["id"]:
                raise InputError(path, "[dive].cruise", f"expected the cruise id {self.manifest['cruise']['id']!r}, got {meta.cruise!r}")
            check_same_crs(path, meta.crs, self.manifest["cruise"].get("crs"))
            return {}, meta.to_attrs(), {"meta": meta.to_attrs()}, {}

        self.handle(dive, "dive.toml", toml, "meta", complete, build_meta)
        entry = info["files"].get("dive.toml")
        if entry is None:
            return                                      # pending or quarantined: nothing else can be trusted
        if info["meta"] != entry["meta"]:
            info["meta"] = entry["meta"]
            self.commit()
        meta = DiveMeta.from_attrs(info["meta"])
        nav_path = dive_dir / "nav.csv"
        if nav_path.exists() or nav_path.is_symlink():
            deps = {"section_length_m": self.config.section_length_m, "crs": meta.crs}
            self.handle(dive, "nav.csv", nav_path, "nav", complete, lambda p: self._build_nav(p, dive, meta, deps), deps)
        else:
            self.mark_pending(dive, "nav.csv", "waiting for nav.csv")
        checked = {"nav": info["files"].get("nav.csv", {}).get("sha256")}    # tiles and pings: checked against it
        calls = {}
        for sub, kind, suffixes in (("points", "points", TILE_SUFFIXES), ("pings", "pings", PING_SUFFIXES)):
            folder = dive_dir / sub
            if not is_dir_here(folder, follow_symlinks=self.follow_symlinks):
                if folder.is_symlink():
                    self.skip(dive, sub + "/", "symbolic link to a folder (pass --follow-symlinks to read it)")
                continue
            for path in sorted(folder.iterdir(), key=_arrival):
                if path.name.startswith(".") or path.suffix.lower() not in suffixes:
                    continue
                calls[f"{sub}/{path.name}"] = self._data_file(dive, meta, sub, kind, path, complete, checked)
        for call in calls.values():
            call()
        for name in self.stale_duplicates(dive) + self.stale_overlaps(dive):   # an original corrected after its
            if name in calls:                                                  # duplicate or overlap was judged
                calls[name]()
        labels = dive_dir / "labels.geojson"
        if labels.exists() or labels.is_symlink():
            # in the dive CRS (projected from WGS84 when it can only be that) and over the track: checked against the nav
            self.handle(dive, "labels.geojson", labels, "labels", complete,
                        lambda p: labels_part(p, meta.crs, self.config, self._track(dive, "label polygons")),
                        {"crs": meta.crs}, checked)

    def _data_file(self, dive: str, meta: DiveMeta, sub: str, kind: str, path: Path, complete: bool,
                   checked: dict) -> Callable[[], bool]:
        """The call that ingests one tile or ping file."""
        name = f"{sub}/{path.name}"
        if kind == "pings" and path.suffix.lower() in SEGY_SUFFIXES:
            # the [pings.segy] mapping of dive.toml is an input: a changed mapping re-reads the file
            deps = {"segy": meta.segy}
            return lambda: self.handle(dive, name, path, kind, complete,
                                       lambda p: self._build_pings(p, dive, meta.segy, deps), deps, checked)
        builder = self._build_points if kind == "points" else self._build_pings
        return lambda: self.handle(dive, name, path, kind, complete, lambda p: builder(p, dive), None, checked)

    # --- what each file becomes (crustflow.stages.ingest_parts) ----------------
    def _track(self, dive: str, what: str) -> Track:
        """The dive's ingested navigation (sha, time, x, y, depth, altitude), read once per run; tiles and pings
        wait for it."""
        nav_entry = self.manifest["dives"][dive]["files"].get("nav.csv")
        if nav_entry is None:
            raise Pending(f"waits for nav.csv ({what} are checked against the track)")
        cached = self._tracks.get(dive)
        if cached is None or cached.sha256 != nav_entry["sha256"]:
            nav = self.store.nav_arrays(dive, TRACK_FIELDS)
            cached = Track(nav_entry["sha256"], *(nav[name] for name in TRACK_FIELDS))
            self._tracks[dive] = cached
        return cached

    def _build_nav(self, path: Path, dive: str, meta: DiveMeta, deps: dict):
        part = nav_part(path, dive, meta, self.config, deps)
        self._check_other_dives(path, dive, meta, part[0]["time"][0], part[0]["x"][0], part[0]["y"][0])
        return part

    def _check_other_dives(self, path: Path, dive: str, meta: DiveMeta, time, x, y) -> None:
        """A nav.csv must not be of the time of another ingested dive of its vehicle, nor on another dive's track at
        its time (``crustflow.io.plausibility.dives_overlap``): that is one dive delivered twice under two ids, and
        its tonnes would be counted twice. The dive ingested first is kept; the other's nav.csv is quarantined (an
        :class:`OverlapError` naming both dives and both time ranges), which stops that dive."""
        for other, info in sorted(self.manifest["dives"].items()):
            entry = info["files"].get("nav.csv")
            if other == dive or entry is None or not info.get("meta") or \
                    shared_time_s(time[0], time[-1], entry["t_min"], entry["t_max"]) <= self.config.dive_overlap_tolerance_s:
                continue
            theirs = self.store.nav_arrays(other, ("time", "x", "y"))
            why = dives_overlap(time, x, y, meta.vehicle, theirs["time"], theirs["x"], theirs["y"],
                                info["meta"].get("vehicle", ""), tolerance_s=self.config.dive_overlap_tolerance_s,
                                same_track_m=self.config.same_track_m)
            if why is None:
                continue
            a0, a1 = entry["t_min"], entry["t_max"]
            raise OverlapError(path, f"expected no navigation of the time of another dive of {why} (one dive "
                               f"delivered twice under two ids would be counted twice), got {time[0]:.3f}-"
                               f"{time[-1]:.3f} s, which overlaps {other}/nav.csv's {a0:.3f}-{a1:.3f} s "
                               f"({shared_time_s(time[0], time[-1], a0, a1):.3f} s shared); {other} is kept, "
                               f"this dive {dive} waits for a nav.csv of its own", "nav.csv", entry["sha256"], other)

    def _build_points(self, path: Path, dive: str):
        part = points_part(path, self.config, self._track(dive, "point times and positions"))
        if part[1].get("has_colour") is False:          # ingested, but the classifier will lack its colours
            self.report.warnings[f"{dive}/points/{path.name}"] = NO_COLOUR_MESSAGE
            self.progress("warning", dive, f"points/{path.name}", NO_COLOUR_MESSAGE)
        return part

    def _build_pings(self, path: Path, dive: str, segy: dict | None = None, deps: dict | None = None):
        return pings_part(path, self.config, self._track(dive, "ping times"), segy=segy, deps=deps)


def changed_constants(old: dict, new: dict) -> dict[str, list]:
    """The constants whose values differ between two records of ``Config.values()`` (the store's manifest, and
    cruise.toml as read now): name -> [old, new], compared as JSON (the manifest gives a tuple back as a list). A
    constant one record lacks (another crustflow version added or removed it) is None there."""
    import json

    def plain(value):
        return json.loads(json.dumps(value))

    return {name: [plain(old.get(name)), plain(new.get(name))] for name in sorted(set(old) | set(new))
            if plain(old.get(name)) != plain(new.get(name))}


def _arrival(path: Path) -> tuple[int, str]:
    """Files in the order they arrived (modification time, then name): of two files that hold the same data the
    one that came first is ingested, the other is the duplicate or the overlap."""
    try:
        return os.lstat(path).st_mtime_ns, path.name
    except OSError:
        return 0, path.name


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
            if report.ingested or report.rechecked or report.quarantined or report.garbage_removed or repaired \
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
    """Ingest a cruise folder into ``store``, or a folder of cruises into ``store/<cruise>.zarr`` each.

    In a folder of cruises, one cruise that cannot be ingested (a bad ``cruise.toml``, a store in use) does
    not stop the others: they are ingested, then the failures are raised together (the first one's kind)."""
    pairs = cruise_stores(incoming, store)
    if len(pairs) == 1 and pairs[0][0] == Path(incoming):
        return [ingest_cruise(*pairs[0], **options)]
    reports, failures = [], []
    for cruise, path in pairs:
        try:
            reports.append(ingest_cruise(cruise, path, **options))
        except CrustflowError as exc:
            failures.append(exc)
    if failures:
        error = CrustflowError(f"{len(failures)} of {len(pairs)} cruises not ingested (the others were): "
                               + "; ".join(str(exc) for exc in failures))
        error.exit_code = failures[0].exit_code
        error.reports = reports
        raise error
    return reports
