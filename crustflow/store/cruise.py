"""The cruise store: one zarr v3 hierarchy per cruise plus the manifest that makes parts visible.

Layout (documented for users in ``stores/README.md``)::

    <store>/
      zarr.json                    root group, attrs: layout, crustflow version
      manifest.json                what is visible: dives, files, parts, pending, quarantined
      cruise/samples/<part>/       samples.csv
      dives/<dive>/meta/<part>/    dive.toml (as attrs)
      dives/<dive>/nav/<part>/     nav.csv (fix) + section table (section)
      dives/<dive>/points/<part>/  one point tile (point), sorted by time
      dives/<dive>/pings/<part>/   one ping file (ping x sample)
      dives/<dive>/labels/<part>/  labels.geojson (as attrs)
      quarantine/<dive>/<file>.<sha>  copies of rejected files
      _cache/stat.json             size/mtime/ctime/inode -> sha256 cache (not content)
      .lock                        ingest write lock

Every part is immutable and written under a name nothing refers to yet
(``<stem>-<key>``, the key a hash of its inputs); the manifest entry that
makes it visible is written last, by an atomic replace.  Readers list only
manifest parts, so a kill at any point leaves a readable store, and parts
that no manifest lists are garbage, removed by the next ingest.

Results (``results/``: the stages' section groups, the acoustic frames, the dive maps) are read and
written by the methods of ``crustflow.store.results.ResultStore``, which ``CruiseStore`` inherits.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable

import lazy_loader
import numpy as np
import zarr
import zarr.codecs
import zarr.storage

from .. import __version__
from ..config import Config
from ..errors import IncompleteDataError, StoreError
from ..sections import SectionTable
from . import kept, layout, packed
from .atomic import atomic_write_text
from .layout import LAYOUT
from .results import ResultStore

# xarray (and the dask and scipy it brings) is imported when a dataset is first opened or written: deciding
# from the manifest and the records what a run has to do reads the small arrays it needs with zarr alone (#18)
xr = lazy_loader.load("xarray")

POINT_CHUNK = 1 << 20          # ~1M points per chunk

# what xarray decodes an array by: an array with any of these is read through xarray
DECODED = {"_FillValue", "missing_value", "scale_factor", "add_offset", "units", "calendar"}


def _part_array(store: "CruiseStore", part: str, variable: xr.DataArray, *, direct: bool) -> np.ndarray:
    """An input part's array as xarray reads it. With ``direct``, an array of one chunk of zarr's "bytes" +
    "zstd" (how ingest writes a ping file's) is decoded by ``packed.read_array``, without zarr's machinery per
    array and call (~7 ms of a ping file's ~30 ms, and ~2 ms per small array; #18), when it has no attributes
    for xarray to decode (neither in its attributes nor, decoded already, in its encoding) and comes out the same
    dtype and shape; else by xarray. The arrays are writable (numba kernels take them as they are) and are kept
    by ``crustflow.store.kept`` for the next sections: nobody may change them in place."""
    if direct and not variable.attrs and not (variable.encoding.keys() & DECODED):
        values, _ = packed.read_array(store.path / part / str(variable.name), writable=True)
        if values.dtype == variable.dtype and values.shape == variable.shape:
            return values
    return variable.values


def _compressor():
    return zarr.codecs.ZstdCodec(level=3)


def empty_manifest() -> dict[str, Any]:
    return {"layout": LAYOUT, "cruise": None, "cruise_files": {}, "dives": {}}


class CruiseStore(ResultStore):
    """A cruise store on the local filesystem.

    Parameters
    ----------
    path : folder of the store (created by :meth:`create`)
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._manifest_file = str(self.path / layout.MANIFEST)
        try:
            root = self.path / "zarr.json"
            found = json.loads(root.read_text()).get("attributes", {}).get("layout")
            self._identity = (str(self.path.resolve()), root.stat().st_ino)    # a store made again anew is another
        except (FileNotFoundError, NotADirectoryError):
            raise StoreError(f"{self.path}: not a crustflow store (no zarr.json); ingest into it first") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise StoreError(f"{self.path}: unreadable zarr.json ({exc})") from None
        if found != LAYOUT:
            raise StoreError(f"{self.path}: expected store layout {LAYOUT!r}, got {found!r}")

    @classmethod
    def create(cls, path: str | Path) -> "CruiseStore":
        path = Path(path)
        if not (path / "zarr.json").exists():
            path.mkdir(parents=True, exist_ok=True)
            root = zarr.open_group(str(path), mode="a", zarr_format=3)
            root.attrs.update({"layout": LAYOUT, "crustflow_version": __version__})
        return cls(path)

    def memo(self, key: tuple, compute: Callable[[], Any]) -> Any:
        """``compute()``, once per process for this store and ``key``; ``key`` must name immutable content
        (a part name, a record key). Bounded (``crustflow.store.kept``)."""
        return kept.memo((self._identity, *key), compute)

    # --- manifest -----------------------------------------------------------
    @property
    def manifest_path(self) -> Path:
        return self.path / layout.MANIFEST

    def manifest(self) -> dict[str, Any]:
        try:
            return json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            return empty_manifest()
        except json.JSONDecodeError as exc:  # cannot happen with atomic writes; say so if it does
            raise StoreError(f"{self.manifest_path}: unreadable manifest ({exc})") from None

    def _view(self) -> dict[str, Any]:
        """The manifest for reading inside this class, parsed again only when the file was replaced."""
        try:
            st = os.stat(self._manifest_file)     # a string, not a Path made again each call (~30 µs, #18)
            key = (st.st_ino, st.st_mtime_ns, st.st_size)
        except FileNotFoundError:
            key = None
        if getattr(self, "_view_key", object()) != key:
            self._view_cache, self._view_key = self.manifest(), key
        return self._view_cache

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        manifest = dict(manifest, crustflow_version=__version__)
        atomic_write_text(self.manifest_path, json.dumps(manifest, indent=1, sort_keys=True))

    # --- parts ------------------------------------------------------------
    def write_part(self, part: str, arrays: dict[str, tuple[np.ndarray, tuple[str, ...], tuple[int, ...] | None]],
                   attrs: dict[str, Any] | None = None) -> None:
        """Write one immutable group; ``arrays`` maps name -> (values, dimension names, chunks)."""
        from .hierarchy import require_group

        require_group(self.path, part.rsplit("/", 1)[0])          # dives/<dive>/<kind> are groups too
        group = zarr.open_group(str(self.path / part), mode="w", zarr_format=3)
        for name, (values, dims, chunks) in arrays.items():
            values = np.ascontiguousarray(values)
            shape = values.shape
            chunks = chunks or tuple(max(1, s) for s in shape)
            chunks = tuple(max(1, min(c, s)) if s else 1 for c, s in zip(chunks, shape))
            array = group.create_array(name, shape=shape, dtype=values.dtype, chunks=chunks,
                                       compressors=_compressor(), dimension_names=list(dims), fill_value=0)
            if values.size:
                array[...] = values
        group.attrs.update(attrs or {})

    def consolidate(self, *, only_if_changed: bool = False) -> list[str]:
        """Group metadata on every group and consolidated metadata under each top-level group, so other zarr
        and xarray readers see the whole hierarchy (``crustflow.store.hierarchy``); with ``only_if_changed``,
        only when a record, the manifest or a model changed since the last time."""
        from .hierarchy import consolidate, consolidate_if_changed

        return (consolidate_if_changed if only_if_changed else consolidate)(self.path, self.visible_parts())

    # --- files beside the groups -----------------------------------------
    @property
    def summary_path(self) -> Path:
        return layout.summary(self.path)

    @property
    def models_path(self) -> Path:
        return layout.models(self.path)

    def model_path(self, name: str) -> Path:
        return layout.model(self.path, name)

    def model_card(self, model_id: str) -> dict[str, Any] | None:
        """The attributes (kernel, features, ``metadata`` with the scores) of the model ``model_id`` as processing
        kept them (:meth:`keep_model_card`; None when it kept none: results processed before session 10)."""
        path = layout.model_card(self.path, model_id)
        return json.loads(path.read_text()) if path.exists() else None

    def keep_model_card(self, model_id: str, attrs: dict[str, Any]) -> None:
        """Keep a copy of the attributes of a model the dives are classified with, so that the summary and the
        report can say how it was validated also when it was given by path from elsewhere, and never mistake a
        model of the same name for it."""
        path = layout.model_card(self.path, model_id)
        if not path.exists():
            atomic_write_text(path, json.dumps({"id": model_id, **attrs}, sort_keys=True))

    def write_text(self, path: Path, text: str) -> None:
        """Write a file of the store atomically."""
        atomic_write_text(path, text)

    def remove_part(self, part: str) -> None:
        shutil.rmtree(self.path / part, ignore_errors=True)

    def parts_on_disk(self) -> set[str]:
        found = set()
        for pattern in layout.part_globs():
            # parts are folders; the zarr.json beside them is the group metadata of their kind
            found |= {group.relative_to(self.path).as_posix() for group in self.path.glob(pattern) if group.is_dir()}
        return found

    def visible_parts(self, manifest: dict[str, Any] | None = None) -> set[str]:
        """Parts a manifest entry names: those in use, and those of versions withdrawn by a quarantined
        correction (kept until a valid correction arrives, so nothing is lost; never read)."""
        manifest = manifest or self._view()
        states = [manifest.get("cruise_state", {}), *manifest["dives"].values()]
        parts = {e["part"] for e in manifest["cruise_files"].values() if e.get("part")}
        for dive in manifest["dives"].values():
            parts |= {e["part"] for e in dive["files"].values() if e.get("part")}
        for state in states:
            parts |= {q["withdrawn"]["part"] for q in state.get("quarantined", {}).values() if q.get("withdrawn")}
        return parts

    def drop_lost_parts(self) -> list[str]:
        """Manifest entries whose part is gone from disk are dropped (their files become pending, so this
        ingest reads them again from the ship folder); returns the files so repaired."""
        manifest = self.manifest()
        lost = []
        holders = [(None, manifest["cruise_files"], manifest.setdefault("cruise_state", {"pending": {}, "quarantined": {}}))]
        holders += [(dive, info["files"], info) for dive, info in sorted(manifest["dives"].items())]
        for dive, files, state in holders:
            for name, entry in sorted(files.items()):
                if entry.get("part") and not (self.path / entry["part"] / "zarr.json").exists():
                    del files[name]
                    state["pending"][name] = {"reason": "its store part was missing; read again from the ship file"}
                    lost.append(f"{dive}/{name}" if dive else name)
        if lost:
            self.write_manifest(manifest)
        return lost

    def collect_garbage(self) -> list[str]:
        """Remove parts that no manifest entry lists (left by a crash or a replaced file)."""
        orphans = sorted(self.parts_on_disk() - self.visible_parts())
        for part in orphans:
            self.remove_part(part)
        return orphans

    # --- reading ----------------------------------------------------------
    def config(self) -> Config:
        """The cruise's constants, validated again only when the manifest was replaced."""
        view = self._view()
        of, config = getattr(self, "_config_cache", (None, None))
        if of is not view:          # one tuple: a thread never takes another view's config
            cruise = view.get("cruise") or {}
            config = Config.from_mapping(cruise.get("config") or {}, source=f"{self.manifest_path} cruise.config")
            self._config_cache = (view, config)
        return config

    def dives(self) -> list[str]:
        return sorted(self._view()["dives"])

    def _dive(self, dive: str) -> dict[str, Any]:
        try:
            return self._view()["dives"][dive]
        except KeyError:
            raise StoreError(f"{self.path}: no dive {dive!r}; dives are {self.dives()}") from None

    def check_dive(self, dive: str) -> None:
        """Raise :class:`StoreError` (naming the dives there are) unless the store has ``dive``."""
        self._dive(dive)

    def usable(self, dive: str) -> bool:
        """Whether the dive can be processed: its dive.toml and nav.csv are ingested and in use (not still
        awaited, nor withdrawn by a correction that failed)."""
        files = self._dive(dive)["files"]
        return "dive.toml" in files and "nav.csv" in files

    def usable_dives(self) -> list[str]:
        return [d for d in self.dives() if self.usable(d)]

    def dive_meta(self, dive: str) -> dict[str, Any]:
        return self._dive(dive)["meta"]

    def dive_crs(self, dive: str) -> str | None:
        """The dive's CRS (dive.toml), else the cruise's (cruise.toml)."""
        return self.dive_meta(dive).get("crs") or (self._view().get("cruise") or {}).get("crs")

    def entries(self, dive: str, kind: str) -> list[dict[str, Any]]:
        """Manifest entries of a dive's files of one kind, in time order (sorted once per manifest: asked for a
        few times per section stage, #18)."""
        view = self._view()
        of, cache = getattr(self, "_entries_cache", (None, None))
        if of is not view:          # one tuple: a thread never takes another view's entries
            cache = {}
            self._entries_cache = (view, cache)
        try:
            return list(cache[(dive, kind)])
        except KeyError:
            pass
        entries = [e for e in self._dive(dive)["files"].values() if e["kind"] == kind]
        cache[(dive, kind)] = found = sorted(entries, key=lambda e: (e.get("t_min", 0.0), e["part"]))
        return list(found)

    def parts(self, dive: str, kind: str, t0: float | None = None, t1: float | None = None) -> list[str]:
        """Names of a dive's parts of one kind (overlapping [t0, t1] in time when given)."""
        return sorted(e["part"] for e in self.entries(dive, kind)
                      if t0 is None or (e.get("t_max", np.inf) >= t0 and e.get("t_min", -np.inf) <= t1))

    def has_nav(self, dive: str) -> bool:
        return bool(self.entries(dive, "nav"))

    def track_length_m(self, dive: str) -> float:
        """Length of the dive's logged track (from its navigation's manifest entry)."""
        entries = self.entries(dive, "nav")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no navigation yet")
        return float(entries[0]["track_length_m"])

    def n_sections(self, dive: str) -> int:
        return len(self.section_bounds(dive))

    def check_section(self, dive: str, section: int) -> None:
        """Raise :class:`StoreError` unless the store has ``dive`` and the dive has section ``section``."""
        n = self.n_sections(dive)
        if not 0 <= section < n:
            has = f"its sections are 0-{n - 1}" if n else "it has no sections"
            raise StoreError(f"{self.path}: dive {dive!r} has no section {section}; {has}")

    def _open(self, part: str) -> xr.Dataset:
        """An input part, lazily (opened once per process: parts are immutable). A shallow copy, so that a
        caller's ``load()`` does not pin the arrays in the memo."""
        ds = self.memo(("part", part), lambda: xr.open_zarr(str(self.path), group=part, zarr_format=3,
                                                            consolidated=False))
        return ds.copy(deep=False)

    def _open_plain(self, part: str) -> xr.Dataset:
        """An input part with lazily indexed arrays, not dask's (for the small reads of one process: no task
        graph to build, and dask's scheduler machinery is not even imported)."""
        ds = self.memo(("plain", part), lambda: xr.open_zarr(str(self.path), group=part, zarr_format=3,
                                                             consolidated=False, chunks=None))
        return ds.copy(deep=False)

    def _times(self, part: str) -> np.ndarray:
        """The time axis of an input part (read once per process)."""
        return self.memo(("time", part), lambda: self._open_plain(part)["time"].values)

    def nav_part(self, dive: str) -> str:
        """Name of the dive's navigation part (it also holds the section table)."""
        entries = self.entries(dive, "nav")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no navigation yet")
        return entries[0]["part"]

    def nav_held(self, dive: str) -> tuple[tuple[float, float], ...]:
        """(t_min, t_max) of each stretch of the dive's navigation that ingest found frozen at one position
        (``crustflow.io.nav.frozen_stretches``): its pings have no position of their own."""
        return tuple((float(s["t_min"]), float(s["t_max"])) for s in self.entries(dive, "nav")[0].get("frozen", []))

    def nav(self, dive: str) -> xr.Dataset:
        return self._open_plain(self.nav_part(dive))[["time", "x", "y", "depth", "altitude", "roll", "pitch",
                                                       "heading"]]

    def nav_track(self, dive: str) -> xr.Dataset:
        """The logged track (time, x, y, along_track_m), loaded (once per process)."""
        part = self.nav_part(dive)
        track = self.memo(("track", part), lambda: self._open_plain(part)[["time", "x", "y", "along_track_m"]].load())
        return track.copy(deep=False)

    def nav_arrays(self, dive: str, names: tuple[str, ...] = ("time", "x", "y")) -> dict[str, np.ndarray]:
        """Arrays of the dive's navigation part read with zarr alone (ingest's checks: no xarray or dask)."""
        entries = self.entries(dive, "nav")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no navigation yet")
        group = zarr.open_group(str(self.path / entries[0]["part"]), mode="r", zarr_format=3)
        return {name: np.asarray(group[name][...]) for name in names}

    def part_window(self, part: str, t0: float, t1: float, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Arrays of a time-sorted input part (a tile's, a ping file's) at ``t0 <= time <= t1``, read with zarr
        alone (ingest's overlap check)."""
        group = zarr.open_group(str(self.path / part), mode="r", zarr_format=3)
        time = np.asarray(group["time"][...])
        lo, hi = np.searchsorted(time, t0, "left"), np.searchsorted(time, t1, "right")
        return {name: time[lo:hi] if name == "time" else np.asarray(group[name][lo:hi]) for name in names}

    def _section_part(self, dive: str) -> str:
        self.check_dive(dive)       # a dive the store has not is said as such, not as one without navigation
        try:
            return self.nav_part(dive)
        except StoreError:          # data not there yet (exit 3), not a store that cannot be used
            raise IncompleteDataError(f"{self.path}: dive {dive!r} has no navigation yet, so no sections") from None

    def section_bounds(self, dive: str) -> SectionTable:
        """The dive's section table as plain arrays, read with zarr alone (once per process): what planning a run
        and checking its records need, without xarray."""
        part = self._section_part(dive)

        def table() -> SectionTable:
            group = zarr.open_group(str(self.path / part), mode="r", zarr_format=3)
            read = {name: np.asarray(group[name][...]) for name in ("section_index", "t_start", "t_end", "s_start_m",
                                                                   "s_end_m")}
            return SectionTable(dive, read["section_index"], read["t_start"], read["t_end"], read["s_start_m"],
                                read["s_end_m"])

        return self.memo(("bounds", part), table)

    def sections(self, dive: str) -> xr.Dataset:
        """The dive's section table, loaded (once per process)."""
        part = self._section_part(dive)

        def table() -> xr.Dataset:
            ds = self._open_plain(part)
            out = ds[["section_index", "t_start", "t_end", "s_start_m", "s_end_m"]].load()
            return out.assign_coords(section_id=("section", ds.attrs["section_ids"]))

        return self.memo(("sections", part), table).copy(deep=False)

    def _concat(self, dive: str, kind: str, dim: str, t0: float | None, t1: float | None,
                variables: list[str] | None = None) -> xr.Dataset | None:
        pieces = []
        for entry in self.entries(dive, kind):
            if t0 is not None and entry["t_max"] < t0:
                continue
            if t1 is not None and entry["t_min"] >= t1:
                continue
            bounded = t0 is not None or t1 is not None
            # a time range (a section's read) is read by this process straight from zarr, without a dask graph
            # per array; a whole dive stays lazy on dask
            ds = self._open_plain(entry["part"]) if bounded else self._open(entry["part"])
            if variables is not None:                # only these are read (concatenating parts reads them all)
                ds = ds[list(variables)]
            if bounded:
                ds = self._in_range(entry["part"], ds, kind, dim, t0, t1)
            pieces.append(ds)
        if not pieces:
            return None
        return xr.concat(pieces, dim=dim, data_vars="minimal", coords="minimal", compat="override",
                         combine_attrs="drop") if len(pieces) > 1 else pieces[0]

    def _in_range(self, part: str, ds: xr.Dataset, kind: str, dim: str, t0: float | None,
                  t1: float | None) -> xr.Dataset:
        """The items of an input part with ``t0 <= time < t1``. A point tile's or ping file's arrays come from the
        parts this process decoded last (``crustflow.store.kept``: the next sections read the same part, #18); a point
        tile's time axis with them: a dive-hour's point times are ~440 MB, too many to keep for the whole run as the
        pings' small time axes are."""
        names = list(ds.data_vars)
        along = [n for n in names if ds[n].dims[:1] == (dim,)]
        if kind in ("points", "pings"):       # the next sections read the same part: decoded once (#18)
            wanted = list(dict.fromkeys([*along, "time"])) if kind == "points" else along
            arrays = kept.decoded(kind, (self._identity, part), wanted, lambda missing: {
                n: _part_array(self, part, self._open_plain(part)[n], direct=kind == "pings") for n in missing})
            time = arrays["time"] if kind == "points" else self._times(part)
        else:
            arrays, time = None, self._times(part)
        chosen = self._time_range(part, time, t0, t1)
        ds = ds.isel({dim: chosen})
        if arrays is None or not isinstance(chosen, slice):
            return ds
        return ds.copy(data={name: arrays[name][chosen] if name in arrays else ds[name].data for name in names})

    def _time_range(self, part: str, time: np.ndarray, t0: float | None, t1: float | None) -> slice | np.ndarray:
        """The items of a part with ``t0 <= time < t1``: a slice of a part sorted by time (points are, from ingest),
        which a lazy read takes chunk by chunk where an index list would make dask shuffle the whole part; else
        their indices."""
        if not self.memo(("sorted", part), lambda: len(time) < 2 or bool(np.all(time[1:] >= time[:-1]))):
            keep = np.ones(len(time), bool)
            if t0 is not None:
                keep &= time >= t0
            if t1 is not None:
                keep &= time < t1
            return np.flatnonzero(keep)
        lo = 0 if t0 is None else int(np.searchsorted(time, t0, side="left"))
        hi = len(time) if t1 is None else int(np.searchsorted(time, t1, side="left"))
        return slice(lo, hi)

    def point_arrays(self, dive: str, t0: float, t1: float, names: list[str]) -> dict[str, np.ndarray] | None:
        """The arrays ``names`` of the dive's points with ``t0 <= time < t1``, joined over its tiles in time order:
        what :meth:`points` holds for a time range, as numpy arrays, without a Dataset per tile and section (a
        section's visual stage: ~1.5 ms of a 1 m section's ~7, #18). From the tiles this process decoded last, as
        :meth:`points` reads them. None without a tile in the range."""
        wanted = list(dict.fromkeys([*names, "time"]))
        pieces = []
        for entry in self.entries(dive, "points"):
            if entry["t_max"] < t0 or entry["t_min"] >= t1:
                continue
            part = entry["part"]
            arrays = kept.decoded("points", (self._identity, part), wanted, lambda missing: {
                n: _part_array(self, part, self._open_plain(part)[n], direct=False) for n in missing})
            chosen = self._time_range(part, arrays["time"], t0, t1)
            pieces.append({n: arrays[n][chosen] for n in names})
        if not pieces:
            return None
        return {n: np.concatenate([piece[n] for piece in pieces]) if len(pieces) > 1 else pieces[0][n] for n in names}

    def points(self, dive: str, t0: float | None = None, t1: float | None = None,
               variables: list[str] | None = None) -> xr.Dataset | None:
        """Points of a dive (optionally with ``t0 <= time < t1``, and only ``variables``), lazily, in time order
        per tile (a time range spread over several parts is read when they are concatenated; a whole dive stays
        lazy, on dask)."""
        return self._concat(dive, "points", "point", t0, t1, variables)

    def colourless_spans(self, dive: str) -> list[tuple[float, float]]:
        """(t_min, t_max) of the dive's point tiles that have no colour (LAS point formats 0, 1, 4, 6, 9)."""
        return [(e["t_min"], e["t_max"]) for e in self.entries(dive, "points") if e.get("colour") is False]

    def pings(self, dive: str, t0: float | None = None, t1: float | None = None) -> xr.Dataset | None:
        """Pings of a dive (optionally with ``t0 <= time < t1``), lazily."""
        ds = self._concat(dive, "pings", "ping", t0, t1)
        return None if ds is None else ds.drop_vars("pulse", errors="ignore")

    def ping_part(self, dive: str, t: float | None = None) -> xr.Dataset:
        """The ping file's part holding time ``t`` (the first file when None), with its attributes and pulse."""
        entries = self.entries(dive, "pings")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no ping files")
        chosen = next((e for e in entries if t is not None and e["t_min"] <= t <= e["t_max"]), entries[0])
        return self._open_plain(chosen["part"])

    def labels_geojson(self, dive: str) -> dict | None:
        entries = self.entries(dive, "labels")
        return None if not entries else self._open(entries[0]["part"]).attrs["geojson"]

    def samples_part(self) -> str | None:
        """Name of the cruise's samples part (None without samples.csv)."""
        entry = self._view()["cruise_files"].get("samples.csv")
        return entry.get("part") if entry else None

    def samples(self) -> xr.Dataset | None:
        entry = self._view()["cruise_files"].get("samples.csv")
        if not entry or not entry.get("part"):
            return None
        ds = self._open(entry["part"])
        return ds.assign_coords(sample_id=("sample", ds.attrs["sample_id"]))
