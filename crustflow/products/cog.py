"""Cloud-Optimized GeoTIFFs of grids on crustflow's cell grids.

Written with GDAL's COG driver through rasterio (tiled 256 x 256, overviews, DEFLATE or ZSTD) from
an in-memory GeoTIFF that carries the band's description, unit, tags and colour table; the
category names of a class raster go into the GDAL sidecar ``<file>.aux.xml`` (GeoTIFF itself has no
place for them), which QGIS and GDAL read. rio-cogeo's ``cog_translate`` is not used because it
drops band units; its validator checks every file in the tests.
"""
from __future__ import annotations

import math
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from ..store import atomic_output, atomic_write_text

BLOCK = 256
COMPRESSIONS = ("deflate", "zstd")


def grid_transform(origin_index_x: int, origin_index_y_top: int, cell_size_m: float):
    """The exact affine transform of a north-up raster on a grid of ``cell_size_m`` cells whose west edge
    is ``origin_index_x * cell_size_m`` and north edge ``origin_index_y_top * cell_size_m``.

    Built from integer cell indices, so the origin is the float nearest to the true edge and the pixel
    size is exactly ``cell_size_m`` (no drift from differencing cell-centre coordinates).
    """
    from rasterio.transform import Affine

    return Affine(cell_size_m, 0.0, origin_index_x * cell_size_m, 0.0, -cell_size_m, origin_index_y_top * cell_size_m)


def _overview_count(width: int, height: int) -> int:
    """At least one overview, more until the smallest one fits a tile."""
    return max(1, math.ceil(math.log2(max(width, height, 1) / BLOCK)))


def _category_sidecar(path: Path, categories: list[str]) -> Path:
    names = "".join(f"<Category>{escape(name)}</Category>" for name in categories)
    sidecar = path.with_name(path.name + ".aux.xml")
    atomic_write_text(sidecar, f'<PAMDataset><PAMRasterBand band="1"><CategoryNames>{names}</CategoryNames>'
                               "</PAMRasterBand></PAMDataset>\n")
    return sidecar


def write_cog(path: str | Path, values: np.ndarray, *, transform, crs: str, nodata: float | int, description: str,
              units: str, tags: dict[str, str] | None = None, colormap: dict[int, tuple[int, int, int, int]] | None = None,
              categories: list[str] | None = None, compress: str = "deflate", resampling: str = "average") -> list[Path]:
    """Write one band, ``values`` (rows from north to south, columns west to east), as a COG.

    Returns the files written (the COG, and its ``.aux.xml`` when ``categories`` are given). The file
    appears under its name only when complete (written to a temporary name, then renamed).
    """
    import rasterio
    import rasterio.shutil
    from rasterio.io import MemoryFile

    if compress not in COMPRESSIONS:
        raise ValueError(f"compress must be one of {COMPRESSIONS}, got {compress!r}")
    path = Path(path)
    height, width = values.shape
    profile = {"driver": "GTiff", "dtype": values.dtype, "count": 1, "height": height, "width": width,
               "crs": crs, "transform": transform, "nodata": nodata}
    with atomic_output(path) as tmp, MemoryFile() as memory, memory.open(**profile) as source:
        source.write(values, 1)
        source.set_band_description(1, description)
        source.set_band_unit(1, units)
        if tags:
            source.update_tags(1, **tags)
        if colormap:
            source.write_colormap(1, colormap)
        rasterio.shutil.copy(source, tmp, driver="COG", compress=compress.upper(), blocksize=BLOCK,
                             overview_resampling=resampling, overview_count=_overview_count(width, height),
                             predictor="YES" if values.dtype.kind == "f" else "NO")
    written = [path]
    if categories:
        written.append(_category_sidecar(path, categories))
    return written
