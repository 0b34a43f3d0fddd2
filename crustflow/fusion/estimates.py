"""Per-transect and cruise estimates from the stored visual and acoustic results (method.md §4-5)."""
from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

from ..config import Config
from ..errors import CrustflowError
from ..io.store import CruiseStore
from ..visual.features import cell_index
from .maps import fuse, rasterise
from .uncertainty import error_budget, sample_estimate


def _dive_results(store: CruiseStore, dive: str) -> tuple[xr.Dataset, xr.Dataset]:
    from ..acoustic.process import open_section_pings
    from ..visual.training import open_section_cells

    n = store.sections(dive).sizes["section"]
    try:
        cells = xr.concat([open_section_cells(store, dive, k)[["class_code"]].load() for k in range(n)], dim="cell")
        pings = xr.concat([open_section_pings(store, dive, k)[["hit_x", "hit_y", "thickness_mm"]].load() for k in range(n)],
                          dim="ping")
    except (FileNotFoundError, KeyError) as exc:
        raise CrustflowError(f"{store.path}: dive {dive!r} is not fully processed; run `crustflow process` ({exc})") from None
    return cells, pings


def dive_estimate(store: CruiseStore, dive: str, config: Config | None = None) -> dict[str, Any]:
    """Thesis Table 4.4 row of one transect, and the window series at every ping footprint."""
    config = config or store.config()
    cells, pings = _dive_results(store, dive)
    size = config.cell_size_m
    ok = np.isfinite(pings.hit_x.values)
    pix, piy = cell_index(pings.hit_x.values[ok], pings.hit_y.values[ok], size)
    halo = int(np.ceil(config.window_of_influence_m / size))
    grid = rasterise(cells.ix.values, cells.iy.values, cells.class_code.values, pix, piy,
                     pings.thickness_mm.values[ok], halo=halo)
    maps = fuse(grid, config)
    gi, gj = pix - grid.i0, piy - grid.j0
    inside = (gi >= 0) & (gi < grid.valid.shape[0]) & (gj >= 0) & (gj < grid.valid.shape[1])
    cover_series = np.full(ok.sum(), np.nan)
    mass_series = np.full(ok.sum(), np.nan)
    cover_series[inside] = maps["cover_pct"][gi[inside], gj[inside]]     # window centred at each footprint
    mass_series[inside] = maps["mass_kg_m2"][gi[inside], gj[inside]]
    thickness = pings.thickness_mm.values[np.isfinite(pings.thickness_mm.values)]
    area = float(grid.valid.sum() * size * size)
    mass_mean = float(np.nanmean(mass_series)) if np.isfinite(mass_series).any() else float("nan")
    row = {"dive": dive, "length_m": float(store.manifest()["dives"][dive]["files"]["nav.csv"]["track_length_m"]),
           "area_m2": area, "thickness_mm_mean": float(np.mean(thickness)) if len(thickness) else float("nan"),
           "thickness_mm_sd": float(np.std(thickness, ddof=1)) if len(thickness) > 1 else float("nan"),
           "cover_pct_mean": float(np.nanmean(cover_series)), "cover_pct_sd": float(np.nanstd(cover_series, ddof=1)),
           "mass_kg_m2_mean": mass_mean, "mass_kg_m2_sd": float(np.nanstd(mass_series, ddof=1)),
           "total_t": mass_mean * area / 1000.0, "pings_with_thickness": int(len(thickness))}
    valid_cells = {(grid.i0 + i, grid.j0 + j) for i, j in zip(*np.nonzero(grid.valid))}
    return {"row": row, "valid_cells": valid_cells, "cover_series": cover_series, "mass_series": mass_series,
            "thickness": thickness, "maps": maps, "grid": grid}


def cruise_summary(store: CruiseStore, dives: list[str] | None = None) -> dict[str, Any]:
    """Per-transect rows, the cruise estimate with its uncertainty budget (linear and rss) and the samples column.

    The cruise area counts each cell once, also where transects cross.
    """
    config = store.config()
    per_dive = [dive_estimate(store, d, config) for d in (dives or store.dives())]
    cells = set().union(*(e["valid_cells"] for e in per_dive))
    area = len(cells) * config.cell_size_m ** 2
    cover = np.concatenate([e["cover_series"] for e in per_dive])
    mass = np.concatenate([e["mass_series"] for e in per_dive])
    thickness = np.concatenate([e["thickness"] for e in per_dive])
    cover_mean, thickness_mean = float(np.nanmean(cover)), float(np.mean(thickness)) if len(thickness) else float("nan")
    cruise = {"area_m2": area, "cover_pct_mean": cover_mean, "cover_pct_sd": float(np.nanstd(cover, ddof=1)),
              "thickness_mm_mean": thickness_mean, "thickness_mm_sd": float(np.std(thickness, ddof=1)) if len(thickness) > 1 else float("nan"),
              "mass_kg_m2_mean": float(np.nanmean(mass)), "mass_kg_m2_sd": float(np.nanstd(mass, ddof=1)),
              "total_t": float(np.nanmean(mass)) * area / 1000.0}
    out = {"transects": [e["row"] for e in per_dive], "cruise": cruise, **config.as_record()}
    if np.isfinite(thickness_mean):
        out["budget_linear"] = error_budget(area, cover_mean, thickness_mean, config=config)
        out["budget_rss"] = error_budget(area, cover_mean, thickness_mean, combine="rss", config=config)
    samples = store.samples()
    if samples is not None and samples.sizes["sample"] >= 2:
        out["samples"] = sample_estimate(samples.thickness_mm.values, cover_mean, area, config=config)
    return out
