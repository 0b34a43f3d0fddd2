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
      _cache/stat.json             size/mtime -> sha256 cache (not content)
      .lock                        ingest write lock

Every part is immutable and written under a name nothing refers to yet
(``<stem>-<key>``, the key a hash of its inputs); the manifest entry that
makes it visible is written last, by an atomic replace.  Readers list only
manifest parts, so a kill at any point leaves a readable store, and parts
that no manifest lists are garbage, removed by the next ingest.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
import zarr
import zarr.codecs

from .. import __version__
from ..config import Config
from ..errors import StoreError, StoreLockedError

LAYOUT = "crustflow-store/1"
POINT_CHUNK = 1 << 20          # ~1M points per chunk
PART_KINDS = ("meta", "nav", "points", "pings", "labels")


def _compressor():
    return zarr.codecs.ZstdCodec(level=3)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old or the new file, never a mix."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def empty_manifest() -> dict[str, Any]:
    return {"layout": LAYOUT, "cruise": None, "cruise_files": {}, "dives": {}}


class CruiseStore:
    """A cruise store on the local filesystem.

    Parameters
    ----------
    path : folder of the store (created by :meth:`create`)
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not (self.path / "zarr.json").exists():
            raise StoreError(f"{self.path}: not a crustflow store (no zarr.json); ingest into it first")
        root = zarr.open_group(str(self.path), mode="r", zarr_format=3)
        layout = root.attrs.get("layout")
        if layout != LAYOUT:
            raise StoreError(f"{self.path}: expected store layout {LAYOUT!r}, got {layout!r}")

    @classmethod
    def create(cls, path: str | Path) -> "CruiseStore":
        path = Path(path)
        if not (path / "zarr.json").exists():
            path.mkdir(parents=True, exist_ok=True)
            root = zarr.open_group(str(path), mode="a", zarr_format=3)
            root.attrs.update({"layout": LAYOUT, "crustflow_version": __version__})
        return cls(path)

    # --- manifest -----------------------------------------------------------
    @property
    def manifest_path(self) -> Path:
        return self.path / "manifest.json"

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
            st = self.manifest_path.stat()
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

    def write_result(self, ds: xr.Dataset, group: str) -> str:
        """Write a result Dataset as a zarr group (the config values become one JSON attribute)."""
        ds = ds.copy()
        if "config" in ds.attrs:
            ds.attrs["config_values"] = json.dumps(ds.attrs.pop("config"))
        ds.to_zarr(str(self.path), group=group, mode="w", zarr_format=3, consolidated=False)
        return group

    def open_result(self, group: str) -> xr.Dataset:
        return xr.open_zarr(str(self.path), group=group, zarr_format=3, consolidated=False)

    def remove_part(self, part: str) -> None:
        shutil.rmtree(self.path / part, ignore_errors=True)

    def parts_on_disk(self) -> set[str]:
        found = set()
        for kind in PART_KINDS:
            for group in self.path.glob(f"dives/*/{kind}/*"):
                found.add(group.relative_to(self.path).as_posix())
        for group in self.path.glob("cruise/samples/*"):
            found.add(group.relative_to(self.path).as_posix())
        return found

    def visible_parts(self, manifest: dict[str, Any] | None = None) -> set[str]:
        manifest = manifest or self._view()
        parts = {e["part"] for e in manifest["cruise_files"].values() if e.get("part")}
        for dive in manifest["dives"].values():
            parts |= {e["part"] for e in dive["files"].values() if e.get("part")}
        return parts

    def collect_garbage(self) -> list[str]:
        """Remove parts that no manifest entry lists (left by a crash or a replaced file)."""
        orphans = sorted(self.parts_on_disk() - self.visible_parts())
        for part in orphans:
            self.remove_part(part)
        return orphans

    # --- reading ----------------------------------------------------------
    def config(self) -> Config:
        cruise = self._view().get("cruise") or {}
        return Config.from_mapping(cruise.get("config") or {}, source=f"{self.manifest_path} cruise.config")

    def dives(self) -> list[str]:
        return sorted(self._view()["dives"])

    def _dive(self, dive: str) -> dict[str, Any]:
        try:
            return self._view()["dives"][dive]
        except KeyError:
            raise StoreError(f"{self.path}: no dive {dive!r}; dives are {self.dives()}") from None

    def dive_meta(self, dive: str) -> dict[str, Any]:
        return self._dive(dive)["meta"]

    def dive_crs(self, dive: str) -> str | None:
        """The dive's CRS (dive.toml), else the cruise's (cruise.toml)."""
        return self.dive_meta(dive).get("crs") or (self._view().get("cruise") or {}).get("crs")

    def _entries(self, dive: str, kind: str) -> list[dict[str, Any]]:
        entries = [e for e in self._dive(dive)["files"].values() if e["kind"] == kind]
        return sorted(entries, key=lambda e: (e.get("t_min", 0.0), e["part"]))

    def _open(self, part: str) -> xr.Dataset:
        return xr.open_zarr(str(self.path), group=part, zarr_format=3, consolidated=False)

    def nav(self, dive: str) -> xr.Dataset:
        entries = self._entries(dive, "nav")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no navigation yet")
        return self._open(entries[0]["part"])[["time", "x", "y", "depth", "altitude", "roll", "pitch", "heading"]]

    def nav_track(self, dive: str) -> xr.Dataset:
        """The logged track (time, x, y, along_track_m), loaded."""
        entries = self._entries(dive, "nav")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no navigation yet")
        return self._open(entries[0]["part"])[["time", "x", "y", "along_track_m"]].load()

    def sections(self, dive: str) -> xr.Dataset:
        entries = self._entries(dive, "nav")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no navigation yet, so no sections")
        ds = self._open(entries[0]["part"])
        table = ds[["section_index", "t_start", "t_end", "s_start_m", "s_end_m"]]
        return table.assign_coords(section_id=("section", ds.attrs["section_ids"]))

    def _concat(self, dive: str, kind: str, dim: str, t0: float | None, t1: float | None) -> xr.Dataset | None:
        pieces = []
        for entry in self._entries(dive, kind):
            if t0 is not None and entry["t_max"] < t0:
                continue
            if t1 is not None and entry["t_min"] >= t1:
                continue
            ds = self._open(entry["part"])
            if t0 is not None or t1 is not None:
                time = ds["time"].values
                if len(time) < 2 or bool(np.all(time[1:] >= time[:-1])):
                    # parts are sorted by time (points at ingest): a slice, which a lazy read takes chunk by
                    # chunk, where an index list would make dask shuffle the whole part
                    lo = 0 if t0 is None else int(np.searchsorted(time, t0, side="left"))
                    hi = len(time) if t1 is None else int(np.searchsorted(time, t1, side="left"))
                    ds = ds.isel({dim: slice(lo, hi)})
                else:
                    keep = np.ones(len(time), bool)
                    if t0 is not None:
                        keep &= time >= t0
                    if t1 is not None:
                        keep &= time < t1
                    ds = ds.isel({dim: np.flatnonzero(keep)})
            pieces.append(ds)
        if not pieces:
            return None
        return xr.concat(pieces, dim=dim, data_vars="minimal", coords="minimal", compat="override",
                         combine_attrs="drop") if len(pieces) > 1 else pieces[0]

    def points(self, dive: str, t0: float | None = None, t1: float | None = None) -> xr.Dataset | None:
        """Points of a dive (optionally with ``t0 <= time < t1``), lazily, in time order per tile."""
        return self._concat(dive, "points", "point", t0, t1)

    def pings(self, dive: str, t0: float | None = None, t1: float | None = None) -> xr.Dataset | None:
        """Pings of a dive (optionally with ``t0 <= time < t1``), lazily."""
        ds = self._concat(dive, "pings", "ping", t0, t1)
        return None if ds is None else ds.drop_vars("pulse", errors="ignore")

    def ping_part(self, dive: str, t: float | None = None) -> xr.Dataset:
        """The ping file's part holding time ``t`` (the first file when None), with its attributes and pulse."""
        entries = self._entries(dive, "pings")
        if not entries:
            raise StoreError(f"{self.path}: dive {dive!r} has no ping files")
        chosen = next((e for e in entries if t is not None and e["t_min"] <= t <= e["t_max"]), entries[0])
        return self._open(chosen["part"])

    def labels_geojson(self, dive: str) -> dict | None:
        entries = self._entries(dive, "labels")
        return None if not entries else self._open(entries[0]["part"]).attrs["geojson"]

    def samples(self) -> xr.Dataset | None:
        entry = self._view()["cruise_files"].get("samples.csv")
        if not entry or not entry.get("part"):
            return None
        ds = self._open(entry["part"])
        return ds.assign_coords(sample_id=("sample", ds.attrs["sample_id"]))


