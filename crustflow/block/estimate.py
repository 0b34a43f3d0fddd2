"""The block estimate from the dives' 0.5 m maps and a polygon: each step one function, arrays in and out."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import xarray as xr

from ..config import Config
from ..errors import CrustflowError
from . import confidence as C
from .kriging import OrdinaryKriging, leave_group_out
from .simulation import Totals, distribution, simulate_totals
from .support import VARIABLES, BlockData, BlockGrid, block_grid, upscale_maps
from .variogram import Experimental, VariogramModel, experimental, fit_model, lag_bins, transect_direction_deg

MIN_DATA = 10
NEGATIVE_WARN_PCT = 25.0    # beyond, the Gaussian model of mass per unit area is doubtful


@dataclass
class VariableResult:
    """One variable's variograms, model, kriged map and variance (nx, ny; NaN outside), and its CV."""

    experimental: dict[str, Experimental]
    model: VariogramModel
    estimate: np.ndarray
    variance: np.ndarray
    cv: dict[str, float]
    cv_drift: dict[str, float] = field(default_factory=dict)


@dataclass
class BlockEstimate:
    grid: BlockGrid
    data: BlockData
    dives: list[str]
    variables: dict[str, VariableResult]
    classes: np.ndarray
    distance_m: np.ndarray
    totals: Totals
    summary: dict[str, Any] = field(default_factory=dict)


def select_data(data: BlockData, rings: list[np.ndarray], margin_m: float) -> BlockData:
    """The data within ``margin_m`` of the polygon's bounding box."""
    lo, hi = rings[0].min(axis=0) - margin_m, rings[0].max(axis=0) + margin_m
    keep = (data.x >= lo[0]) & (data.x <= hi[0]) & (data.y >= lo[1]) & (data.y <= hi[1])
    return data.subset(keep)


def variograms(data: BlockData, values: np.ndarray, config: Config) -> tuple[dict[str, Experimental], VariogramModel]:
    """Omnidirectional, along- and across-transect variograms of one variable, and the model fitted to the first."""
    ok = np.isfinite(values)
    extent = float(np.hypot(np.ptp(data.x[ok]), np.ptp(data.y[ok]))) if ok.any() else 0.0
    bins = lag_bins(config.block_cell_m, config.block_max_lag_m, extent)
    out = {"omni": experimental(data.x, data.y, values, bins)}
    direction = transect_direction_deg(data.x[ok], data.y[ok], data.group[ok])
    if direction is not None:
        for name, angle in (("along", direction), ("across", (direction + 90.0) % 180.0)):
            exp = experimental(data.x, data.y, values, bins, direction_deg=angle)
            if len(exp.lag_m) >= 3:              # "where the directions allow": enough pairs in 3 bins
                out[name] = exp
    model = fit_model(out["omni"], config.block_variogram_model)
    if model is None:
        raise CrustflowError(f"variogram: fewer than 3 lag bins with enough pairs ({int(ok.sum())} data); "
                             f"the block needs longer or more transects, or a smaller --cell")
    return out, model


def krige_grid(kriging: OrdinaryKriging, grid: BlockGrid) -> tuple[np.ndarray, np.ndarray]:
    """Estimate and variance on the cells inside the polygon, NaN elsewhere."""
    est, var = np.full(grid.shape, np.nan), np.full(grid.shape, np.nan)
    ci, cj = np.nonzero(grid.inside)
    est[ci, cj], var[ci, cj] = kriging.predict(grid.x[ci], grid.y[cj])
    return est, var


def cross_validation(model: VariogramModel, data: BlockData, values: np.ndarray, *,
                     drift: str = "none") -> dict[str, float]:
    """Leave-one-transect-out errors: mean error, RMSE, MAE and the mean squared standardised error (1 when the
    kriging variance is right; nugget added, as a datum carries it); ``drift="linear"``: universal kriging
    with a mean linear in x and y (the flank's depth plane as external drift; the stretch goal of #19)."""
    if len(np.unique(data.group)) < 2:
        return {"folds": 1, "n": 0, "me": float("nan"), "rmse": float("nan"), "mae": float("nan"), "msse": float("nan")}
    pred, var = leave_group_out(model, data.x, data.y, values, data.group, drift=drift)
    ok = np.isfinite(pred) & np.isfinite(values)
    err = pred[ok] - values[ok]
    return {"folds": int(len(np.unique(data.group))), "n": int(ok.sum()), "me": float(err.mean()),
            "rmse": float(np.sqrt(np.mean(err ** 2))), "mae": float(np.mean(np.abs(err))),
            "msse": float(np.mean(err ** 2 / (var[ok] + model.nugget)))}


