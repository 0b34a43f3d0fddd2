"""Footprints from the terrain, and the thickness of crust along a refracted beam (issue 14).

Where a ping's seafloor echo is too weak to time, its footprint is where the beam meets the seafloor
surface of the point cloud (the mean elevation of each 0.1 m cell), so every ping with a pose has a
footprint and the moving windows are centred at every ping, not only at those over crust.

The same surface gives the local seafloor normal, from which the crust thickness measured along the beam
becomes the thickness normal to the seafloor (Snell refraction at the seafloor), and the vertical column
that mass per horizontal square metre needs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels

FOOTPRINT_SOURCES = {"none": 0, "echo": 1, "terrain": 2}


@dataclass(frozen=True)
class Terrain:
    """Seafloor on a dense patch of the cell grid: ``z_m[i, j]`` is the elevation at cell (ix0 + i, iy0 + j)
    (gaps filled from the local planes), ``slope_x``/``slope_y`` the gradient of the least-squares plane of the
    cells within ``plane_cells`` of each cell (for normals; NaN where too few cells are known)."""

    ix0: int
    iy0: int
    cell_size_m: float
    z_m: np.ndarray
    slope_x: np.ndarray
    slope_y: np.ndarray


def terrain_from_points(x: np.ndarray, y: np.ndarray, z: np.ndarray, cell_size_m: float, *,
                        plane_cells: int = 1) -> Terrain | None:
    """Mean elevation per cell of a point cloud (the cells' elevations) and local plane gradients.

    The plane of each cell is fitted to the known cells of its (2 k + 1)^2 neighbourhood by least squares
    (box sums of the normal equations), so a swath edge does not bias it as a smoothing filter would.
    """
    from scipy import ndimage

    if len(x) == 0:
        return None
    x, y, z = (np.ascontiguousarray(v, np.float64) for v in (x, y, z))
    ix0, ix1, iy0, iy1 = _kernels.cell_bounds(x, y, cell_size_m)      # one pass each, not numpy's five (#18)
    shape = (int(ix1) - int(ix0) + 1, int(iy1) - int(iy0) + 1)
    count, total = np.zeros(shape, np.int64), np.zeros(shape)
    _kernels.cell_sums(x, y, z, cell_size_m, ix0, iy0, count, total)
    ix0, iy0 = int(ix0), int(iy0)
    known = count > 0
    mean = np.where(known, total / np.maximum(count, 1), 0.0)
    w = known.astype(float)
    gi, gj = np.meshgrid(np.arange(shape[0], dtype=float), np.arange(shape[1], dtype=float), indexing="ij")
    size = 2 * plane_cells + 1

    def box(values):
        return ndimage.uniform_filter(values, size, mode="constant") * size * size

    n, si, sj, sz = box(w), box(w * gi), box(w * gj), box(w * mean)
    sii, sjj, sij, siz, sjz = box(w * gi * gi), box(w * gj * gj), box(w * gi * gj), box(w * gi * mean), box(w * gj * mean)
    with np.errstate(invalid="ignore", divide="ignore"):
        # centred normal equations of z = a + b (i - i_bar) + c (j - j_bar)
        cii, cjj, cij = sii - si * si / n, sjj - sj * sj / n, sij - si * sj / n
        ciz, cjz = siz - si * sz / n, sjz - sj * sz / n
        det = cii * cjj - cij * cij
        ok = (n >= 5) & (det > 1e-9)
        b = np.where(ok, (ciz * cjj - cjz * cij) / det, np.nan)
        c = np.where(ok, (cjz * cii - ciz * cij) / det, np.nan)
        plane_z = sz / n + b * (gi - si / n) + c * (gj - sj / n)
    z_m = np.where(known, mean, np.where(ok, plane_z, np.nan))
    return Terrain(ix0, iy0, cell_size_m, z_m, b / cell_size_m, c / cell_size_m)


def _bilinear(grid: np.ndarray, terrain: Terrain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Surface value at (x, y), bilinear between cell centres (NaN outside the patch or in gaps)."""
    fx = x / terrain.cell_size_m - 0.5 - terrain.ix0
    fy = y / terrain.cell_size_m - 0.5 - terrain.iy0
    i, j = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
    u, v = fx - i, fy - j
    inside = (i >= 0) & (j >= 0) & (i < grid.shape[0] - 1) & (j < grid.shape[1] - 1)
    i, j = np.where(inside, i, 0), np.where(inside, j, 0)
    value = (grid[i, j] * (1 - u) * (1 - v) + grid[i + 1, j] * u * (1 - v) + grid[i, j + 1] * (1 - u) * v
             + grid[i + 1, j + 1] * u * v)
    return np.where(inside, value, np.nan)


def elevation(terrain: Terrain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return _bilinear(terrain.z_m, terrain, np.asarray(x, float), np.asarray(y, float))


def seafloor_normal(terrain: Terrain, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Unit upward normal (east, north, up) of the local plane at (x, y); NaN where the surface is unknown."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    zx, zy = _bilinear(terrain.slope_x, terrain, x, y), _bilinear(terrain.slope_y, terrain, x, y)
    up = np.stack([-zx, -zy, np.ones_like(zx)], -1)
    return up / np.linalg.norm(up, axis=-1, keepdims=True)


def beam_terrain_hit(probe_xyz: np.ndarray, beam_xyz: np.ndarray, terrain: Terrain, *, r_min_m: float = 0.3,
                     r_max_m: float = 4.0, step_m: float = 0.01) -> np.ndarray:
    """Where each beam (probe position and unit direction, both x east, y north, z up; (n, 3)) first goes below
    the terrain: (n, 3), NaN where it does not within ``r_max_m``. Marching every ``step_m``, then linear
    between the last step above and the first below."""
    n = len(probe_xyz)
    out = np.full((n, 3), np.nan)
    if n == 0:
        return out
    ranges = np.arange(r_min_m, r_max_m + step_m / 2, step_m)
    pts = probe_xyz[:, None, :] + ranges[None, :, None] * beam_xyz[:, None, :]          # (n, steps, 3)
    ground = elevation(terrain, pts[..., 0].ravel(), pts[..., 1].ravel()).reshape(n, len(ranges))
    height = pts[..., 2] - ground                                                         # > 0 above the seafloor
    below = np.nan_to_num(height, nan=1.0) <= 0
    has = below.any(axis=1)
    k = np.argmax(below, axis=1)
    ok = has & (k > 0)
    rows = np.flatnonzero(ok)
    k = k[rows]
    h0, h1 = height[rows, k - 1], height[rows, k]
    valid = np.isfinite(h0) & np.isfinite(h1)
    frac = np.where(valid, h0 / np.where(h0 - h1 == 0, 1.0, h0 - h1), 0.0)
    r = ranges[k - 1] + frac * step_m
    out[rows] = np.where(valid[:, None], probe_xyz[rows] + r[:, None] * beam_xyz[rows], np.nan)
    return out


def refracted_cosines(beam_xyz: np.ndarray, normal_xyz: np.ndarray, water_m_s: float, crust_m_s: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(cos of the incidence angle in water, cos of the refracted angle in crust) against the seafloor normal.

    Snell: sin(theta_c) = (v_crust / v_water) sin(theta_w). Beyond the critical angle (30.8 deg for 1500 and
    2932 m/s) no wave enters the crust: cos(theta_c) is NaN there.
    """
    cos_w = np.clip(np.abs(np.einsum("ij,ij->i", beam_xyz, normal_xyz)), 0.0, 1.0)
    sin_c = crust_m_s / water_m_s * np.sqrt(1.0 - cos_w ** 2)
    with np.errstate(invalid="ignore"):
        cos_c = np.where(sin_c < 1.0, np.sqrt(1.0 - np.minimum(sin_c, 1.0) ** 2), np.nan)
    return cos_w, cos_c


def normal_thickness(path_mm: np.ndarray, cos_refracted: np.ndarray) -> np.ndarray:
    """Thickness normal to the local seafloor from the one-way path length in crust (both mm).

    The beam crosses the crust at the refracted angle theta_c, so the path is T / cos(theta_c) and the
    two-way time 2 T / (v_crust cos theta_c); V_res (eq. 3.12) turns the time into the path.
    """
    return path_mm * cos_refracted


def vertical_column(thickness_normal_mm: np.ndarray, normal_xyz: np.ndarray) -> np.ndarray:
    """Vertical crust column over a horizontal square metre: T / cos(slope), slope from the seafloor normal."""
    return thickness_normal_mm / np.clip(normal_xyz[..., 2], 1e-3, 1.0)


def class_boundary(hit: np.ndarray, classes: np.ndarray, footprint_class, radius_m: float) -> np.ndarray:
    """Per ping: a crust footprint (class 0) with a nodule or sediment cell within ``radius_m`` of its hit point
    (eight points on that circle are classified); False elsewhere, and everywhere when ``radius_m`` is 0."""
    out = np.zeros(len(classes), bool)
    at = np.flatnonzero((classes == 0) & np.isfinite(hit[:, 0]))
    if radius_m <= 0 or len(at) == 0:
        return out
    for angle in np.arange(8) * np.pi / 4:
        other = footprint_class(hit[at, 0] + radius_m * np.cos(angle), hit[at, 1] + radius_m * np.sin(angle))
        out[at] |= np.asarray(other) > 0
    return out
