"""The fusion stage over the store: the classified cells and ping thicknesses of a section and its
neighbours in, fused cells and the moving window at each ping out (thesis 3.4); and the dive's results."""
from __future__ import annotations

import json
from typing import Any

import numpy as np
import xarray as xr

from ..config import Config
from ..errors import IncompleteDataError
from ..fusion.estimates import dive_maps
from ..fusion.maps import CELL_VARS, PING_VARS, fuse_section
from ..store import CruiseStore, has_pings, is_done, read_record
from .inputs import section_neighbours


def section_fusion(store: CruiseStore, dive: str, section: int, config: Config,
                   keys: dict[str, dict[str, str]] | None = None) -> tuple[xr.Dataset, xr.Dataset]:
    """Fused cells of one section and the moving window at each of its pings, from the visual and
    acoustic results of every section within the halo (given their records' ``keys`` per stage and
    section, each neighbour's results are read once per process)."""
    near = section_neighbours(store, dive, section, config)
    keys = keys or {}
    visual_keys, acoustic_keys = keys.get("visual", {}), keys.get("acoustic", {})
    with_pings = [j for j in near if has_pings(store, dive, j)]
    # the halo's arrays joined once by the store (as xarray.concat would join them), each neighbour read once
    cells = store.section_results(dive, "visual", near, "cell", names=list(CELL_VARS), keys=visual_keys,
                                  decode_times=True, combine_attrs="override")
    pings = store.section_results(dive, "acoustic", with_pings, "ping", "pings", list(PING_VARS), keys=acoustic_keys,
                                  decode_times=True, combine_attrs="override") if with_pings else None
    own_cells = store.section_result(dive, "visual", section, list(CELL_VARS), visual_keys.get(str(section)))
    own_pings = store.section_result(dive, "acoustic", section, list(PING_VARS), acoustic_keys.get(str(section)),
                                     "pings") if section in with_pings else None
    fused_cells, windows = fuse_section(cells, pings, own_cells, own_pings, config)
    record = {"dive": dive, "section": section, **config.as_record()}
    record["config"] = json.dumps(record["config"])
    fused_cells.attrs = dict(record)
    windows.attrs = dict(record)
    return fused_cells, windows


def run(store: CruiseStore, dive: str, section: int, config: Config, model, inputs: dict) -> dict[str, Any]:
    """The fusion stage of one section, written."""
    cells, windows = section_fusion(store, dive, section, config, {s: inputs[s] for s in ("visual", "acoustic")})
    store.write_section_result(cells, dive, "fusion", section, "cells")
    store.write_section_result(windows, dive, "fusion", section, "windows")
    crust = cells.class_code.values == 0
    return {"cells": int(cells.sizes["cell"]), "windows": int(windows.sizes["ping"]),
            "crust_cells": int(crust.sum()),
            "cover_pct_mean": float(np.nanmean(windows.cover_pct.values)) if windows.sizes["ping"] else None}


def open_fused(store: CruiseStore, dive: str, section: int, what: str) -> xr.Dataset:
    """A section's fused ``cells`` or ``windows``, loaded."""
    return store.open_section_result(dive, "fusion", section, what)


def dive_results(store: CruiseStore, dive: str) -> tuple[xr.Dataset, xr.Dataset]:
    """The fused cells and the window series of every section of a dive (after ``crustflow process``), read
    once per process for the keys of its sections' fusion records (the dive's maps and the summary of a run
    both need them, #18)."""
    n = store.n_sections(dive)
    records = [read_record(store, dive, "fusion", k) for k in range(n)]
    missing = [k for k, rec in enumerate(records) if not is_done(rec)]
    if missing:
        raise IncompleteDataError(f"{store.path}: dive {dive!r} is not fully processed ({len(missing)} of {n} sections "
                             f"lack their fusion stage, first {missing[0]}); run `crustflow process`")

    def load() -> tuple[xr.Dataset, xr.Dataset]:
        cells = store.section_results(dive, "fusion", list(range(n)), "cell", "cells")      # packed: joined as arrays
        windows = store.section_results(dive, "fusion", list(range(n)), "ping", "windows")
        for ds in (cells, windows):          # shared by every caller of this process: a write into them raises
            for var in ds.variables.values():
                var.values.flags.writeable = False
        return cells, windows

    cells, windows = store.memo(("dive-results", dive, tuple(rec["key"] for rec in records)), load)
    return cells.copy(deep=False), windows.copy(deep=False)


def write_dive_maps(store: CruiseStore, dive: str) -> xr.Dataset:
    """The dive's 0.5 m maps, from its fused cells, written to the store."""

    config = store.config()
    cells, _ = dive_results(store, dive)
    maps = dive_maps(cells, config)
    maps.attrs.update({"dive": dive, "crs": store.dive_crs(dive),
                       "config_hash": config.config_hash(), "config": json.dumps(config.values())})
    store.write_maps(maps, dive)
    return maps
