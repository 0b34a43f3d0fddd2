"""The fusion stage over the store: the classified cells and ping thicknesses of a section and its
neighbours in, fused cells and the moving window at each ping out (thesis 3.4); and the dive's results."""
from __future__ import annotations

import json
from typing import Any, NamedTuple

import numpy as np
import xarray as xr

from ..config import Config
from ..errors import IncompleteDataError
from ..fusion.estimates import dive_maps, nan_mean
from ..fusion.maps import CELL_VARS, PING_VARS, WINDOW_FLAGS, CellGrid, fuse_cells, fuse_section
from ..grid import cell_index
from ..store import CruiseStore, has_pings, is_done, read_record
from ..store.layout import STAGES
from .batch import batch_halo, frame_sections, shared
from .inputs import section_neighbours


def section_fusion(store: CruiseStore, dive: str, section: int, config: Config,
                   keys: dict[str, dict] | None = None, share: bool = True) -> tuple[xr.Dataset, xr.Dataset]:
    """Fused cells of one section and the moving window at each of its pings, from the visual and
    acoustic results of every section within the halo (given their records' ``keys`` per stage and
    section, as the stage's inputs hold them with the batch's under ``batch``, each neighbour's results are
    read once per process, and the sections of one acoustic frame
    share one fused grid: :func:`batch_grid`; ``share=False`` fuses the section on its own all the same, with
    the batch's thickness variogram, for the tests). Without ``keys`` there is no batch: the section is fused
    on its own with its own variogram, so its ``thickness_sigma_mm`` may differ from the stage's."""
    near = section_neighbours(store, dive, section, config)
    keys = keys or {}
    visual_keys, acoustic_keys = keys.get("visual", {}), keys.get("acoustic", {})
    with_pings = [j for j in near if has_pings(store, dive, j)]
    own_cells = store.section_result(dive, "visual", section, list(CELL_VARS), visual_keys.get(str(section)))
    # the pings' times stay the stored float seconds: decoded to datetimes and encoded again for the windows they
    # cost ~1 ms a section (#18) and came back 1 ulp off on a tenth of the pings
    own_pings = store.section_result(dive, "acoustic", section, [*PING_VARS, *WINDOW_FLAGS],
                                     acoustic_keys.get(str(section)), "pings",
                                     decode_times=False) if section in with_pings else None
    box = reach_box(own_cells, own_pings, config)
    batch = batch_grid(store, dive, section, near, box, config, keys) if keys else None
    fused = (batch.grid, batch.maps) if batch is not None and batch.same_inputs and share else None
    cells = pings = None
    if fused is None:
        # the halo's arrays joined once by the store (as xarray.concat would join them), each neighbour read once
        cells = store.section_results(dive, "visual", near, "cell", names=list(CELL_VARS), keys=visual_keys,
                                      decode_times=False, combine_attrs="override")
        pings = store.section_results(dive, "acoustic", with_pings, "ping", "pings", list(PING_VARS),
                                      keys=acoustic_keys, decode_times=False,
                                      combine_attrs="override") if with_pings else None
        cells, pings = within_reach(cells, pings, box, config)
    fused_cells, windows = fuse_section(cells, pings, own_cells, own_pings, config, fused,
                                        None if batch is None else batch.grid)
    record = {"dive": dive, "section": section, **config.as_record()}
    record["config"] = json.dumps(record["config"])
    fused_cells.attrs = dict(record)
    windows.attrs = dict(record)
    return fused_cells, windows


# --- what a section's fused values depend on (#18) -------------------------------------
# A fused value at a cell is a window sum over the cells within d_th; a cell's mass is a window over the
# extrapolated thickness of the cells within d_th, each a window of its own. So the values at a section's
# own cells and own pings' footprint cells depend on the cells and pings within 2 d_th of them alone: those
# inside the section's "reach box" (its targets' bounding box on the grid, grown by 2 d_th). Fusing only
# those gives the same values, to the bit (every window sum covers the same cells in the same order, and
# the grid beyond them is zeros either way), on a grid the size of the section rather than of its halo.
def reach_box(own_cells: xr.Dataset, own_pings: xr.Dataset | None, config: Config) -> tuple[int, int, int, int] | None:
    """(x0, x1, y0, y1), inclusive grid indices, of the section's reach box; None when it has nothing of its own
    to fuse (then its values are NaN, or none, whatever the halo)."""
    ix, iy = [own_cells.ix.values], [own_cells.iy.values]
    if own_pings is not None:
        px, py, _ = _footprints(own_pings, config)
        ix.append(px)
        iy.append(py)
    return _box(np.concatenate(ix), np.concatenate(iy), config)


