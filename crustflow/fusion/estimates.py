"""Per-transect and cruise estimates from fused cells and window series (method.md §4-5)."""
from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

from ..classes import CLASS_NAMES, CRUST
from ..config import Config
from ..errors import CrustflowError
from .maps import CRUST_ONLY, FUSED_ATTRS, MAP_NAMES
from .defensible import defensible_estimates
from .intervals import Transect
from .uncertainty import error_budget, sample_estimate
from .windows import window_positions



def nan_mean(values: np.ndarray) -> float:
    """``np.nanmean`` of ``values``, NaN where all are NaN (a dive or section with none), without its warning."""
    values = np.asarray(values, np.float64)
    known = ~np.isnan(values)
    return float(values[known].mean()) if known.any() else float("nan")

def _sd(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")


def _mean(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.mean(values)) if len(values) else float("nan")


def transect_estimate(dive: str, cells: xr.Dataset, windows: xr.Dataset, length_m: float,
                      config: Config) -> dict[str, Any]:
    """Thesis Table 4.4 row of one transect from its fused cells and window series, and those series."""
    size = config.cell_size_m
    codes = cells.class_code.values
    valid = codes >= 0
    # a pick that fusion left out (quality under fusion_min_quality) is no thickness measurement here either
    ping_thickness = np.where(windows.ping_weight.values > 0, windows.ping_thickness_mm.values, np.nan)
    ping_sigma = np.where(np.isfinite(ping_thickness), windows.ping_sigma_mm.values, np.nan)
    thickness = ping_thickness
    keep = window_positions(thickness, config.window_centres)       # thesis 3.4 reading as an option (#16)
    thickness = thickness[np.isfinite(thickness)]
    cover_series = np.where(keep, windows.cover_pct.values, np.nan)
    mass_series, filled = fill_unknown_mass(np.where(keep, windows.mass_kg_m2.values, np.nan), cover_series)
    area = float(valid.sum() * size * size)
    mass_mean = _mean(mass_series)
    row = {"dive": dive, "length_m": float(length_m),
           "area_m2": area, "thickness_mm_mean": _mean(thickness), "thickness_mm_sd": _sd(thickness),
           "cover_pct_mean": _mean(cover_series), "cover_pct_sd": _sd(cover_series),
           "mass_kg_m2_mean": mass_mean, "mass_kg_m2_sd": _sd(mass_series),
           "total_t": mass_mean * area / 1000.0, "pings_with_thickness": int(len(thickness)),
           "pings_sigma_uncalibrated": _uncalibrated(ping_thickness, windows), "windows_mass_filled": filled,
           "crust_cells_sigma_unknown": _sigma_unknown(cells)}
    valid_cells = set(zip(cells.ix.values[valid].tolist(), cells.iy.values[valid].tolist()))
    counts = {"total": int(windows.sizes["ping"]), "with_thickness": int(len(thickness)),
              "on_crust": int((windows.footprint_class.values == 0).sum())}
    return {"row": row, "valid_cells": valid_cells, "cover_series": cover_series, "mass_series": mass_series,
            "thickness": thickness, "cells": cells, "grid_codes": codes, "ping_counts": counts,
            "ping_x": windows.hit_x.values, "ping_y": windows.hit_y.values,
            "ping_thickness": ping_thickness, "ping_sigma": ping_sigma}


def fill_unknown_mass(mass_kg_m2: np.ndarray, cover_pct: np.ndarray) -> tuple[np.ndarray, int]:
    """The window series' mass with the windows none of whose crust has a thickness within d_th (mass NaN, cover
    known and above 0) given the transect's mean crust mass over their cover: ``cover x sum(mass) / sum(cover)``
    of the windows with a mass and crust. Left out of the series, those crust-rich windows would take the
    transect's mean mass towards its sediment; at 0 kg/m2 (before session 10) they halved a hard dive's tonnes.
    Returns (the series, how many windows were given a mass)."""
    mass, cover = np.asarray(mass_kg_m2, float), np.asarray(cover_pct, float)
    gap = np.isnan(mass) & np.isfinite(cover) & (cover > 0)
    known = np.isfinite(mass) & np.isfinite(cover) & (cover > 0)
    if not gap.any() or not known.any():
        return mass, 0
    per_cover = float(mass[known].sum() / cover[known].sum())        # kg/m2 per percentage point of cover
    return np.where(gap, cover * per_cover, mass), int(gap.sum())


def _sigma_unknown(cells: xr.Dataset) -> int | None:
    """How many crust cells have a fused thickness but no sigma: their section's measured cells were too few to
    fit a thickness variogram (``variogram_min_pairs`` pairs in no lag bin), so the interpolation part is not
    known; None for results fused without a sigma."""
    if "thickness_sigma_mm" not in cells:
        return None
    crust = (cells.class_code.values == CRUST) & np.isfinite(cells.thickness_mm.values)
    return int((crust & ~np.isfinite(cells.thickness_sigma_mm.values)).sum())


def _uncalibrated(ping_thickness: np.ndarray, windows: xr.Dataset) -> int | None:
    """How many of the pings with a thickness carry a sigma that is not calibrated (``ping_sigma_calibrated``
    0: weak picks, other pickers); None for results written before fusion said so."""
    if "ping_sigma_calibrated" not in windows:
        return None
    return int((np.isfinite(ping_thickness) & (windows.ping_sigma_calibrated.values == 0)).sum())


def dive_maps(cells: xr.Dataset, config: Config) -> xr.Dataset:
    """The 0.5 m maps of a dive: the mean of the 0.1 m values of each map cell (method.md §4), on a grid
    aligned to multiples of ``map_cell_size_m``; x and y are cell centres in the dive CRS. The thickness
    map and its sigma average the crust cells only (NaN where a map cell has none); the mass map counts the
    cells of unknown crust thickness as the summary does (``mass_filled_cells``)."""
    factor = int(round(config.map_cell_size_m / config.cell_size_m))
    if cells.sizes["cell"] == 0:                 # a dive without points (a camera that failed): empty maps
        empty = {name: (("x", "y"), np.empty((0, 0)), dict(FUSED_ATTRS[name])) for name in MAP_NAMES}
        return xr.Dataset({**empty, **{name: (("x", "y"), np.empty((0, 0), np.int16))
                                       for name in ("cells", "crust_cells", "mass_filled_cells")}},
                          coords={"x": ("x", np.empty(0)), "y": ("y", np.empty(0))},
                          attrs={"map_cell_size_m": config.map_cell_size_m})
    bi, bj = np.floor_divide(cells.ix.values, factor), np.floor_divide(cells.iy.values, factor)
    i0, j0 = int(bi.min()), int(bj.min())
    shape = (int(bi.max()) - i0 + 1, int(bj.max()) - j0 + 1)
    flat = (bi - i0) * shape[1] + (bj - j0)
    out = {}
    crust_cell = cells.class_code.values == CRUST
    # as the summary's series (fill_unknown_mass): a cell whose window's crust has no thickness within d_th gets
    # its cover times the dive's mean mass per cover, so the maps (and the block estimate on them) count it
    mass, _ = fill_unknown_mass(cells.mass_kg_m2.values, cells.cover_pct.values)
    filled = np.isnan(cells.mass_kg_m2.values) & np.isfinite(mass)
    for name in MAP_NAMES:
        v = mass if name == "mass_kg_m2" else cells[name].values
        # thickness is that of the crust in the block: its non-crust cells hold 0 (method §4), not a thickness
        ok = np.isfinite(v) & (crust_cell if name in CRUST_ONLY else True)
        total = np.bincount(flat[ok], weights=v[ok], minlength=shape[0] * shape[1])
        count = np.bincount(flat[ok], minlength=shape[0] * shape[1])
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(count > 0, total / count, np.nan).reshape(shape)
        out[name] = (("x", "y"), mean, dict(FUSED_ATTRS[name]))
    crust = np.bincount(flat, weights=crust_cell, minlength=shape[0] * shape[1])
    out["cells"] = (("x", "y"), np.bincount(flat, weights=cells.class_code.values >= 0,
                                            minlength=shape[0] * shape[1]).reshape(shape).astype(np.int16),
                    {"long_name": "valid 0.1 m cells in the map cell"})
    out["crust_cells"] = (("x", "y"), crust.reshape(shape).astype(np.int16), {"long_name": "crust 0.1 m cells"})
    out["mass_kg_m2"][2]["comment"] = ("cells of crust without a thickness within d_th count their cover times the "
                                       "dive's mean mass per cover (mass_filled_cells)")
    out["mass_filled_cells"] = (("x", "y"), np.bincount(flat, weights=filled, minlength=shape[0] * shape[1])
                                .reshape(shape).astype(np.int16),
                                {"long_name": "0.1 m cells whose mass is their cover times the dive's mean mass per "
                                              "cover (their crust has no thickness within d_th)"})
    step = config.map_cell_size_m
    return xr.Dataset(out, coords={"x": ("x", (np.arange(shape[0]) + i0 + 0.5) * step, {"units": "m"}),
                                   "y": ("y", (np.arange(shape[1]) + j0 + 0.5) * step, {"units": "m"})},
                      attrs={"map_cell_size_m": step})


def cruise_estimate(per_dive: list[dict[str, Any]], samples: xr.Dataset | None, config: Config, *,
                    confusion: dict[str, Any] | None = None) -> dict[str, Any]:
    """Per-transect rows (``transect_estimate`` of each dive), the cruise estimate with its uncertainty budget
    (linear and rss), cell and ping counts, the sample-based estimate, the validation against each sample
    and the uncertainty from the data (:mod:`crustflow.fusion.defensible`; ``confusion``: the classifier's
    held-out ``{"confusion": 3x3, ...}`` with where it comes from, or None).

    The cruise area counts each cell once, also where transects cross.
    """
    cells = set().union(*(e["valid_cells"] for e in per_dive))
    area = len(cells) * config.cell_size_m ** 2
    cover = np.concatenate([e["cover_series"] for e in per_dive])
    mass = np.concatenate([e["mass_series"] for e in per_dive])
    thickness = np.concatenate([e["thickness"] for e in per_dive])
    cover_mean = nan_mean(cover)
    thickness_mean = float(np.mean(thickness)) if len(thickness) else float("nan")
    mass_mean = nan_mean(mass)
    out: dict[str, Any] = {"transects": [e["row"] for e in per_dive], **config.as_record()}
    out["cruise"] = {"area_m2": area, "cover_pct_mean": cover_mean, "cover_pct_sd": float(np.nanstd(cover, ddof=1)),
                     "thickness_mm_mean": thickness_mean,
                     "thickness_mm_sd": float(np.std(thickness, ddof=1)) if len(thickness) > 1 else float("nan"),
                     "mass_kg_m2_mean": mass_mean, "mass_kg_m2_sd": float(np.nanstd(mass, ddof=1)),
                     "total_t": mass_mean * area / 1000.0}
    # a cruise without a single valid window or measured thickness (a camera or probe that failed) still gets
    # its summary: the budget is computed with 0 in place of the unknown, and the unknown values stay NaN
    known = {"cover_pct": bool(np.isfinite(cover_mean)), "thickness_mm": bool(np.isfinite(thickness_mean))}
    cover_b = cover_mean if known["cover_pct"] else 0.0
    thickness_b = thickness_mean if known["thickness_mm"] else 0.0
    linear = error_budget(area, cover_b, thickness_b, config=config)
    out["budget_linear"] = linear
    out["budget_rss"] = error_budget(area, cover_b, thickness_b, combine="rss", config=config)
    out["estimable"] = known
    out["area_m2"] = {"mean": area, "sd": None, "uncertainty": linear["area_m2"]["uncertainty"]}
    out["cover_pct"] = {"mean": cover_mean, "sd": float(np.nanstd(cover, ddof=1)), "uncertainty": linear["cover_pct"]["uncertainty"]}
    out["thickness_mm"] = {"mean": thickness_mean, "sd": float(np.std(thickness, ddof=1)) if len(thickness) > 1 else None,
                           "uncertainty": linear["thickness_mm"]["uncertainty"]}
    out["mass_kg_m2"] = {"mean": mass_mean, "sd": float(np.nanstd(mass, ddof=1)),
                         "uncertainty": mass_mean * linear["mass_kg_m2"]["relative_pct"] / 100}
    out["mass_t"] = {"value": mass_mean * area / 1000.0, "uncertainty": mass_mean * area / 1000.0 * linear["total_t"]["relative_pct"] / 100}
    codes = np.concatenate([e["grid_codes"] for e in per_dive])
    out["cells"] = {"total": int(len(codes)), **{name: int((codes == code).sum()) for code, name in enumerate(CLASS_NAMES)},
                    "invalid": int((codes < 0).sum())}
    out["pings"] = {k: int(sum(e["ping_counts"].get(k, 0) for e in per_dive))
                    for k in ("total", "on_crust", "with_thickness", "unusable")}
    if samples is not None and samples.sizes["sample"] >= 2:
        out["samples_estimate"] = sample_estimate(samples.thickness_mm.values, cover_b, area, config=config)
    out.update(_from_the_data(out, per_dive, samples, config, confusion))
    has_mass = any(np.isfinite(e["mass_series"]).any() for e in per_dive)
    out["simulated_sampling"] = simulated_sampling([e["mass_series"] for e in per_dive],
                                                   repeats=config.simulated_sampling_repeats) if has_mass else []
    return out


def _from_the_data(out: dict[str, Any], per_dive: list[dict[str, Any]], samples: xr.Dataset | None, config: Config,
                   confusion: dict[str, Any] | None) -> dict[str, Any]:
    transects = [Transect(e["ping_x"], e["ping_y"], e["mass_series"], e["ping_thickness"], e.get("ping_sigma"))
                 for e in per_dive]
    arrays = None
    if samples is not None and samples.sizes["sample"]:
        arrays = {"sample_id": [str(v) for v in samples.sample_id.values], "x": samples.x.values,
                  "y": samples.y.values, "thickness_mm": samples.thickness_mm.values}
    extra = defensible_estimates(out, transects, confusion["confusion"] if confusion else None, arrays, config)
    if confusion:
        extra["cover_corrected"].update({k: v for k, v in confusion.items() if k != "confusion"})
    return extra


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
