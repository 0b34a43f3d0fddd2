"""The rules for one ship file at ingest: when it is read, what it becomes in the manifest, and what happens
to the version it replaces. The walk over a cruise folder is :mod:`crustflow.stages.ingest`; what each kind of
file becomes as a store part is :mod:`crustflow.stages.ingest_parts`.

A file is, after this module's :meth:`FileIngest.handle`, exactly one of: *ingested* (an entry of the
manifest's ``files``, pointing to its part), *pending* (with the reason), *quarantined* (a copy in the store
with its error), *skipped* (not a regular file) or a *duplicate* (the content of another ingested file). A
corrected file that fails after ``COMPLETE`` withdraws the version it replaces (issue #15): results must not
stand on bytes the ship has replaced, so the old entry leaves ``files`` (the readers stop using it) and is kept
with the quarantine record (its part too, so nothing is lost), until a valid file arrives.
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

from ..config import Config
from ..errors import InputError
from ..io.files import refusal
from ..io.plausibility import items_held, same_place_share, shared_range, shared_time_s, time_ranges_overlap
from ..store import CruiseStore, atomic_write_text, layout

Progress = Callable[[str, str, str, str], None]   # (event, dive or "", file, detail) -> None
Build = Callable[[Path], tuple[dict, dict, dict, dict]]    # path -> (arrays, attrs, entry facts, deps)


def now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


# The version of ingest's checks: raised when a check is added or changed, so that the files of stores ingested
# before are judged again under it at their next ingest (1: session 10, after the nav, cross-dive and ping-gap
# checks of session 9, which files ingested before them had not had)
INGEST_RULES = 1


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
    withdrawn: dict[str, str] = field(default_factory=dict)    # file -> why its ingested version is no longer used
    rechecked: list[str] = field(default_factory=list)         # files judged again: a corrected nav.csv, changed constants or checks
    completed: list[str] = field(default_factory=list)      # dives whose COMPLETE marker appeared in this run
    complete: list[str] = field(default_factory=list)       # every dive with its marker, after this run
    warnings: dict[str, str] = field(default_factory=dict)  # ingested, but with something the later stages lack
    # constant -> [the store's value, cruise.toml's] where they differ (``process`` recomputes what reads them)
    constants_changed: dict[str, list] = field(default_factory=dict)
    usable: list[str] = field(default_factory=list)            # the dives that can be processed after this run

    def as_dict(self) -> dict[str, Any]:
        return self.__dict__.copy()

    def ready_dives(self) -> list[str]:
        """Complete dives that this run changed: newly complete, or complete and given new, corrected,
        re-checked or withdrawn files, or every complete dive when the cruise's constants changed (what a
        scheduled ingest hands on to ``process``, which skips the sections whose stages read none of them)."""
        if self.constants_changed:           # not a dive whose nav or dive.toml is quarantined: plan() refuses it
            return sorted(set(self.complete) & set(self.usable))
        labels = [*self.ingested, *self.rechecked, *self.withdrawn]
        changed = {label.split("/", 1)[0] for label in labels if "/" in label}
        return sorted(set(self.completed) | (changed & set(self.complete)))


class Pending(Exception):
    """The file is not ready yet; the message says why. ``seen`` is the file's state (size, mtime, ctime, inode)
    when its modification time lay in the future, kept with the pending entry to see it unchanged next time."""

    def __init__(self, reason: str, seen: list[int] | None = None):
        super().__init__(reason)
        self.seen = seen


class OverlapError(InputError):
    """A tile or ping file holding items of the time of another ingested file of its dive and kind, or a nav.csv
    of the time of another dive of its vehicle: the same data under a second name. ``of`` is that file (of the
    dive ``of_dive``, when another), with the content (``of_sha256``) it overlapped: when that file changes, the
    quarantined one is judged again."""

    def __init__(self, path: Path, expected: str, of: str, of_sha256: str, of_dive: str | None = None):
        super().__init__(path, "times", expected)
        self.of, self.of_sha256, self.of_dive = of, of_sha256, of_dive

    def record(self) -> dict[str, str]:
        """What the quarantine entry keeps of the file overlapped (``overlaps``)."""
        return {"of": self.of, "sha256": self.of_sha256, **({"dive": self.of_dive} if self.of_dive else {})}


def sha256_of(path: Path, size: int) -> str:
    """SHA-256 of the first ``size`` bytes (the size seen by ``stat``); a file that holds more is still growing."""
    digest = hashlib.sha256()
    left = size
    with open(path, "rb") as stream:
        while left > 0:
            block = stream.read(min(left, 1 << 22))
            if not block:
                raise Pending("changed while being read (shorter than its size)")
            digest.update(block)
            left -= len(block)
        if stream.read(1):
            raise Pending("changed while being read (grew)")
    return digest.hexdigest()


def part_name(dive: str | None, kind: str, name: str, sha: str, deps: dict[str, Any]) -> str:
    # the file's name is in the key: two names never share a part (tile_0.ply and tile.0.ply have one stem)
    key = hashlib.sha256(f"{name}|{sha}|{json.dumps(deps, sort_keys=True)}".encode()).hexdigest()[:12]
    return layout.part(dive, kind, Path(name).name.replace(".", "_"), key)


class FileIngest:
    """Per-file rules over one store's manifest (held in memory, written after every change)."""

    def __init__(self, store: CruiseStore, *, settle_s: float, progress: Progress | None, follow_symlinks: bool):
        self.store = store
        self.settle_s = settle_s
        self.follow_symlinks = follow_symlinks
        self.progress = progress or (lambda *a: None)
        self.manifest = store.manifest()
        self.report = IngestReport(str(store.path))
        self.config = Config()          # the cruise's, once its cruise.toml is read
        self.cache_path = store.path / layout.STAT_CACHE
        try:
            self.stat_cache: dict[str, list] = json.loads(self.cache_path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            self.stat_cache = {}

    # --- state ------------------------------------------------------------------
    def commit(self) -> None:
        self.store.write_manifest(self.manifest)

    def save_cache(self) -> None:
        atomic_write_text(self.cache_path, json.dumps(self.stat_cache))

    def files_state(self, dive: str | None) -> tuple[dict, dict, dict]:
        if dive is None:
            holder = self.manifest.setdefault("cruise_state", {"pending": {}, "quarantined": {}})
            return self.manifest["cruise_files"], holder["pending"], holder["quarantined"]
        info = self.manifest["dives"][dive]
        return info["files"], info["pending"], info["quarantined"]

    def extra_state(self, dive: str | None, what: str) -> dict:
        """``skipped`` or ``duplicates`` of a dive (or of the cruise), created on first use."""
        holder = self.manifest.setdefault("cruise_state", {"pending": {}, "quarantined": {}}) if dive is None \
            else self.manifest["dives"][dive]
        return holder.setdefault(what, {})

    @staticmethod
    def label(dive: str | None, name: str) -> str:
        return f"{dive}/{name}" if dive else name

    # --- reading a file ---------------------------------------------------------
    def _hash(self, path: Path, stat) -> str:
        """The file's SHA-256, from the cache when size, mtime, ctime and inode are all unchanged: restoring
        an mtime (touch -r, rsync -t) changes the ctime, so a same-size correction is always re-read."""
        key = str(path.resolve())
        facts = [stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns, stat.st_ino]
        cached = self.stat_cache.get(key)
        if cached and cached[:-1] == facts:
            return cached[-1]
        sha = sha256_of(path, stat.st_size)
        self.stat_cache[key] = [*facts, sha]
        return sha

    def _settled_stat(self, path: Path, complete: bool, pending: dict | None = None):
        """The file's stat once it has not changed for ``settle_s``. Before ``COMPLETE`` a fresh file stays
        pending; after it, ingest waits out the rest of the settle time (a file may still be arriving).

        A modification time in the future (the ship's clock ahead of this machine's) says nothing of the file's
        age. Such a file is settled once this machine has seen it unchanged (size, mtime, ctime, inode) for
        ``settle_s``: across two ingests (the state seen is kept with its pending entry) or, after ``COMPLETE``,
        across the wait. A file read before in its present state (the stat cache) is settled."""
        stat = path.stat()
        facts = [stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns, stat.st_ino]
        if self.stat_cache.get(str(path.resolve()), [])[:-1] == facts:
            return stat                 # hashed once settled, and unchanged since
        seen = (pending or {}).get("seen")
        if seen == facts and _time.time() - float(pending.get("seen_at", _time.time())) >= self.settle_s:
            return stat                 # unchanged since the last ingest, settle_s ago or more
        for _ in range(3):
            age = _time.time() - stat.st_mtime
            if age >= self.settle_s:
                return stat
            if not complete:
                break
            _time.sleep(min(self.settle_s - age, self.settle_s))
            before, stat = facts, path.stat()
            facts = [stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns, stat.st_ino]
            if age < 0 and facts == before:
                return stat             # in the future, but unchanged over settle_s of this machine's clock
        age = _time.time() - stat.st_mtime
        if age < 0:
            raise Pending(f"its modification time is {-age:.1f} s in the future: the ship's clock is ahead of this "
                          f"machine's? It is taken once unchanged for {self.settle_s:g} s (at the next ingest)", facts)
        raise Pending(f"still being written (modified {age:.1f} s ago)")

    # --- one file ---------------------------------------------------------------
    def handle(self, dive: str | None, name: str, path: Path, kind: str, complete: bool, build: Build,
               deps_before: dict[str, Any] | None = None, checked: dict[str, Any] | None = None) -> bool:
        """Ingest one file; returns True if it changed the store. ``deps_before`` are the inputs besides the
        file that its part is made from (known before reading it); ``checked`` the inputs it is only checked
        against (the dive's nav, for tiles and pings), to which the constants it is judged by are added
        (``Config.judged_by``, with ``INGEST_RULES``): a change of any reads the file again. A file read again
        whose part comes out the same keeps its part, so nothing downstream of it is computed again."""
        files, pending, quarantined = self.files_state(dive)
        label = self.label(dive, name)
        why = refusal(path, follow_symlinks=self.follow_symlinks)
        if why is not None:
            pending.pop(name, None)
            self.skip(dive, name, why)
            return False
        if self.extra_state(dive, "skipped").pop(name, None) is not None:
            self.commit()
        deps_before = deps_before or {}
        # what it is judged by: a file ingested or quarantined under other constants, or by older rules, is judged again
        checked = {**(checked or {}), "judged_by": {"rules": INGEST_RULES, **self.config.judged_by(kind)}}
        try:
            stat = self._settled_stat(path, complete, pending.get(name))
            sha = self._hash(path, stat)
            old = files.get(name)
            original = None if old and old["sha256"] == sha else self._duplicate_of(files, name, kind, sha)
            if original is not None:
                self._mark_duplicate(dive, name, original, sha, old)
                return old is not None
            if self.extra_state(dive, "duplicates").pop(name, None) is not None:
                self.report.duplicates.pop(label, None)      # its original changed: no longer a duplicate
                self.commit()
            if old and old["sha256"] == sha and old.get("deps", {}) == {**old.get("deps", {}), **deps_before} \
                    and self._checked_with(old, checked):
                if pending.pop(name, None) is not None:
                    self.commit()
                self.report.unchanged += 1
                return False
            q = quarantined.get(name)
            if q and q["sha256"] == sha and q.get("deps", {}) == deps_before and q.get("checked", {}) == checked \
                    and not self._overlap_gone(files, q):
                if pending.pop(name, None) is not None:
                    self.commit()
                self.report.quarantined[label] = q["error"]
                if q.get("withdrawn"):
                    self.report.withdrawn[label] = _withdrawn_reason(q["withdrawn"])
                return False
            try:
                arrays, attrs, facts, deps = build(path)
                self._check_overlap(dive, files, name, path, kind, arrays, facts)
            except InputError as exc:
                if not complete and old and old["sha256"] == sha:     # the same bytes, against changed inputs
                    raise Pending(f"fails its checks against the dive's changed inputs (quarantined, and the "
                                  f"ingested version withdrawn, if still so at COMPLETE): {exc}") from None
                if not complete and isinstance(exc, OverlapError):
                    raise Pending(f"{exc} (quarantined if still so at COMPLETE)") from None
                if not complete:
                    raise Pending(f"does not parse yet: {exc}") from None
                overlap = exc.record() if isinstance(exc, OverlapError) else None
                self._quarantine(dive, name, path, sha, str(exc), kind, deps_before, checked, overlap)
                return True
            after = path.stat()
            if (after.st_size, after.st_mtime_ns) != (stat.st_size, stat.st_mtime_ns):
                raise Pending("changed while being read")
        except Pending as why:
            self.mark_pending(dive, name, str(why), why.seen)
            return False
        except OSError as exc:          # a ship file we may not read (permissions, a vanished file)
            if str(exc.filename or "").startswith(str(self.store.path)):
                raise                   # the store's own: a one-line StoreError from ingest_cruise
            self.mark_pending(dive, name, f"cannot be read ({exc.strerror or exc})")
            return False
        self._write(dive, name, kind, sha, stat.st_size, (arrays, attrs, facts, deps), checked)
        return True

    @staticmethod
    def _checked_with(entry: dict, checked: dict[str, Any]) -> bool:
        """Whether ``entry`` was checked against these inputs (a part derived from the nav has it in its deps)."""
        was = {**entry.get("checked", {}), **{k: v for k, v in entry.get("deps", {}).items() if k in checked}}
        return all(was.get(k) == v for k, v in checked.items())

    def _write(self, dive: str | None, name: str, kind: str, sha: str, size: int, built: tuple,
               checked: dict[str, Any]) -> None:
        """The file's part (unless the entry it replaces has that very part: a re-check that passed), then the
        manifest entry that makes it visible, then the replaced part's removal when nothing uses it."""
        arrays, attrs, facts, deps = built
        files, pending, quarantined = self.files_state(dive)
        label = self.label(dive, name)
        withdrawn = quarantined.get(name, {}).get("withdrawn")
        old = files.get(name) or withdrawn
        part = part_name(dive, kind, name, sha, deps)
        reuse = old is not None and old["part"] == part and (self.store.path / part / "zarr.json").exists()
        if not reuse:                                  # parts are immutable: a part of that name has this content
            self.store.write_part(part, arrays, attrs)
        recheck = old is not None and old["sha256"] == sha and old.get("deps", {}) == deps and withdrawn is None
        entry = {"kind": kind, "sha256": sha, "size": size, "part": part, "deps": deps,
                 **({"checked": checked} if checked else {}), "ingested_at": now(), **facts}
        if old:
            history = list(old.get("history", []))
            if old["sha256"] != sha:
                history.append({"sha256": old["sha256"], "size": old["size"], "replaced_at": now()})
                self.report.replaced.append(label)
            entry["history"] = history
        if recheck:
            entry["ingested_at"] = old.get("ingested_at", entry["ingested_at"])
        files[name] = entry
        pending.pop(name, None)
        quarantined.pop(name, None)
        self.commit()                                  # the part becomes visible here
        if old and old["part"] != part and old["part"] not in self.store.visible_parts(self.manifest):
            self.store.remove_part(old["part"])
        if facts.get("warnings"):                    # ingested, without what its reader could not trust
            self.report.warnings[label] = "; ".join(facts["warnings"])
            self.progress("warning", dive or "", name, self.report.warnings[label])
        detail = ", ".join(f"{k}={v}" for k, v in facts.items() if k in ("n", "time_source"))
        if recheck:
            self.report.rechecked.append(label)        # same bytes, read again for a changed input (a corrected nav)
            self.progress("rechecked", dive or "", name, detail)
            return
        self.report.ingested.append(label)
        self.progress("ingested", dive or "", name, detail)

    def skip(self, dive: str | None, name: str, why: str) -> None:
        skipped = self.extra_state(dive, "skipped")
        if skipped.get(name) != why:
            skipped[name] = why
            self.commit()
        self.report.skipped[self.label(dive, name)] = why
        self.progress("skipped", dive or "", name, why)

    def _check_overlap(self, dive: str | None, files: dict, name: str, path: Path, kind: str, arrays: dict,
                       facts: dict) -> None:
        """A tile or ping file must not hold items of the time of another ingested file of its dive and kind
        (the same data under a second name, or shifted: counted twice); tiles must also image the same place
        there (tiles cut by area share times, not places). A correction comes under the file's own name, which
        is not compared with itself. Raises :class:`OverlapError` naming both files and both ranges."""
        if kind not in ("pings", "points"):
            return
        times = arrays["time"][0]
        b0, b1 = float(facts["t_min"]), float(facts["t_max"])
        config = self.config
        tolerance = config.touching_pings_intervals / config.ping_rate_hz if kind == "pings" else config.touching_points_s
        for other, entry in sorted(files.items()):
            if other == name or entry["kind"] != kind or "t_min" not in entry or entry["t_min"] > b1 or entry["t_max"] < b0:
                continue
            a0, a1 = float(entry["t_min"]), float(entry["t_max"])
            if not time_ranges_overlap(times, a0, a1, tolerance):
                continue
            s0, s1 = shared_range(a0, a1, b0, b1)
            place = ""
            if kind == "points":
                theirs = self.store.part_window(entry["part"], s0, s1, ("x", "y"))
                lo, hi = np.searchsorted(times, s0, "left"), np.searchsorted(times, s1, "right")
                share = same_place_share(arrays["x"][0][lo:hi], arrays["y"][0][lo:hi], theirs["x"], theirs["y"],
                                         within_m=config.same_place_m)
                if 100 * share < config.same_place_min_pct:
                    continue                    # one time, different places: a tile cut by area
                place = (f"; {share:.0%} of its points of that time lie within {config.same_place_m * 100:g} cm of "
                         f"that tile's (same_place_m)")
            unit = "pings" if kind == "pings" else "points"
            raise OverlapError(path, f"expected no {unit} of the time of another file of this dive (the same data "
                               f"under a second name, counted twice; a correction is sent under the file's own name), "
                               f"got {b0:.3f}-{b1:.3f} s, which overlaps {other}'s {a0:.3f}-{a1:.3f} s "
                               f"({shared_time_s(a0, a1, b0, b1):.3f} s shared{place})", other, entry["sha256"])

    def _overlap_gone(self, files: dict, quarantined: dict) -> bool:
        """Whether the file a quarantined file overlapped (of its dive, or of another) has changed or gone since
        (then it is judged again)."""
        overlap = quarantined.get("overlaps")
        if overlap is None:
            return False
        if "dive" in overlap:
            files = self.manifest["dives"].get(overlap["dive"], {}).get("files", {})
        return files.get(overlap["of"], {}).get("sha256") != overlap["sha256"]

    @staticmethod
    def _duplicate_of(files: dict, name: str, kind: str, sha: str) -> str | None:
        return next((other for other, e in sorted(files.items())
                     if other != name and e["kind"] == kind and e["sha256"] == sha), None)

    def _mark_duplicate(self, dive: str | None, name: str, original: str, sha: str, old: dict | None) -> None:
        """Same bytes as an ingested file of the same dive and kind: listed, not ingested (counted once)."""
        files, pending, quarantined = self.files_state(dive)
        duplicates = self.extra_state(dive, "duplicates")
        record = {"sha256": sha, "of": original}
        changed = duplicates.get(name) != record or old is not None or name in pending or name in quarantined
        duplicates[name] = record
        for holder in (files, pending, quarantined):
            holder.pop(name, None)
        if changed:
            self.commit()
        if old and old["part"] not in self.store.visible_parts(self.manifest):
            self.store.remove_part(old["part"])
        self.report.duplicates[self.label(dive, name)] = original
        self.progress("duplicate", dive or "", name, f"same content as {original}")

    def stale_duplicates(self, dive: str | None) -> list[str]:
        """Files judged duplicates whose original no longer has their content (it was corrected or withdrawn
        later in the same run): read again, so that duplicates converge in one run."""
        files = self.files_state(dive)[0]
        return sorted(name for name, d in self.extra_state(dive, "duplicates").items()
                      if files.get(d["of"], {}).get("sha256") != d["sha256"])

    def stale_overlaps(self, dive: str | None) -> list[str]:
        """Files quarantined as overlapping another whose content has changed or gone since (corrected or
        withdrawn later in the same run): judged again, so that overlaps converge in one run as duplicates do."""
        files, _, quarantined = self.files_state(dive)
        return sorted(name for name, q in quarantined.items() if self._overlap_gone(files, q))

    def _quarantine(self, dive: str | None, name: str, path: Path, sha: str, error: str, kind: str,
                    deps: dict[str, Any], checked: dict[str, Any], overlap: dict[str, str] | None = None) -> None:
        """A copy of the file and its error in the store; the version it replaces, if any, is withdrawn."""
        files, pending, quarantined = self.files_state(dive)
        target = layout.quarantine_copy(self.store.path, dive, name, sha)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        old = files.pop(name, None) or quarantined.get(name, {}).get("withdrawn")
        withdrawn = None if old is None else {**old, "withdrawn_at": old.get("withdrawn_at", now()),
                                              "why": old.get("why", _why_withdrawn(old, sha, checked))}
        if withdrawn is not None:
            error = f"{error}; {_withdrawn_reason(withdrawn)}"
        atomic_write_text(target.with_name(target.name + ".error.txt"), error + "\n")
        quarantined[name] = {"sha256": sha, "error": error, "copy": target.relative_to(self.store.path).as_posix(),
                             "at": now(), "kind": kind, "held": items_held(path, kind),
                             **({"deps": deps} if deps else {}), **({"checked": checked} if checked else {}),
                             **({"withdrawn": withdrawn} if withdrawn else {}),
                             **({"overlaps": overlap} if overlap else {})}
        pending.pop(name, None)
        self.commit()
        label = self.label(dive, name)
        self.report.quarantined[label] = error
        self.progress("quarantined", dive or "", name, error)
        if withdrawn is not None:
            self.report.withdrawn[label] = _withdrawn_reason(withdrawn)
            self.progress("withdrawn", dive or "", name, self.report.withdrawn[label])

    def mark_pending(self, dive: str | None, name: str, reason: str, seen: list[int] | None = None) -> None:
        """A pending entry with its reason; ``seen``, the state of a file with a future modification time, is
        kept with when it was first seen so (the next ingest takes the file if it is unchanged)."""
        pending = self.files_state(dive)[1]
        entry: dict[str, Any] = {"reason": reason}
        if seen is not None:
            old = pending.get(name) or {}
            entry.update(seen=seen, seen_at=old["seen_at"] if old.get("seen") == seen else round(_time.time(), 3))
        if pending.get(name) != entry:
            pending[name] = entry
            self.commit()
        self.report.pending[self.label(dive, name)] = reason
        self.progress("pending", dive or "", name, reason)


def _why_withdrawn(old: dict[str, Any], sha: str, checked: dict[str, Any]) -> str:
    if old["sha256"] != sha:
        return "replaced"
    if not FileIngest._checked_with(old, {k: v for k, v in checked.items() if k != "judged_by"}):
        return "nav"
    return "constants" if old.get("checked", {}).get("judged_by") != checked.get("judged_by") else "settings"


def _withdrawn_reason(old: dict[str, Any]) -> str:
    """Why the version ingested before is no longer used: said with the quarantine, in status and the summary."""
    held = f" and its {old['n']:,} {'fixes' if old['kind'] == 'nav' else old['kind']}" if "n" in old else ""
    cause = {"replaced": "the ship replaced it with this file",
             "nav": "it fails its checks against the dive's corrected nav.csv",
             "constants": "it fails its checks under the cruise's changed constants or crustflow's changed checks "
                          "(its entry's checked.judged_by)"}.get(
        old.get("why"), "it fails with the dive's changed settings (dive.toml, cruise.toml)")
    return (f"the version ingested {old.get('ingested_at', '?')} (sha256 {old['sha256'][:12]}){held} is withdrawn "
            f"from use: {cause}; the dive needs a valid correction")
