"""``crustflow export``: a dive's results as CSV tables and GeoTIFF rasters in the dive CRS (for QGIS)."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..classes import code_name
from ..errors import CrustflowError
from ..stages.acoustic import open_section_pings
from ..stages.fusion import dive_results
from ..store import CruiseStore, atomic_output, has_pings


def _write_csv(path: Path, header: list[str], columns: list[np.ndarray], formats: list[str]) -> Path:
    """Write columns as CSV through a temporary file (a reader never sees half a table)."""
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for row in zip(*columns):
            writer.writerow(["" if isinstance(v, float) and not np.isfinite(v) else (f % v if f else v)
                             for v, f in zip(row, formats)])
    return path


def _raster(values: np.ndarray, x: np.ndarray, y: np.ndarray, crs: str, name: str, units: str,
            nodata: float | int) -> xr.DataArray:
    """A (x, y) grid of cell-centre coordinates as a north-up raster (rows from north to south)."""
    import rioxarray  # noqa: F401  (registers the .rio accessor)

    da = xr.DataArray(values.T[::-1], dims=("y", "x"), coords={"y": y[::-1], "x": x}, name=name,
                      attrs={"units": units, "long_name": name})
    da = da.rio.write_crs(crs).rio.write_nodata(nodata, encoded=False)
    return da


def _write_raster(da: xr.DataArray, path: Path) -> Path:
    with atomic_output(path) as tmp:
        da.rio.to_raster(tmp, compress="DEFLATE")
    return path


def export_dive(store: CruiseStore, dive: str, out: str | Path) -> dict[str, Any]:
    """Write ``pings.csv``, ``cells.csv``, ``windows.csv`` and the GeoTIFFs ``class_0.1m.tif``,
    ``cover_pct_0.5m.tif``, ``thickness_mm_0.5m.tif``, ``mass_kg_m2_0.5m.tif`` for one dive."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = store.config()
    cells, windows = dive_results(store, dive)
    pings = [open_section_pings(store, dive, k).load() for k in range(store.n_sections(dive)) if has_pings(store, dive, k)]
    crs = store.dive_crs(dive)
    if not crs:
        raise CrustflowError(f"{store.path}: dive {dive!r} has no CRS in dive.toml or cruise.toml")
    written = []
    if pings:
        p = xr.concat(pings, dim="ping", combine_attrs="drop_conflicts")
        cls = p.footprint_class.values
        written.append(_write_csv(out / "pings.csv",
                                  ["time", "x", "y", "z", "class", "thickness_mm", "quality", "buried_crust"],
                                  [p.time.values, p.hit_x.values, p.hit_y.values, p.hit_z.values,
                                   [code_name(c, invalid="unknown") for c in cls],
                                   p.thickness_mm.values, p.quality.values, p.buried_crust.values.astype(int)],
                                  ["%.3f", "%.3f", "%.3f", "%.3f", "", "%.2f", "%.4f", ""]))
    written.append(_write_csv(out / "cells.csv", ["x", "y", "class", "thickness_mm", "cover_pct", "mass_kg_m2"],
                              [cells.x.values, cells.y.values, [code_name(c) for c in cells.class_code.values],
                               cells.thickness_mm.values, cells.cover_pct.values, cells.mass_kg_m2.values],
                              ["%.2f", "%.2f", "", "%.2f", "%.2f", "%.3f"]))
    written.append(_write_csv(out / "windows.csv",
                              ["time", "x", "y", "ping_thickness_mm", "thickness_mm", "cover_pct", "mass_kg_m2"],
                              [windows.time.values, windows.hit_x.values, windows.hit_y.values,
                               windows.ping_thickness_mm.values, windows.thickness_mm.values, windows.cover_pct.values,
                               windows.mass_kg_m2.values],
                              ["%.3f", "%.3f", "%.3f", "%.2f", "%.2f", "%.2f", "%.3f"]))
    # class at 0.1 m: -1 where no valid cell (also no data)
    size = config.cell_size_m
    ix, iy = cells.ix.values, cells.iy.values
    i0, j0 = int(ix.min()), int(iy.min())
    grid = np.full((int(ix.max()) - i0 + 1, int(iy.max()) - j0 + 1), -1, np.int8)
    grid[ix - i0, iy - j0] = cells.class_code.values
    x = (np.arange(grid.shape[0]) + i0 + 0.5) * size
    y = (np.arange(grid.shape[1]) + j0 + 0.5) * size
    written.append(_write_raster(_raster(grid, x, y, crs, "class", "0 crust, 1 nodules, 2 sediment", -1),
                                 out / "class_0.1m.tif"))
    maps = store.open_maps(dive).load()
    tag = f"{config.map_cell_size_m:g}m"
    for name, units in (("cover_pct", "%"), ("thickness_mm", "mm"), ("mass_kg_m2", "kg m-2")):
        da = _raster(maps[name].values.astype(np.float32), maps.x.values, maps.y.values, crs, name, units, np.nan)
        written.append(_write_raster(da, out / f"{name}_{tag}.tif"))
    return {"dive": dive, "crs": crs, "files": [str(p) for p in written]}
