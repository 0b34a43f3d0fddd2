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
    codes = cells.class_code.values
    t_all = pings.thickness_mm.values
    counts = {"total": int(pings.sizes["ping"]), "with_thickness": int(np.isfinite(t_all).sum()),
              "on_crust": int(grid.crust[gi[inside], gj[inside]].sum())}
    return {"row": row, "valid_cells": valid_cells, "cover_series": cover_series, "mass_series": mass_series,
            "thickness": thickness, "maps": maps, "grid": grid, "grid_codes": codes, "ping_counts": counts,
            "ping_x": pings.hit_x.values, "ping_y": pings.hit_y.values, "ping_thickness": t_all}


def validate_samples(samples: xr.Dataset, ping_x: np.ndarray, ping_y: np.ndarray, thickness_mm: np.ndarray,
                     radius_m: float) -> list[dict[str, Any]]:
    """For each sample, the measured thicknesses within ``radius_m``: count, min, mean, max, the nearest
    one's distance and value, and whether the sample's thickness lies within their range (thesis 4.4.1)."""
    from scipy.spatial import cKDTree

    ok = np.isfinite(thickness_mm) & np.isfinite(ping_x)
    x, y, t = ping_x[ok], ping_y[ok], thickness_mm[ok]
    tree = cKDTree(np.column_stack([x, y])) if len(t) else None
    rows = []
    for sid, sx, sy, st in zip(samples.sample_id.values, samples.x.values, samples.y.values, samples.thickness_mm.values):
        row = {"sample_id": str(sid), "x": float(sx), "y": float(sy), "thickness_mm": float(st), "n": 0,
               "min_mm": None, "mean_mm": None, "max_mm": None, "nearest_m": None, "nearest_mm": None, "inside_range": False}
        if tree is not None:
            near = tree.query_ball_point([sx, sy], radius_m)
            distance, nearest = tree.query([sx, sy])
            row.update(nearest_m=float(distance), nearest_mm=float(t[nearest]))
            if near:
                values = t[near]
                row.update(n=len(near), min_mm=float(values.min()), mean_mm=float(values.mean()), max_mm=float(values.max()),
                           inside_range=bool(values.min() <= st <= values.max()))
        rows.append(row)
    return rows


def cruise_summary(store: CruiseStore, dives: list[str] | None = None) -> dict[str, Any]:
    """Per-transect rows, the cruise estimate with its uncertainty budget (linear and rss), cell and ping
    counts, the sample-based estimate and the validation against each sample.

    The cruise area counts each cell once, also where transects cross.
    """
    config = store.config()
    names = dives or store.dives()
    per_dive = [dive_estimate(store, d, config) for d in names]
    cells = set().union(*(e["valid_cells"] for e in per_dive))
    area = len(cells) * config.cell_size_m ** 2
    cover = np.concatenate([e["cover_series"] for e in per_dive])
    mass = np.concatenate([e["mass_series"] for e in per_dive])
    thickness = np.concatenate([e["thickness"] for e in per_dive])
    cover_mean = float(np.nanmean(cover))
    thickness_mean = float(np.mean(thickness)) if len(thickness) else float("nan")
    mass_mean = float(np.nanmean(mass))
    out: dict[str, Any] = {"transects": [e["row"] for e in per_dive], **config.as_record()}
    out["cruise"] = {"area_m2": area, "cover_pct_mean": cover_mean, "cover_pct_sd": float(np.nanstd(cover, ddof=1)),
                     "thickness_mm_mean": thickness_mean,
                     "thickness_mm_sd": float(np.std(thickness, ddof=1)) if len(thickness) > 1 else float("nan"),
                     "mass_kg_m2_mean": mass_mean, "mass_kg_m2_sd": float(np.nanstd(mass, ddof=1)),
                     "total_t": mass_mean * area / 1000.0}
    linear = error_budget(area, cover_mean, thickness_mean if np.isfinite(thickness_mean) else 0.0, config=config)
    out["budget_linear"] = linear
    out["budget_rss"] = error_budget(area, cover_mean, thickness_mean if np.isfinite(thickness_mean) else 0.0,
                                     combine="rss", config=config)
    out["area_m2"] = {"mean": area, "sd": None, "uncertainty": linear["area_m2"]["uncertainty"]}
    out["cover_pct"] = {"mean": cover_mean, "sd": float(np.nanstd(cover, ddof=1)), "uncertainty": linear["cover_pct"]["uncertainty"]}
    out["thickness_mm"] = {"mean": thickness_mean, "sd": float(np.std(thickness, ddof=1)) if len(thickness) > 1 else None,
                           "uncertainty": linear["thickness_mm"]["uncertainty"]}
    out["mass_kg_m2"] = {"mean": mass_mean, "sd": float(np.nanstd(mass, ddof=1)),
                         "uncertainty": mass_mean * linear["mass_kg_m2"]["relative_pct"] / 100}
    out["mass_t"] = {"value": mass_mean * area / 1000.0, "uncertainty": mass_mean * area / 1000.0 * linear["total_t"]["relative_pct"] / 100}
    codes = np.concatenate([e["grid_codes"] for e in per_dive])
    out["cells"] = {"total": int(len(codes)), "crust": int((codes == 0).sum()), "nodules": int((codes == 1).sum()),
                    "sediment": int((codes == 2).sum()), "invalid": int((codes < 0).sum())}
    out["pings"] = {k: int(sum(e["ping_counts"][k] for e in per_dive)) for k in ("total", "on_crust", "with_thickness")}
    samples = store.samples()
    if samples is not None and samples.sizes["sample"] >= 2:
        samples = samples.load()
        out["samples_estimate"] = sample_estimate(samples.thickness_mm.values, cover_mean, area, config=config)
        px = np.concatenate([e["ping_x"] for e in per_dive])
        py = np.concatenate([e["ping_y"] for e in per_dive])
        pt = np.concatenate([e["ping_thickness"] for e in per_dive])
        out["samples"] = validate_samples(samples, px, py, pt, config.sample_radius_m)
    out["simulated_sampling"] = simulated_sampling([e["mass_series"] for e in per_dive],
                                                   repeats=config.simulated_sampling_repeats)
    return out


def simulated_sampling(mass_series_per_dive: list[np.ndarray], ks=(5, 10, 20, 50, 100, 200, 500), *,
                       repeats: int = 50, seed: int = 0) -> list[dict[str, float]]:
    """Thesis Fig. 4-17: estimate the mean mass per unit area from k random measurement points, drawn
    equally from each transect, ``repeats`` times; mean and sd of the estimate for each k."""
    rng = np.random.default_rng(seed)
    series = [np.asarray(m, float)[np.isfinite(m)] for m in mass_series_per_dive]
    series = [m for m in series if len(m)]
    if not series:
        raise CrustflowError("simulated_sampling: no window positions with a mass per unit area")
    rows = []
    for k in ks:
        per = max(1, int(round(k / len(series))))
        estimates = [np.mean(np.concatenate([rng.choice(m, size=per, replace=len(m) < per) for m in series]))
                     for _ in range(repeats)]
        rows.append({"k": int(per * len(series)), "mean_kg_m2": float(np.mean(estimates)),
                     "sd_kg_m2": float(np.std(estimates, ddof=1))})
    return rows
