"""Thickness, percentage cover and mass per unit area on the cell grid (thesis 3.4, method.md §4).

The window sums over J_i (valid cells whose centres lie within d_th of cell i)
are convolutions of cell grids with a disc, or with the cone 1 - d/d_th.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr
from scipy import ndimage

from ..config import Config
from ..errors import CrustflowError
from ..grid import cell_index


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
        # no measured cell near: unknown (skipped from the mass sums); eq. 3.16 sets such a crust cell to 0
        thickness[grid.crust & ~np.isfinite(thickness)] = np.nan if weights == "normalised" else 0.0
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


def fuse_cells(cells: xr.Dataset, pings: xr.Dataset | None, config: Config) -> tuple[CellGrid, dict[str, np.ndarray]]:
    """Rasterise classified cells (``ix``, ``iy``, ``class_code``) and ping thicknesses (``hit_x``, ``hit_y``,
    ``thickness_mm``) and fuse them (the same call serves a section with its halo and a whole dive)."""
    pix = piy = t = None
    if pings is not None and pings.sizes["ping"]:
        ok = np.isfinite(pings.hit_x.values)
        pix, piy = cell_index(pings.hit_x.values[ok], pings.hit_y.values[ok], config.cell_size_m)
        t = pings.thickness_mm.values[ok]
    halo = int(np.ceil(config.window_of_influence_m / config.cell_size_m))
    grid = rasterise(cells.ix.values, cells.iy.values, cells.class_code.values, pix, piy, t, halo=halo)
    return grid, fuse(grid, config)


def sample_grid(grid: CellGrid, maps: dict[str, np.ndarray], ix: np.ndarray, iy: np.ndarray) -> dict[str, np.ndarray]:
    """The fused values at cells (ix, iy) (NaN outside the grid)."""
    gi, gj = np.asarray(ix) - grid.i0, np.asarray(iy) - grid.j0
    inside = (gi >= 0) & (gi < grid.valid.shape[0]) & (gj >= 0) & (gj < grid.valid.shape[1])
    out = {}
    for name, values in maps.items():
        v = np.full(len(gi), np.nan)
        v[inside] = values[gi[inside], gj[inside]]
        out[name] = v
    return out


FUSED_ATTRS = {"thickness_mm": {"units": "mm", "long_name": "crust thickness (extrapolated, method §4)"},
               "cover_pct": {"units": "%", "long_name": "percentage cover within d_th (eq. 3.18)"},
               "mass_kg_m2": {"units": "kg m-2", "long_name": "mass per unit area within d_th (eq. 3.19)"}}


PING_VARS = ("hit_x", "hit_y", "hit_z", "footprint_class", "thickness_mm")


def fuse_section(cells: xr.Dataset, pings: xr.Dataset | None, own: xr.Dataset, own_pings: xr.Dataset | None,
                 config: Config) -> tuple[xr.Dataset, xr.Dataset]:
    """Fused cells of one section (``own``) and the moving window at each of its pings (``own_pings``).

    ``cells`` and ``pings`` hold those of every section within ``section_halo_m`` (at least d_th), so each
    window sees all of its cells and the values equal those of a fusion of the whole dive.
    """
    n_own_pings = 0 if own_pings is None else own_pings.sizes["ping"]
    if cells.sizes["cell"] == 0:
        values = {name: np.full(own.sizes["cell"], np.nan) for name in FUSED_ATTRS}
        window_values = {name: np.full(n_own_pings, np.nan) for name in FUSED_ATTRS}
    else:
        grid, maps = fuse_cells(cells, pings, config)
        values = sample_grid(grid, maps, own.ix.values, own.iy.values)
        window_values = {name: np.empty(0) for name in FUSED_ATTRS}
        if own_pings is not None:
            window_values = _sample_at_pings(grid, maps, own_pings, config)
    fused_cells = own.assign({name: ("cell", values[name], FUSED_ATTRS[name]) for name in FUSED_ATTRS})
    return fused_cells, _windows(own_pings, window_values)


def _sample_at_pings(grid: CellGrid, maps: dict[str, np.ndarray], pings: xr.Dataset, config: Config) -> dict[str, np.ndarray]:
    """The fused values at each ping's footprint cell (NaN for pings without a footprint)."""
    hx, hy = pings.hit_x.values, pings.hit_y.values
    ok = np.isfinite(hx)
    px, py = np.zeros(len(hx), np.int64), np.zeros(len(hx), np.int64)
    px[ok], py[ok] = cell_index(hx[ok], hy[ok], config.cell_size_m)
    return {name: np.where(ok, v, np.nan) for name, v in sample_grid(grid, maps, px, py).items()}


def _windows(pings: xr.Dataset | None, values: dict[str, np.ndarray]) -> xr.Dataset:
    """The window series: the pings' own fields (thickness renamed ``ping_thickness_mm``) and the fused values."""
    if pings is None:
        windows = xr.Dataset({name: ("ping", np.empty(0), FUSED_ATTRS[name]) for name in FUSED_ATTRS},
                             coords={"time": ("ping", np.empty(0))})
        for name in PING_VARS:
            windows[name if name != "thickness_mm" else "ping_thickness_mm"] = (
                "ping", np.empty(0, np.int8 if name == "footprint_class" else float))
        return windows
    windows = pings.rename({"thickness_mm": "ping_thickness_mm"}).assign(
        {name: ("ping", values[name], FUSED_ATTRS[name]) for name in FUSED_ATTRS})
    windows["ping_thickness_mm"].attrs = {"units": "mm", "long_name": "thickness measured by this ping"}
    return windows