class StoreLock:
    """Exclusive lock of a store; a second holder waits ``wait_s`` then gets :class:`StoreLockedError`.

    ``what`` names the lock: ``"ingest"`` (``.lock``, the writers of parts and the manifest) or
    ``"process"`` (``.process.lock``, one ``crustflow process`` at a time). The operating system
    releases a lock whose holder dies, so a killed run never blocks the next.
    """

    def __init__(self, path: Path, wait_s: float = 0.0, what: str = "ingest"):
        from filelock import FileLock

        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.wait_s = wait_s
        self.what = what
        name = ".lock" if what == "ingest" else f".{what}.lock"
        self._lock = FileLock(str(self.path / name))
        self._info = self.path / f"{name}.info"

    def __enter__(self) -> "StoreLock":
        from filelock import Timeout

        try:
            self._lock.acquire(timeout=self.wait_s)
        except Timeout:
            holder = self._info.read_text().strip() if self._info.exists() else "unknown process"
            raise StoreLockedError(
                f"{self.path}: another {self.what} is using this store ({holder}); "
                f"waited {self.wait_s:g} s. Wait for it to finish or pass a longer --wait.") from None
        import datetime
        import socket

        self._info.write_text(f"pid {os.getpid()} on {socket.gethostname()} since "
                              f"{datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')}")
        return self

    def __exit__(self, *exc) -> None:
        self._info.unlink(missing_ok=True)
        self._lock.release()
