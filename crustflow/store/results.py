"""A cruise store's results: the per-section groups of the stages (packed, ``crustflow.store.packed``), an
acoustic frame's intermediate frames, and the dive maps (plain xarray with CF-1.10 attributes, for GIS tools).

``ResultStore`` holds the methods; ``crustflow.store.cruise.CruiseStore`` is one (it gives ``path`` and ``memo``).
Every path comes from ``crustflow.store.layout``.
"""
from __future__ import annotations

import json
import shutil
from typing import Any

import lazy_loader
import numpy as np
import zarr
import zarr.storage

from . import layout, packed
from .atomic import atomic_directory
from .layout import STAGES

xr = lazy_loader.load("xarray")

CF_TIME_UNITS = "seconds since 1970-01-01T00:00:00Z"


def cf_attributes(ds: xr.Dataset) -> xr.Dataset:
    """CF-1.10 attributes on a result: ``Conventions``, CF time units on the ``time`` variables (float
    seconds since the epoch, so xarray decodes them to datetimes), and for a dataset with a ``crs`` attribute
    and x/y coordinates a ``spatial_ref`` grid-mapping variable that every gridded variable points to."""
    ds.attrs["Conventions"] = "CF-1.10"
    for name in ds.variables:
        if name == "time" and ds[name].dtype.kind == "f":
            ds[name].attrs.update({"units": CF_TIME_UNITS, "calendar": "standard", "standard_name": "time",
                                   "long_name": ds[name].attrs.get("long_name", "time (UTC)")})
    crs = ds.attrs.get("crs")
    if crs and {"x", "y"} <= set(ds.dims):
        import pyproj

        wkt = pyproj.CRS.from_user_input(crs).to_wkt()
        ds["spatial_ref"] = xr.DataArray(np.int32(0), attrs={"crs_wkt": wkt, "spatial_ref": wkt})
        for axis in ("x", "y"):
            ds[axis].attrs.update({"standard_name": f"projection_{axis}_coordinate", "units": "m",
                                   "long_name": f"{'easting' if axis == 'x' else 'northing'} of the cell centre"})
        for name, var in ds.data_vars.items():
            if {"x", "y"} <= set(var.dims):
                var.attrs["grid_mapping"] = "spatial_ref"
    return ds


def _as_stored(ds: xr.Dataset) -> xr.Dataset:
    """A copy of a result as it is written: CF attributes (``cf_attributes``), the config values as one JSON
    attribute."""
    ds = cf_attributes(ds.copy())
    if "config" in ds.attrs:
        ds.attrs["config_values"] = json.dumps(ds.attrs.pop("config"))
    return ds