def _box(ix: np.ndarray, iy: np.ndarray, config: Config) -> tuple[int, int, int, int] | None:
    if len(ix) == 0:
        return None
    reach = 2 * int(np.ceil(config.window_of_influence_m / config.cell_size_m))
    return int(ix.min()) - reach, int(ix.max()) + reach, int(iy.min()) - reach, int(iy.max()) + reach


def _footprints(pings: xr.Dataset, config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ix, iy) of the cells the pings' footprints hit, and which pings have one (as fusion counts them)."""
    if not pings.sizes["ping"] or "hit_x" not in pings:         # else fuse_cells says what is missing
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64)
    hit = np.flatnonzero(np.isfinite(pings.hit_x.values))
    px, py = cell_index(pings.hit_x.values[hit], pings.hit_y.values[hit], config.cell_size_m)
    return px, py, hit


def _inside(box: tuple[int, int, int, int], cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    return (cx >= box[0]) & (cx <= box[1]) & (cy >= box[2]) & (cy <= box[3])


def within_reach(cells: xr.Dataset, pings: xr.Dataset | None, box: tuple[int, int, int, int] | None,
                 config: Config) -> tuple[xr.Dataset, xr.Dataset | None]:
    """The cells and pings inside a reach box (see above; all of them without a box). A 1 m section fused
    7 m of its halo's cells without it."""
    if box is None:
        return cells, pings
    cells = cells.isel(cell=np.flatnonzero(_inside(box, cells.ix.values, cells.iy.values)))
    if pings is not None and "hit_x" in pings:
        px, py, hit = _footprints(pings, config)
        pings = pings.isel(ping=hit[_inside(box, px, py)])
    return cells, pings


class BatchGrid(NamedTuple):
    """A batch's fused grid and maps (``fuse_cells``'), and whether they hold the same inputs as a section's own
    halo within its reach box."""
    grid: CellGrid
    maps: dict[str, np.ndarray]
    same_inputs: bool


def batch_grid(store: CruiseStore, dive: str, section: int, near: list[int], box: tuple[int, int, int, int] | None,
               config: Config, keys: dict[str, dict] | None = None) -> BatchGrid | None:
    """The fused grid (``fuse_cells``' grid and maps) of the sections that start in the section's acoustic frame
    (a batch of ``crustflow.pipeline.batches``: one thread or task), computed once for them all, and whether it
    holds the same inputs within the section's reach box as the section's own halo: no cell or ping of a
    section outside the halo lies in it (one could at a sharp turn of the track). Where it holds, the section
    takes the batch's values; where not, it is fused on its own, with the batch grid's thickness variogram
    (the sigma map's interpolation part) all the same, so that its values do not depend on which way it went.
    None when the section has no batch (a section of its own, as at the default 10 m).

    ``keys`` are the stage's inputs for the batch's sections: their records' keys by stage (``visual``,
    ``acoustic``) and, for those beyond the section's halo, under ``batch`` (``crustflow.pipeline.stage_inputs``);
    a section's record is read here only when ``keys`` do not give its key. The records themselves (their counts)
    are read once per batch, with the grid."""
    union = batch_halo(store, dive, section, config)
    if not union or box is None:
        return None
    batch = frame_sections(store, dive, section, config)
    keys = keys or {}
    expected = {}
    for stage in ("visual", "acoustic"):
        for j in union:
            state = keys.get(stage, {}).get(str(j)) or keys.get("batch", {}).get(stage, {}).get(str(j))
            if state is None:
                rec = read_record(store, dive, stage, j)
                state = rec["key"] if is_done(rec) else None
            if state is None:
                return None
            expected[(stage, j)] = state
    key = ("fused", str(store.path), dive, tuple(batch), config.config_hash(),
           tuple(sorted((stage, j, k) for (stage, j), k in expected.items())))
    fused = shared(key, lambda: _fuse_batch(store, dive, batch, union, expected, config))
    if fused is None:
        return None
    grid, maps, (cell_ix, cell_iy, cell_from), (ping_ix, ping_iy, ping_from) = fused
    foreign = [~np.isin(cell_from, near) & _inside(box, cell_ix, cell_iy),
               ~np.isin(ping_from, near) & _inside(box, ping_ix, ping_iy)]
    return BatchGrid(grid, maps, not any(f.any() for f in foreign))


def _fuse_batch(store: CruiseStore, dive: str, batch: list[int], union: list[int], expected: dict, config: Config):
    """``batch_grid``'s shared part: the union of the batch's halos fused within the batch's reach box, with the
    grid cells and footprints of the cells and pings in it and the section each came from (None when a record is
    not done with the ``expected`` key (a state such as "missing" never is), when the records' counts do not
    match what is stored, or when nothing is in reach)."""
    records = {(stage, j): read_record(store, dive, stage, j) for stage, j in expected}
    if not all(is_done(rec) and rec["key"] == expected[item] for item, rec in records.items()):
        return None
    keys = {stage: {str(j): records[(stage, j)]["key"] for j in union} for stage in ("visual", "acoustic")}
    with_pings = [j for j in union if records[("acoustic", j)]["summary"]["pings"] > 0]     # as has_pings
    cells = store.section_results(dive, "visual", union, "cell", names=list(CELL_VARS), keys=keys["visual"],
                                  decode_times=False, combine_attrs="override")
    pings = store.section_results(dive, "acoustic", with_pings, "ping", "pings", list(PING_VARS),
                                  keys=keys["acoustic"], decode_times=False,
                                  combine_attrs="override") if with_pings else None
    counts = [records[("visual", j)]["summary"].get("cells") for j in union]
    if None in counts:                                  # a record without its count: fused on its own
        return None
    cell_from = np.repeat(union, counts).astype(np.int64)
    ping_from = np.repeat(with_pings, [records[("acoustic", j)]["summary"]["pings"] for j in with_pings]).astype(np.int64)
    if (len(cell_from) != cells.sizes["cell"] or len(ping_from) != (0 if pings is None else pings.sizes["ping"])
            or (pings is not None and "hit_x" not in pings)):          # fused on its own, fuse_cells says why
        return None
    px, py, hit = _footprints(pings, config) if pings is not None else (np.empty(0, np.int64),) * 3
    ping_from = ping_from[hit]
    mine, own = np.isin(cell_from, batch), np.isin(ping_from, batch)
    box = _box(np.concatenate([cells.ix.values[mine], px[own]]), np.concatenate([cells.iy.values[mine], py[own]]),
               config)
    if box is None:
        return None
    kept = np.flatnonzero(_inside(box, cells.ix.values, cells.iy.values))
    cells = cells.isel(cell=kept)
    if not cells.sizes["cell"]:
        return None
    inside = _inside(box, px, py)
    pings = pings.isel(ping=hit[inside]) if pings is not None else None
    grid, maps = fuse_cells(cells, pings, config)
    return grid, maps, (cells.ix.values, cells.iy.values, cell_from[kept]), (px[inside], py[inside], ping_from[inside])


def run(store: CruiseStore, dive: str, section: int, config: Config, model, inputs: dict) -> dict[str, Any]:
    """The fusion stage of one section, written."""
    cells, windows = section_fusion(store, dive, section, config,
                                    {s: inputs[s] for s in ("visual", "acoustic", "batch") if s in inputs})
    store.write_section_results(dive, "fusion", section, {"cells": cells, "windows": windows})
    crust = cells.class_code.values == 0
    return {"cells": int(cells.sizes["cell"]), "windows": int(windows.sizes["ping"]),
            "crust_cells": int(crust.sum()),
            "cover_pct_mean": nan_mean(windows.cover_pct.values) if windows.sizes["ping"] else None}


def open_fused(store: CruiseStore, dive: str, section: int, what: str) -> xr.Dataset:
    """A section's fused ``cells`` or ``windows``, loaded."""
    return store.open_section_result(dive, "fusion", section, what)


def require_processed(store: CruiseStore, dive: str) -> list[dict[str, Any]]:
    """The fusion records of the dive's sections, every one done; else :class:`IncompleteDataError` saying
    whether the dive was never processed (no stage of any section has run) or how much is left."""
    n = store.n_sections(dive)
    records = [read_record(store, dive, "fusion", k) for k in range(n)]
    missing = [k for k, rec in enumerate(records) if not is_done(rec)]
    if not missing:
        return records
    if len(missing) == n and not any(read_record(store, dive, stage, k) for stage in STAGES for k in range(n)):
        raise IncompleteDataError(f"{store.path}: dive {dive!r} is not processed yet; run `crustflow process`")
    raise IncompleteDataError(f"{store.path}: dive {dive!r} is not fully processed ({len(missing)} of {n} sections "
                              f"lack their fusion stage, first {missing[0]}); run `crustflow process`")


def dive_results(store: CruiseStore, dive: str) -> tuple[xr.Dataset, xr.Dataset]:
    """The fused cells and the window series of every section of a dive (after ``crustflow process``), read
    once per process for the keys of its sections' fusion records (the dive's maps and the summary of a run
    both need them, #18)."""
    records = require_processed(store, dive)
    n = len(records)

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
