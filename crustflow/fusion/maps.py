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
from .quality import kept_picks, pick_weights, picking_sigma_mm, sigma_calibrated
from .sigma_map import fit_variogram, thickness_sigma_mm, variance_parts


@dataclass
class CellGrid:
    """Cells rasterised on their global grid: index (i, j) of the array is cell (i0 + i, j0 + j).

    A crust cell's measured values are the weighted means of the picks over it (weights from their
    quality, :mod:`crustflow.fusion.quality`); ``weight`` is the mean weight of those picks (so with equal
    weights every measured cell counts the same, as in eq. 3.16) and ``variance_mm2`` the picking variance
    of the cell's mean thickness."""

    i0: int
    j0: int
    valid: np.ndarray               # (nx, ny) bool
    crust: np.ndarray               # (nx, ny) bool
    measured_mm: np.ndarray         # (nx, ny) thickness normal to the seafloor of crust cells, NaN where none
    measured_column_mm: np.ndarray  # (nx, ny) vertical column of the same picks (mass per horizontal m2)
    weight: np.ndarray              # (nx, ny) the cell's weight in the extrapolation, 0 where none
    variance_mm2: np.ndarray        # (nx, ny) picking variance of measured_mm, NaN where unknown (its picks'
                                    # errors shared as ``picking_error_shared`` says, see :func:`rasterise`)
    slope_deg: np.ndarray | None = None   # (nx, ny) each cell's own slope (feature f1), NaN where unknown
    pings: np.ndarray | None = None         # (nx, ny) pings (with a footprint) over each crust cell, 0 elsewhere
    silent_pings: np.ndarray | None = None  # (nx, ny) those of them that gave fusion no thickness


def rasterise(ix, iy, class_code, ping_ix=None, ping_iy=None, ping_thickness_mm=None, *, halo: int = 0,
              ping_column_mm=None, ping_sigma_mm=None, ping_weight=None, cell_slope_deg=None,
              shared: float = 0.0) -> CellGrid:
    """Cells (class_code: -1 invalid, 0 crust, 1 nodules, 2 sediment; ``cell_slope_deg`` their own slope) and
    ping thicknesses onto one grid.

    ``ping_column_mm`` (default: the thickness, i.e. flat ground), ``ping_sigma_mm`` (picking sigma, default
    unknown) and ``ping_weight`` (default 1; 0 leaves a pick out) follow the thicknesses. The picks of one cell
    (within 0.14 m) correlate by ``shared`` (``Config.picking_error_shared``; 0: independent): the variance of
    their weighted mean is ``(1 - shared) sum(a^2 s^2) + shared (sum(a s))^2`` with ``a`` their normalised
    weights. Every ping over a crust cell is counted, and those that give no thickness here (none, or weight 0)
    as silent (the sigma map's silent-pings part)."""
    ix, iy, class_code = (np.asarray(v) for v in (ix, iy, class_code))
    if not (len(ix) == len(iy) == len(class_code)) or len(ix) == 0:
        raise CrustflowError("rasterise: need one ix, iy and class code per cell, and at least one cell")
    i0, j0 = int(ix.min()) - halo, int(iy.min()) - halo
    shape = (int(ix.max()) - i0 + 1 + halo, int(iy.max()) - j0 + 1 + halo)
    valid = np.zeros(shape, bool)
    crust = np.zeros(shape, bool)
    valid[ix - i0, iy - j0] = class_code >= 0
    crust[ix - i0, iy - j0] = class_code == 0
    slope = None
    if cell_slope_deg is not None:
        slope = np.full(shape, np.nan)
        slope[ix - i0, iy - j0] = np.asarray(cell_slope_deg, float)
    sums = {k: np.zeros(shape) for k in ("w", "wt", "wc", "w2s2", "ws", "n", "sigma_known")}
    counts = (None, None)
    if ping_thickness_mm is not None:
        t = np.asarray(ping_thickness_mm, float)
        column = t if ping_column_mm is None else np.asarray(ping_column_mm, float)
        sigma = np.full(len(t), np.nan) if ping_sigma_mm is None else np.asarray(ping_sigma_mm, float)
        w = np.ones(len(t)) if ping_weight is None else np.asarray(ping_weight, float)
        pi, pj = np.asarray(ping_ix) - i0, np.asarray(ping_iy) - j0
        on_grid = (pi >= 0) & (pi < shape[0]) & (pj >= 0) & (pj < shape[1])
        inside = np.isfinite(t) & np.isfinite(column) & (w > 0) & on_grid
        counts = _ping_counts(shape, crust, pi[on_grid], pj[on_grid], ~inside[on_grid])
        at = (pi[inside], pj[inside])
        w, t, column, sigma = w[inside], t[inside], column[inside], sigma[inside]
        for key, values in (("w", w), ("wt", w * t), ("wc", w * column), ("w2s2", (w * np.nan_to_num(sigma)) ** 2),
                            ("ws", w * np.nan_to_num(sigma)), ("n", np.ones(len(w))), ("sigma_known", np.isfinite(sigma))):
            np.add.at(sums[key], at, values)
    measured = (sums["w"] > 0) & crust
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = lambda key: np.where(measured, sums[key] / np.where(measured, sums["w"], 1.0), np.nan)  # noqa: E731
        variance = np.where(measured & (sums["sigma_known"] == sums["n"]),
                            ((1 - shared) * sums["w2s2"] + shared * sums["ws"] ** 2) / sums["w"] ** 2, np.nan)
        weight = np.where(measured, sums["w"] / np.maximum(sums["n"], 1), 0.0)
    return CellGrid(i0, j0, valid, crust, mean("wt"), mean("wc"), weight, variance, slope, *counts)


