"""Thickness, percentage cover and mass per unit area on the cell grid (thesis 3.4, method.md §4).

The window sums over J_i (valid cells whose centres lie within d_th of cell i)
are convolutions of cell grids with a disc, or with the cone 1 - d/d_th.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..config import Config
from ..errors import CrustflowError


@dataclass
class CellGrid:
    """Cells rasterised on their global grid: index (i, j) of the array is cell (i0 + i, j0 + j)."""

    i0: int
    j0: int
    valid: np.ndarray          # (nx, ny) bool
    crust: np.ndarray          # (nx, ny) bool
    measured_mm: np.ndarray    # (nx, ny) mean ping thickness of crust cells, NaN where none


def rasterise(ix, iy, class_code, ping_ix=None, ping_iy=None, ping_thickness_mm=None, *, halo: int = 0) -> CellGrid:
    """Cells (class_code: -1 invalid, 0 crust, 1 nodules, 2 sediment) and ping thicknesses onto one grid."""
    ix, iy, class_code = (np.asarray(v) for v in (ix, iy, class_code))
    if not (len(ix) == len(iy) == len(class_code)) or len(ix) == 0:
        raise CrustflowError("rasterise: need one ix, iy and class code per cell, and at least one cell")
    i0, j0 = int(ix.min()) - halo, int(iy.min()) - halo
    shape = (int(ix.max()) - i0 + 1 + halo, int(iy.max()) - j0 + 1 + halo)
    valid = np.zeros(shape, bool)
    crust = np.zeros(shape, bool)
    valid[ix - i0, iy - j0] = class_code >= 0
    crust[ix - i0, iy - j0] = class_code == 0
    total = np.zeros(shape)
    count = np.zeros(shape)
    if ping_thickness_mm is not None:
        t = np.asarray(ping_thickness_mm, float)
        pi, pj = np.asarray(ping_ix) - i0, np.asarray(ping_iy) - j0
        inside = np.isfinite(t) & (pi >= 0) & (pi < shape[0]) & (pj >= 0) & (pj < shape[1])
        np.add.at(total, (pi[inside], pj[inside]), t[inside])
        np.add.at(count, (pi[inside], pj[inside]), 1)
    measured = np.where((count > 0) & crust, total / np.maximum(count, 1), np.nan)
    return CellGrid(i0, j0, valid, crust, measured)


def window_kernels(d_th_m: float, cell_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Disc (centres within d_th) and cone (1 - d/d_th) over cell offsets."""
    r = int(np.floor(d_th_m / cell_size_m))
    offsets = np.arange(-r, r + 1) * cell_size_m
    d = np.hypot(offsets[:, None], offsets[None, :])
    disc = (d <= d_th_m + 1e-9).astype(float)
    cone = np.clip(1.0 - d / d_th_m, 0.0, None) * disc
    return disc, cone


def _conv(values: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    return ndimage.convolve(values.astype(float), kernel, mode="constant", cval=0.0)


def fuse(grid: CellGrid, config: Config | None = None, *, weights: str | None = None) -> dict[str, np.ndarray]:
    """Per cell: thickness_mm (crust cells; 0 elsewhere, NaN where no measured cell is near), cover_pct and
    mass_kg_m2 (NaN outside valid cells), method.md §4."""
    config = config or Config()
    weights = weights or config.fusion_weights
    disc, cone = window_kernels(config.window_of_influence_m, config.cell_size_m)
    measured = np.isfinite(grid.measured_mm)
    t_meas = np.where(measured, grid.measured_mm, 0.0)
    if weights not in ("normalised", "thesis"):
        raise CrustflowError(f"weights must be 'normalised' or 'thesis', got {weights!r}")
    with np.errstate(invalid="ignore", divide="ignore"):     # 0 / 0 where no measured cell is near: NaN
        if weights == "normalised":
            thickness = _conv(t_meas, cone) / _conv(measured, cone)
        else:                                        # eq. 3.16 as printed: the weighted sum over the count
            thickness = _conv(t_meas, cone) / _conv(measured, disc)
        thickness = np.where(grid.crust, thickness, 0.0)
        thickness[grid.crust & ~np.isfinite(thickness)] = np.nan
        n_j = _conv(grid.valid, disc)
        cover = np.where(grid.valid, 100.0 * _conv(grid.crust, disc) / n_j, np.nan)
        known = grid.valid & np.isfinite(thickness)    # unknown crust is skipped from both sums
        t_known = np.where(known, thickness, 0.0) / 1000.0
        mass = np.where(grid.valid, config.density_kg_m3 * _conv(t_known, disc) / _conv(known, disc), np.nan)
    return {"thickness_mm": np.where(grid.valid, thickness, np.nan), "cover_pct": cover, "mass_kg_m2": mass}


def coarse(values: np.ndarray, factor: int) -> np.ndarray:
    """Mean of the finite fine values in each factor x factor block (the 0.5 m maps)."""
    from skimage.measure import block_reduce

    with np.errstate(invalid="ignore"):
        return block_reduce(values, (factor, factor), func=np.nanmean, cval=np.nan)
