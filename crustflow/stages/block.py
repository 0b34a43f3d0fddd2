"""``crustflow block``: read the dives' 0.5 m maps and a polygon, estimate the block, write its products.

Outputs in ``DIR`` (default ``STORE/results/block/<polygon name>``):

* ``<variable>_estimate.tif`` and ``<variable>_variance.tif`` for mass per unit area, cover and thickness,
  and ``class.tif`` (0 measured, 1 indicated, 2 inferred, -1 outside): Cloud-Optimised GeoTIFFs (rio-cogeo)
  on the block grid, in the cruise CRS;
* ``realisations.csv``: each conditional simulation's total and per-class tonnes;
* ``block.json``: the summary (variograms, models, cross-validation, totals, classes, config) with the
  surveyed-area total of ``summary.json`` beside the block total;
* ``figures/``: variograms, maps, tonnage distribution.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..block import confidence as C
from ..block.estimate import BlockEstimate, block_estimate as estimate_arrays
from ..block.simulation import distribution, with_relative_error
from ..config import Config
from ..errors import CrustflowError
from ..io.polygon import read_polygon
from ..store import CruiseStore, atomic_output, layout


def read_maps(store: CruiseStore, dives: list[str] | None = None) -> tuple[dict[str, xr.Dataset], str]:
    """Each dive's 0.5 m maps (loaded) and the CRS they share."""
    names = dives or store.dives()
    maps, crs = {}, set()
    for dive in names:
        try:
            maps[dive] = store.open_maps(dive).load()
        except (FileNotFoundError, KeyError, OSError) as exc:
            raise CrustflowError(f"{store.path}: dive {dive!r} has no 0.5 m maps ({type(exc).__name__}); "
                                 f"run `crustflow process` first") from None
        crs.add(maps[dive].attrs.get("crs") or store.dive_crs(dive))
    if len(crs) > 1:
        raise CrustflowError(f"{store.path}: the dives' maps are in different CRSs {sorted(map(str, crs))}")
    return maps, crs.pop() if crs else None


def surveyed_total(store: CruiseStore) -> dict[str, Any] | None:
    """The surveyed-area estimate of the cruise summary (``results/summary.json``), if it exists."""
    path = store.summary_path
    if not path.exists():
        return None
    s = json.loads(path.read_text())
    rss = (s.get("budget_rss") or {}).get("mass_kg_m2") or {}
    return {"area_m2": s["area_m2"]["mean"], "mass_t": s["mass_t"]["value"],
            "mass_t_uncertainty": s["mass_t"]["uncertainty"], "source": "results/summary.json",
            "mass_kg_m2_relative_pct_rss": rss.get("relative_pct")}


def survey_error_band(est: BlockEstimate, surveyed: dict | None) -> dict[str, Any] | None:
    """The simulations' distribution with the survey's mass-per-unit-area error (cover, thickness, density;
    root-sum-square, from summary.json) applied to the whole block; None without a summary."""
    rel = (surveyed or {}).get("mass_kg_m2_relative_pct_rss")
    if rel is None:
        return None
    totals = with_relative_error(est.totals.total_t, rel, est.summary["simulation"]["seed"])
    return {**distribution(totals), "relative_pct": rel}


def write_cog(values: np.ndarray, est: BlockEstimate, crs: str | None, path: Path, nodata: float) -> Path:
    """A (nx, ny) block grid as a north-up Cloud-Optimised GeoTIFF (DEFLATE)."""
    import rasterio
    from rasterio.io import MemoryFile
    from rasterio.transform import from_origin
    from rio_cogeo.cogeo import cog_translate
    from rio_cogeo.profiles import cog_profiles

    grid = est.grid
    image = np.where(np.isfinite(values), values, nodata).T[::-1]
    transform = from_origin(grid.x[0] - grid.cell_m / 2, grid.y[-1] + grid.cell_m / 2, grid.cell_m, grid.cell_m)
    profile = {"driver": "GTiff", "width": image.shape[1], "height": image.shape[0], "count": 1,
               "dtype": image.dtype.name, "crs": crs, "transform": transform, "nodata": nodata}
    with atomic_output(path) as tmp, MemoryFile() as memory:
        with memory.open(**profile) as dataset:
            dataset.write(image, 1)
        with memory.open() as dataset:
            cog_translate(dataset, str(tmp), cog_profiles.get("deflate"), quiet=True, in_memory=True)
    with rasterio.open(path):         # readable, or fail here rather than in the user's GIS
        pass
    return path


def write_realisations(est: BlockEstimate, path: Path) -> Path:
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["realisation", "total_t", *(f"{name}_t" for name in C.CLASS_NAMES)])
        for k, (total, by_class) in enumerate(zip(est.totals.total_t, est.totals.by_class_t)):
            writer.writerow([k, f"{total:.3f}", *(f"{v:.3f}" for v in by_class)])
    return path


def write_outputs(est: BlockEstimate, rings: list[np.ndarray], crs: str | None, out: Path,
                  surveyed: dict | None, source: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every product of a block estimate in ``out``; returns the summary written as ``block.json``."""
    from ..block import figures

    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for name, r in est.variables.items():
        files[f"{name}_estimate"] = write_cog(r.estimate.astype(np.float32), est, crs, out / f"{name}_estimate.tif", np.nan)
        files[f"{name}_variance"] = write_cog(r.variance.astype(np.float32), est, crs, out / f"{name}_variance.tif", np.nan)
    files["class"] = write_cog(est.classes.astype(np.int8), est, crs, out / "class.tif", -1)
    files["realisations"] = write_realisations(est, out / "realisations.csv")
    surveyed_t = surveyed["mass_t"] if surveyed else None
    files["variograms_figure"] = figures.variogram_figure(est, out / "figures" / "variograms.png")
    files["maps_figure"] = figures.maps_figure(est, out / "figures" / "maps.png", rings)
    files["tonnage_figure"] = figures.tonnage_figure(est, out / "figures" / "tonnage.png", surveyed_t=surveyed_t)
    summary = {**est.summary, **(source or {}), "crs": crs, "surveyed_area": surveyed,
               "simulation_with_survey_errors": survey_error_band(est, surveyed),
               "files": {k: Path(v).relative_to(out).as_posix() for k, v in files.items()}}
    with atomic_output(out / "block.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=1, default=float))
    return summary


def run_block(store: CruiseStore | str | Path, polygon: str | Path, *, cell_m: float | None = None,
              realisations: int | None = None, out: str | Path | None = None,
              dives: list[str] | None = None) -> dict[str, Any]:
    """The block estimate of ``polygon`` (GeoJSON, cruise CRS) from a processed store: writes the products
    (module docstring) and returns the summary. Also ``crustflow.block_estimate``."""
    store = store if isinstance(store, CruiseStore) else CruiseStore(store)
    config = store.config()
    if cell_m is not None:
        config = Config.from_mapping({**config.values(), "block_cell_m": cell_m}, source="--cell")
    rings = read_polygon(polygon)
    maps, crs = read_maps(store, dives)
    est = estimate_arrays(maps, rings, config, realisations=realisations)
    target = Path(out) if out else layout.block(store.path, Path(polygon).stem)
    source = {"store": str(store.path), "polygon": str(polygon), "out": str(target)}
    return write_outputs(est, rings, crs, target, surveyed_total(store), source)


block_estimate = run_block          # the public name: crustflow.block_estimate(store, polygon, ...)