def classify(grid: BlockGrid, data: BlockData, mass: VariableResult, config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Class codes (nx, ny; OUTSIDE beyond the polygon) by the configured rule, and the distance to data (m)."""
    ci, cj = np.nonzero(grid.inside)
    distance = np.full(grid.shape, np.nan)
    distance[ci, cj] = C.nearest_datum_m(grid.x[ci], grid.y[cj], data.x, data.y)
    if config.block_class_rule == "variance":
        codes = C.classify_by_variance(mass.variance, mass.model.sill - mass.model.nugget,
                                       config.block_measured_max_rel_var, config.block_indicated_max_rel_var)
    else:
        codes = C.classify_by_distance(distance, mass.model.range_m, config.block_measured_max_range_frac,
                                       config.block_indicated_max_range_frac)
    return codes, distance


def block_estimate(maps: Mapping[str, xr.Dataset], rings: list[np.ndarray], config: Config, *,
                   realisations: int | None = None, seed: int | None = None) -> BlockEstimate:
    """Variograms, kriged maps, classes and the simulated tonnes of the block inside ``rings`` (outer ring then
    holes, in the maps' CRS) from the dives' 0.5 m maps (``dive -> Dataset``)."""
    cell = config.block_cell_m
    data = upscale_maps(maps, cell, map_cell_m=config.map_cell_size_m, min_support_pct=config.block_min_support_pct)
    data = select_data(data, rings, config.block_data_margin_m)
    if len(data) < MIN_DATA:
        raise CrustflowError(f"block estimate: {len(data)} block cells of {cell} m carry data within "
                             f"{config.block_data_margin_m} m of the polygon; at least {MIN_DATA} are needed")
    grid = block_grid(rings, cell, extra_xy=np.column_stack([data.x, data.y]))
    if not grid.inside.any():
        raise CrustflowError(f"block estimate: the polygon holds no {cell} m cell")
    results = {}
    for name in VARIABLES:
        values = data.values[name]
        exp, model = variograms(data, values, config)
        kriging = OrdinaryKriging(model, data.x, data.y, values)
        est, var = krige_grid(kriging, grid)
        results[name] = VariableResult(exp, model, est, var, cross_validation(model, data, values),
                                       cross_validation(model, data, values, drift="linear"))
    classes, distance = classify(grid, data, results["mass_kg_m2"], config)
    mass = results["mass_kg_m2"]
    kriging = OrdinaryKriging(mass.model, data.x, data.y, data.values["mass_kg_m2"])
    seed = config.block_seed if seed is None else seed
    totals = simulate_totals(kriging, grid, classes, realisations or config.block_realisations, seed,
                             nugget_in_cells=config.block_nugget_in_cells)
    out = BlockEstimate(grid, data, list(maps), results, classes, distance, totals)
    out.summary = summarise(out, config)
    out.summary["simulation"]["seed"] = seed
    return out


def _class_rows(est: BlockEstimate) -> dict[str, dict[str, Any]]:
    grid, mass = est.grid, est.variables["mass_kg_m2"].estimate
    area = grid.fraction * grid.cell_m ** 2
    rows = {}
    for code, name in enumerate(C.CLASS_NAMES):
        here = est.classes == code
        sims = est.totals.by_class_t[:, code]
        rows[name] = {"cells": int(here.sum()), "area_m2": float(area[here].sum()),
                      "kriged_t": float(np.nansum(mass[here] * area[here]) / 1000.0),
                      **{k: v for k, v in distribution(sims).items() if k != "realisations"}}
    return rows


def summarise(est: BlockEstimate, config: Config) -> dict[str, Any]:
    """The JSON summary of a block estimate (without the surveyed-area total, which the stage adds)."""
    grid = est.grid
    area = grid.fraction * grid.cell_m ** 2
    mass = est.variables["mass_kg_m2"].estimate
    warnings = []
    if "across" not in est.variables["mass_kg_m2"].experimental:
        warnings.append("no across-transect variogram: too few pairs across the transects within the lags")
    if est.totals.negative_cell_pct > NEGATIVE_WARN_PCT:
        warnings.append(f"{est.totals.negative_cell_pct:.1f} % of simulated cell values are below 0 kg/m²: the "
                        f"Gaussian model fits this block poorly")
    if est.totals.negative_eigen_pct > 1:
        warnings.append(f"circulant embedding: {est.totals.negative_eigen_pct:.1f} % of the spectrum was negative")
    variables = {}
    for name, r in est.variables.items():
        variables[name] = {"model": r.model.as_dict(), "cv_leave_one_transect_out": r.cv,
                           "cv_leave_one_transect_out_linear_drift": r.cv_drift,
                           "experimental": {k: e.as_dict() for k, e in r.experimental.items()},
                           "kriged_mean": float(np.nansum(r.estimate * area) / area[np.isfinite(r.estimate)].sum())}
    return {
        "polygon_area_m2": float(area.sum()), "cell_m": grid.cell_m, "cells_inside": int(grid.inside.sum()),
        "grid": {"x0": float(grid.x[0]), "y0": float(grid.y[0]), "nx": grid.shape[0], "ny": grid.shape[1]},
        "data": {"cells": len(est.data), "dives": est.dives,
                 "support_pct_mean": float(est.data.support_pct.mean()),
                 "min_support_pct": config.block_min_support_pct},
        "variables": variables,
        "kriged_total_t": float(np.nansum(mass * area) / 1000.0),
        "simulation": {**distribution(est.totals.total_t), "seed": config.block_seed,
                       "negative_cell_pct": est.totals.negative_cell_pct, "negative_eigen_pct": est.totals.negative_eigen_pct},
        "class_rule": config.block_class_rule, "classes": _class_rows(est),
        "nearest_datum_m_max": float(np.nanmax(est.distance_m)),
        "warnings": warnings, **config.as_record(),
    }