class ResultStore:
    """Reading and writing results; mixed into ``CruiseStore``."""

    def write_result(self, ds: xr.Dataset, group: str) -> str:
        """Write a result Dataset as a zarr group (the config values become one JSON attribute), with CF
        attributes so that plain xarray decodes it (``cf_attributes``)."""
        ds = _as_stored(ds)
        # xarray encodes the group into memory, and its files are written here, in this thread: the same bytes
        # as ``to_zarr`` on the store, without zarr's file IO (a round trip to its IO threads per file) (#18)
        files: dict[str, Any] = {}
        ds.to_zarr(zarr.storage.MemoryStore(store_dict=files), group=group, mode="w", zarr_format=3,
                   consolidated=False)
        shutil.rmtree(self.path / group, ignore_errors=True)            # mode "w": the group replaced whole
        prefix = group.strip("/") + "/"
        for key, buffer in files.items():
            path = self.path / key
            if not key.startswith(prefix) and path.exists():
                continue                         # a parent group (the root's attributes among them) stays as it is
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(buffer.to_bytes())
        return group

    def open_result(self, group: str) -> xr.Dataset:
        """A result as crustflow computes with it: times stay float seconds since the epoch."""
        return xr.open_zarr(str(self.path), group=group, zarr_format=3, consolidated=False, decode_times=False)

    def write_section_result(self, ds: xr.Dataset, dive: str, stage: str, section: int) -> str:
        """Write a section's result of a stage (``layout.result``) in the packed layout (``crustflow.store.packed``:
        a few arrays per group instead of one per variable), replacing the group whole, in one rename."""
        return self._write_packed(ds, layout.result(dive, stage, section))

    def write_section_results(self, dive: str, stage: str, section: int, parts: dict[str, xr.Dataset]) -> str:
        """Write a section's results of a stage that come in parts (the acoustic stage's ``pings``, the fusion
        stage's ``cells`` and ``windows``): the section's group holding a packed group per part
        (``layout.result(dive, stage, section, what)``), replacing the section's group whole in one rename, so a
        reader finds all its parts of one run (#18: one folder to write, not a group each and their parent's
        metadata)."""
        files = {"zarr.json": packed.group_json({}).encode()}
        for what, ds in parts.items():
            files.update({f"{what}/{key}": data for key, data in packed.encode_files(_as_stored(ds)).items()})
        return self._write_files(files, layout.result(dive, stage, section))

    def write_frame(self, ds: xr.Dataset, dive: str, frame: int, key: str) -> str:
        """Write an acoustic frame's intermediate frames (``layout.frame``) under ``key`` (what it was computed
        from), unless the group holds that key already: the sections that share a frame write it once."""
        group = layout.frame(dive, frame)
        if self.group_attrs(group).get("frame_key") != key:
            self._write_packed(ds.assign_attrs(frame_key=key), group)
        return group

    def open_frame(self, dive: str, frame: int) -> xr.Dataset:
        """An acoustic frame's intermediate frames, loaded."""
        return packed.unpack(*packed.read_raw(self.path / layout.frame(dive, frame)))

    def group_attrs(self, group: str) -> dict[str, Any]:
        """The attributes of a group of the store (empty when there is no such group)."""
        try:
            return json.loads((self.path / group / "zarr.json").read_text()).get("attributes", {})
        except FileNotFoundError:
            return {}

    def _write_packed(self, ds: xr.Dataset, group: str) -> str:
        return self._write_files(packed.encode_files(_as_stored(ds)), group)

    def _write_files(self, files: dict[str, bytes], group: str) -> str:
        """A group's files ({path inside it: bytes}) written into the scratch folder, then renamed into place."""
        from .hierarchy import require_group

        require_group(self.path, group.rsplit("/", 1)[0])
        with atomic_directory(self.path / group, scratch=layout.scratch(self.path)) as folder:
            for key, data in files.items():
                path = folder / key
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
        return group

    def _section_group(self, dive: str, stage: str, section: int, what: str | None, names, decode_times: bool,
                       key: str | None = None) -> xr.Dataset:
        """A section's result, loaded: unpacked (``packed``), or read through xarray from a store written before
        the packed layout; read once per process given its record's ``key``."""
        raw = self._raw(dive, stage, section, what, names, key)
        if raw is not None:
            return packed.unpack(*raw, names, decode_times=decode_times)
        group = layout.result(dive, stage, section, what)

        def load() -> xr.Dataset:
            ds = xr.open_zarr(str(self.path), group=group, zarr_format=3, consolidated=False, chunks=None,
                              decode_times=decode_times)
            return (ds if names is None else ds[list(names)]).load()

        if key is None:
            return load()
        return self.memo(("result", group, key, decode_times, None if names is None else tuple(names)),
                         load).copy(deep=False)

    def open_section_result(self, dive: str, stage: str, section: int, what: str | None = None) -> xr.Dataset:
        """A section's result of a stage, loaded; times stay float seconds since the epoch."""
        return self._section_group(dive, stage, section, what, None, decode_times=False)

    def section_result(self, dive: str, stage: str, section: int, names: list[str], key: str | None = None,
                       what: str | None = None, *, decode_times: bool = True) -> xr.Dataset:
        """Variables ``names`` of a section's result of a stage, loaded, with times decoded (unless
        ``decode_times=False``: float seconds since the epoch, as stored). With the ``key`` of the record that
        result was written under, read once per process (a neighbour's result serves every section of its halo)."""
        return self._section_group(dive, stage, section, what, list(names), decode_times=decode_times, key=key)

    def section_results(self, dive: str, stage: str, sections: list[int], dim: str, what: str | None = None,
                        names: list[str] | None = None, *, keys: dict[str, str] | None = None,
                        decode_times: bool = False, combine_attrs: str = "drop_conflicts") -> xr.Dataset:
        """Sections' results of a stage joined along ``dim``, loaded, as ``xarray.concat`` joins them (attributes
        by ``combine_attrs``: "drop_conflicts" or "override"): packed groups of the same variables are joined as
        arrays and unpacked once. With the ``keys`` of their records ({section: key}), each is read once per
        process."""
        keys = keys or {}
        raws = [self._raw(dive, stage, k, what, names, keys.get(str(k))) for k in sections]
        joined = packed.concatenate(raws, dim, combine_attrs) if raws and all(r is not None for r in raws) else None
        if joined is not None:
            return packed.unpack(*joined, names, decode_times=decode_times)
        parts = [self._section_group(dive, stage, k, what, names, decode_times=decode_times) for k in sections]
        return xr.concat(parts, dim=dim, combine_attrs=combine_attrs)

    def _raw(self, dive: str, stage: str, section: int, what: str | None, names, key: str | None):
        """A section's packed result as read (``packed.read_raw``), once per process given its record's key."""
        path = self.path / layout.result(dive, stage, section, what)
        if key is None:
            return packed.read_raw(path, names)
        return self.memo(("raw", str(path), key, None if names is None else tuple(names)),
                         lambda: packed.read_raw(path, names))

    def prepare_results(self, dives: list[str]) -> None:
        """Create the parent groups of every section result before parallel writers add their own, and remove
        what a killed run left in the scratch folder (the caller holds the store's process lock)."""
        shutil.rmtree(layout.scratch(self.path), ignore_errors=True)
        root = zarr.open_group(str(self.path), mode="a", zarr_format=3)
        for dive in dives:
            for stage in STAGES:
                root.require_group(layout.stage_results(dive, stage))
            root.require_group(layout.frames(dive))

    def write_maps(self, maps: xr.Dataset, dive: str) -> str:
        """A dive's maps, stored as GIS tools expect them: dimensions (y, x), north up (y descending)."""
        north_up = maps.transpose("y", "x", ...).isel(y=slice(None, None, -1))
        return self.write_result(north_up, layout.maps(dive))

    def open_maps(self, dive: str) -> xr.Dataset:
        """A dive's maps as crustflow computes with them: dimensions (x, y), both ascending."""
        from ..errors import IncompleteDataError

        if not (self.path / layout.maps(dive) / "zarr.json").exists():    # a run stopped after its last section
            raise IncompleteDataError(f"{self.path}: dive {dive!r} has no maps yet ({layout.maps(dive)}); run "
                                      "`crustflow process`, which writes them")
        maps = self.open_result(layout.maps(dive))
        return maps.isel(y=slice(None, None, -1)).transpose("x", "y", ...)