def _ping_counts(shape: tuple[int, int], crust: np.ndarray, pi: np.ndarray, pj: np.ndarray, silent: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per crust cell: the pings over it (grid indices pi, pj) and those of them that are ``silent``."""
    count, quiet = np.zeros(shape), np.zeros(shape)
    np.add.at(count, (pi, pj), 1.0)
    np.add.at(quiet, (pi, pj), silent.astype(float))
    return count * crust, quiet * crust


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


def _extrapolate(grid: CellGrid, values: np.ndarray, weights: str, disc: np.ndarray, cone: np.ndarray) -> np.ndarray:
    """A measured cell field (thickness or column) carried into every crust cell (eq. 3.16): normalised
    weights cone x the cells' quality weight (``weights = "normalised"``), or the cone over the count of
    measured cells (``"thesis"``, eq. 3.16 as printed, quality weights unused). NaN where no measured cell is
    near (eq. 3.16 as printed: 0). Its error is :mod:`crustflow.fusion.sigma_map`'s."""
    measured = np.isfinite(values)
    v = np.where(measured, values, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):   # 0 / 0 where no measured cell is near: NaN
        if weights == "normalised":
            w = np.where(measured, grid.weight, 0.0)
            out = _conv(w * v, cone) / _conv(w, cone)
        else:
            out = _conv(v, cone) / _conv(measured, disc)
        out = np.where(grid.crust, out, 0.0)
        unknown = grid.crust & ~np.isfinite(out)
        out[unknown] = np.nan if weights == "normalised" else 0.0
    return out


def thickness_error_parts(grid: CellGrid, thickness_mm: np.ndarray, config: Config, weights: str, disc: np.ndarray,
                          cone: np.ndarray, variogram_from: CellGrid | None = None) -> dict[str, np.ndarray]:
    """Per crust cell the variances (mm^2) of the fused thickness's picking, interpolation, sound-speed and
    silent-pings errors (:mod:`crustflow.fusion.sigma_map`), with the thickness variogram of the measured cells
    of ``variogram_from`` (default: of ``grid``)."""
    source = variogram_from or grid
    variogram = fit_variogram(source.measured_mm, source.variance_mm2, config)
    return variance_parts(grid.measured_mm, grid.variance_mm2, grid.weight, grid.crust, thickness_mm, config, weights,
                          disc, cone, variogram, grid.pings, grid.silent_pings)


def vertical_column(grid: CellGrid, thickness_mm: np.ndarray, weights: str, config: Config, disc: np.ndarray,
                    cone: np.ndarray) -> np.ndarray:
    """The vertical crust column (mm) of each cell, ``thickness / cos(slope)``: with ``column_from = "cells"``
    the extrapolated thickness over the cosine of the cell's own slope (f1, at most ``column_max_slope_deg``),
    so that a steep face no ping could measure (beyond the critical angle) still holds its crust; with
    ``"pings"`` (or a grid rasterised without slopes) the pings' own columns, extrapolated as the thickness is."""
    if config.column_from == "cells" and grid.slope_deg is not None:
        slope = np.clip(np.nan_to_num(grid.slope_deg, nan=0.0), 0.0, config.column_max_slope_deg)
        return thickness_mm / np.cos(np.radians(slope))
    return _extrapolate(grid, grid.measured_column_mm, weights, disc, cone)


def fuse(grid: CellGrid, config: Config | None = None, *, weights: str | None = None,
         variogram_from: CellGrid | None = None) -> dict[str, np.ndarray]:
    """Per cell: thickness_mm normal to the seafloor (crust cells; 0 elsewhere, NaN where no measured cell
    is near) with its 1 sigma error ``thickness_sigma_mm`` (the parts ``Config.thickness_sigma_parts`` names:
    picking, interpolation, the crust sound speed's spread and the silent pings' bias,
    :mod:`crustflow.fusion.sigma_map`), cover_pct and mass_kg_m2 (NaN outside valid cells), method.md §4.

    Mass per horizontal square metre is the density times the mean *vertical column* of the window
    (:func:`vertical_column`), not the thickness normal to the seafloor, which is cos(slope) smaller
    (2.2 % at 12 degrees).

    The sigma's interpolation part uses the thickness variogram of ``variogram_from``'s measured cells (default:
    ``grid``'s), so that grids cut differently from the same ground can share one (``fuse_section``)."""
    config = config or Config()
    weights = weights or config.fusion_weights
    if weights not in ("normalised", "thesis"):
        raise CrustflowError(f"weights must be 'normalised' or 'thesis', got {weights!r}")
    disc, cone = window_kernels(config.window_of_influence_m, config.cell_size_m)
    thickness = _extrapolate(grid, grid.measured_mm, weights, disc, cone)
    sigma = thickness_sigma_mm(thickness_error_parts(grid, thickness, config, weights, disc, cone, variogram_from),
                               config)
    column = vertical_column(grid, thickness, weights, config, disc, cone)
    with np.errstate(invalid="ignore", divide="ignore"):
        n_j = _conv(grid.valid, disc)
        n_crust = _conv(grid.crust, disc)
        cover = np.where(grid.valid, 100.0 * n_crust / n_j, np.nan)
        # eq. 3.19 is density x cover x the mean column of the window's crust; crust of unknown thickness (no pick
        # within d_th) takes the mean of the window's known crust, and a window none of whose crust is known has
        # no mass (NaN, not 0: counting only its known cells, sediment, read 0 kg/m2 on crust, session 10)
        known = grid.valid & grid.crust & np.isfinite(column)
        crust_column = _conv(np.where(known, column, 0.0) / 1000.0, disc) / _conv(known, disc)
        mass = np.where(n_crust > 0, config.density_kg_m3 * n_crust / n_j * crust_column, 0.0)
        mass = np.where(grid.valid, mass, np.nan)
    return {"thickness_mm": np.where(grid.valid, thickness, np.nan), "cover_pct": cover, "mass_kg_m2": mass,
            "thickness_sigma_mm": np.where(grid.valid, sigma, np.nan)}


def coarse(values: np.ndarray, factor: int) -> np.ndarray:
    """Mean of the finite fine values in each factor x factor block (the 0.5 m maps)."""
    from skimage.measure import block_reduce

    with np.errstate(invalid="ignore"):
        return block_reduce(values, (factor, factor), func=np.nanmean, cval=np.nan)


def ping_picks(pings: xr.Dataset, config: Config) -> dict[str, np.ndarray]:
    """Per ping: its picking sigma from its quality, whether that sigma is calibrated, and its weight in fusion
    (0: left out, or no thickness)."""
    relative = pings.quality_relative.values if "quality_relative" in pings else None
    sigma = picking_sigma_mm(pings.quality.values, pings.thickness_mm.values, config, relative)
    kept = kept_picks(pings.quality.values, pings.thickness_mm.values, config)
    return {"sigma_mm": sigma, "weight": np.where(kept, pick_weights(sigma, config), 0.0),
            "calibrated": sigma_calibrated(pings.quality.values, pings.thickness_mm.values, config, relative)}


def fuse_cells(cells: xr.Dataset, pings: xr.Dataset | None, config: Config,
               variogram_from: CellGrid | None = None) -> tuple[CellGrid, dict[str, np.ndarray]]:
    """Rasterise classified cells (``ix``, ``iy``, ``class_code``) and ping thicknesses (``hit_x``, ``hit_y``,
    ``thickness_mm``, ``column_mm``, ``quality``) and fuse them (the same call serves a section with its halo
    and a whole dive; ``variogram_from`` as :func:`fuse`)."""
    kwargs = {}
    pix = piy = None
    if pings is not None and pings.sizes["ping"]:
        missing = [v for v in ("hit_x", "hit_y", "thickness_mm", "column_mm", "quality") if v not in pings]
        if missing:
            raise CrustflowError(f"fuse_cells: the pings lack {missing} (written by the acoustic stage since #14)")
        ok = np.isfinite(pings.hit_x.values)
        pix, piy = cell_index(pings.hit_x.values[ok], pings.hit_y.values[ok], config.cell_size_m)
        picks = ping_picks(pings, config)
        kwargs = {"ping_thickness_mm": pings.thickness_mm.values[ok], "ping_column_mm": pings.column_mm.values[ok],
                  "ping_sigma_mm": picks["sigma_mm"][ok], "ping_weight": picks["weight"][ok]}
    halo = int(np.ceil(config.window_of_influence_m / config.cell_size_m))
    if config.column_from == "cells" and "slope_deg" not in cells:
        raise CrustflowError("fuse_cells: column_from = 'cells' needs the cells' slope_deg (feature f1)")
    slope = cells.slope_deg.values if "slope_deg" in cells else None
    grid = rasterise(cells.ix.values, cells.iy.values, cells.class_code.values, pix, piy, halo=halo,
                     cell_slope_deg=slope, shared=config.picking_error_shared, **kwargs)
    return grid, fuse(grid, config, variogram_from=variogram_from)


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


FUSED_ATTRS = {"thickness_mm": {"units": "mm", "long_name": "crust thickness normal to the seafloor (extrapolated, "
                                                 "method §4)"},
               "cover_pct": {"units": "%", "long_name": "percentage cover within d_th (eq. 3.18)"},
               "mass_kg_m2": {"units": "kg m-2", "long_name": "mass per horizontal m2 within d_th (eq. 3.19, from the "
                                                               "vertical column)"},
               "thickness_sigma_mm": {"units": "mm", "long_name": "1 sigma error of thickness_mm against the true "
                                                                  "thickness: picking (the picks' quality), interpolation "
                                                                  "(the thickness variogram), the crust sound speed's "
                                                                  "spread and the silent pings' bias, as "
                                                                  "Config.thickness_sigma_parts says"}}
MAP_NAMES = ("thickness_mm", "cover_pct", "mass_kg_m2", "thickness_sigma_mm")   # fused values averaged onto the 0.5 m maps
CRUST_ONLY = ("thickness_mm", "thickness_sigma_mm")   # map cells average these over their crust cells only


CELL_VARS = ("class_code", "slope_deg")     # what fusion reads of the visual stage's cells
PING_VARS = ("hit_x", "hit_y", "hit_z", "footprint_class", "thickness_mm", "column_mm", "quality", "quality_relative")
WINDOW_FLAGS = ("dropped",)        # what the windows carry of their own pings' flags besides (the summary's area)


def fuse_section(cells: xr.Dataset | None, pings: xr.Dataset | None, own: xr.Dataset, own_pings: xr.Dataset | None,
                 config: Config, fused: tuple[CellGrid, dict[str, np.ndarray]] | None = None,
                 variogram_from: CellGrid | None = None) -> tuple[xr.Dataset, xr.Dataset]:
    """Fused cells of one section (``own``) and the moving window at each of its pings (``own_pings``).

    ``cells`` and ``pings`` hold those of every section within ``section_halo_m`` (at least d_th), so each
    window sees all of its cells and the values equal those of a fusion of the whole dive (all but
    ``thickness_sigma_mm``, whose variogram is fitted on the cells given). ``fused``, the
    grid and maps of :func:`fuse_cells` already computed over cells that hold the same within 2 d_th of the
    section's (shared by the sections of a batch, ``crustflow.stages.fusion``), is sampled instead; else the
    cells are fused with the thickness variogram of ``variogram_from`` (the batch's grid) when given.
    """
    n_own_pings = 0 if own_pings is None else own_pings.sizes["ping"]
    if fused is None and cells.sizes["cell"] == 0:
        values = {name: np.full(own.sizes["cell"], np.nan) for name in FUSED_ATTRS}
        window_values = {name: np.full(n_own_pings, np.nan) for name in FUSED_ATTRS}
    else:
        grid, maps = fused or fuse_cells(cells, pings, config, variogram_from)
        values = sample_grid(grid, maps, own.ix.values, own.iy.values)
        window_values = {name: np.empty(0) for name in FUSED_ATTRS}
        if own_pings is not None:
            window_values = _sample_at_pings(grid, maps, own_pings, config)
    fused_cells = own.assign({name: ("cell", values[name], FUSED_ATTRS[name]) for name in FUSED_ATTRS})
    return fused_cells, _windows(own_pings, window_values, config)


def _sample_at_pings(grid: CellGrid, maps: dict[str, np.ndarray], pings: xr.Dataset, config: Config) -> dict[str, np.ndarray]:
    """The fused values at each ping's footprint cell (NaN for pings without a footprint)."""
    hx, hy = pings.hit_x.values, pings.hit_y.values
    ok = np.isfinite(hx)
    px, py = np.zeros(len(hx), np.int64), np.zeros(len(hx), np.int64)
    px[ok], py[ok] = cell_index(hx[ok], hy[ok], config.cell_size_m)
    return {name: np.where(ok, v, np.nan) for name, v in sample_grid(grid, maps, px, py).items()}


PING_RENAMES = {"thickness_mm": "ping_thickness_mm", "column_mm": "ping_column_mm"}
PICK_ATTRS = {"ping_sigma_mm": {"units": "mm", "long_name": "1 sigma picking error of this ping's thickness (from "
                                                            "its quality)"},
              "ping_weight": {"long_name": "relative weight of this ping's pick in fusion (0: not used)"},
              "ping_sigma_calibrated": {"long_name": "1: ping_sigma_mm is calibrated on simulator truth; 0: not (a weak "
                                                     "pick under quality_relative_min of its frame's median, whose "
                                                     "error varies 2-4x between dives; another picker; no thickness)"}}


def _windows(pings: xr.Dataset | None, values: dict[str, np.ndarray], config: Config) -> xr.Dataset:
    """The window series: the pings' own fields (``ping_thickness_mm``, ``ping_column_mm``, ``quality``), their
    picking sigma (and whether it is calibrated) and weight in fusion, and the fused values."""
    if pings is None:
        windows = xr.Dataset({name: ("ping", np.empty(0, np.int8 if name == "ping_sigma_calibrated" else float), attrs)
                              for name, attrs in {**FUSED_ATTRS, **PICK_ATTRS}.items()}, coords={"time": ("ping", np.empty(0))})
        for name in PING_VARS:
            windows[PING_RENAMES.get(name, name)] = ("ping", np.empty(0, np.int8 if name == "footprint_class" else float))
        for name in WINDOW_FLAGS:
            windows[name] = ("ping", np.empty(0, bool))
        return windows
    picks = ping_picks(pings, config)
    own = {PING_RENAMES.get(name, name): pings.variables[name] for name in pings.data_vars}
    own["ping_thickness_mm"] = own["ping_thickness_mm"].copy(deep=False)
    own["ping_thickness_mm"].attrs = {"units": "mm", "long_name": "thickness normal to the seafloor measured by this ping"}
    # one Dataset built from the pings' variables and the new ones: each assign merges the whole Dataset (#18)
    return xr.Dataset(
        {**own, **{name: ("ping", values[name], FUSED_ATTRS[name]) for name in FUSED_ATTRS},
         "ping_sigma_mm": ("ping", picks["sigma_mm"], PICK_ATTRS["ping_sigma_mm"]),
         "ping_weight": ("ping", picks["weight"], PICK_ATTRS["ping_weight"]),
         "ping_sigma_calibrated": ("ping", picks["calibrated"].astype(np.int8), PICK_ATTRS["ping_sigma_calibrated"])},
        coords={PING_RENAMES.get(name, name): pings.variables[name] for name in pings.coords}, attrs=pings.attrs)
