"""Change of support: from the dives' fused 0.5 m maps to data on the block grid, and the block grid itself.

The rule (README, "Block estimate"): a block cell of ``cell_m`` (5 m by default, aligned to multiples of
``cell_m``) becomes a datum when the surveyed 0.5 m map cells inside it cover at least
``block_min_support_pct`` of its area. Its value is the plain mean of those 0.5 m cells' cover and mass per
unit area, and the mean thickness of their crust weighted by their crust cells (the 0.5 m maps' own rule),
and it stands for the mean of the whole block cell, placed at the cell centre. Where two dives map the same
0.5 m cell, their values are averaged first. A transect 1.5 m wide covers about a third of a 5 m cell, so a
datum is the mean of a strip, not of the whole cell: its variance is somewhat larger than that of true
cell means, which makes the fitted sill, and the spread of the simulations, slightly conservative.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import xarray as xr

from ..errors import CrustflowError

VARIABLES = ("mass_kg_m2", "cover_pct", "thickness_mm")


@dataclass(frozen=True)
class BlockGrid:
    """A regular grid of block cells: centres ``x`` (nx,), ``y`` (ny,) and the share of each cell inside the
    polygon ``fraction`` (nx, ny), 0 outside."""

    x: np.ndarray
    y: np.ndarray
    cell_m: float
    fraction: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.x), len(self.y)

    @property
    def inside(self) -> np.ndarray:
        return self.fraction > 0

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid indices of the cells holding positions (may fall outside the grid)."""
        i = np.floor((np.asarray(x) - self.x[0]) / self.cell_m + 0.5).astype(np.int64)
        j = np.floor((np.asarray(y) - self.y[0]) / self.cell_m + 0.5).astype(np.int64)
        return i, j


@dataclass(frozen=True)
class BlockData:
    """One datum per supported block cell: centre, values of :data:`VARIABLES` (NaN thickness where the
    surveyed part holds no crust), the share surveyed, and the dive that mapped most of it (its group)."""

    x: np.ndarray
    y: np.ndarray
    values: dict[str, np.ndarray]
    support_pct: np.ndarray
    group: np.ndarray

    def __len__(self) -> int:
        return len(self.x)

    def subset(self, keep: np.ndarray) -> "BlockData":
        return BlockData(self.x[keep], self.y[keep], {k: v[keep] for k, v in self.values.items()},
                         self.support_pct[keep], self.group[keep])


def polygon_fraction(rings: list[np.ndarray], x: np.ndarray, y: np.ndarray, cell_m: float, *,
                     sub: int = 8) -> np.ndarray:
    """(nx, ny) share of each cell (centres ``x``, ``y``) inside the polygon (outer ring, then holes), from
    ``sub`` x ``sub`` sub-points per cell."""
    from matplotlib.path import Path as MplPath

    offsets = (np.arange(sub) + 0.5) / sub - 0.5
    sx = (x[:, None] + offsets[None, :] * cell_m).ravel()
    sy = (y[:, None] + offsets[None, :] * cell_m).ravel()
    px, py = np.meshgrid(sx, sy, indexing="ij")
    points = np.column_stack([px.ravel(), py.ravel()])
    inside = MplPath(rings[0]).contains_points(points)
    for hole in rings[1:]:
        inside &= ~MplPath(hole).contains_points(points)
    inside = inside.reshape(len(x), sub, len(y), sub)
    return inside.mean(axis=(1, 3))


def block_grid(rings: list[np.ndarray], cell_m: float, *, extra_xy: np.ndarray | None = None) -> BlockGrid:
    """The block grid over the polygon's bounding box (and over ``extra_xy``, (n, 2) positions that must lie
    on it too, e.g. the data), cells aligned to multiples of ``cell_m``."""
    xy = np.vstack([rings[0]] + ([extra_xy] if extra_xy is not None and len(extra_xy) else []))
    i0, j0 = np.floor(xy.min(axis=0) / cell_m).astype(int)
    i1, j1 = np.floor(xy.max(axis=0) / cell_m).astype(int)
    x = (np.arange(i0, i1 + 1) + 0.5) * cell_m
    y = (np.arange(j0, j1 + 1) + 0.5) * cell_m
    return BlockGrid(x, y, cell_m, polygon_fraction(rings, x, y, cell_m))


def _map_cells(maps: Mapping[str, xr.Dataset]) -> dict[str, np.ndarray]:
    """Every surveyed 0.5 m cell of every dive as flat columns (dive index in ``group``)."""
    columns: dict[str, list[np.ndarray]] = {k: [] for k in ("x", "y", "group", "crust_cells", *VARIABLES)}
    for g, (dive, ds) in enumerate(maps.items()):
        missing = [v for v in (*VARIABLES, "crust_cells") if v not in ds]
        if missing:
            raise CrustflowError(f"maps of dive {dive!r}: missing variables {missing}; expected the 0.5 m maps of "
                                 f"`crustflow process`")
        mass = ds.mass_kg_m2.transpose("x", "y").values
        ok = np.isfinite(mass)
        gx, gy = np.meshgrid(ds.x.values, ds.y.values, indexing="ij")
        columns["x"].append(gx[ok])
        columns["y"].append(gy[ok])
        columns["group"].append(np.full(int(ok.sum()), g))
        for name in (*VARIABLES, "crust_cells"):
            columns[name].append(ds[name].transpose("x", "y").values[ok].astype(float))
    return {k: np.concatenate(v) if v else np.empty(0) for k, v in columns.items()}


def _merge_crossings(cells: dict[str, np.ndarray], map_cell_m: float) -> dict[str, np.ndarray]:
    """One row per 0.5 m cell: where dives cross, the mean of their values (thickness weighted by crust cells)."""
    i = np.floor(cells["x"] / map_cell_m).astype(np.int64)
    j = np.floor(cells["y"] / map_cell_m).astype(np.int64)
    keys, first, inverse = np.unique(np.stack([i, j], 1), axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    count = np.bincount(inverse)
    out = {"x": cells["x"][first], "y": cells["y"][first], "group": cells["group"][first]}
    for name in ("mass_kg_m2", "cover_pct", "crust_cells"):
        out[name] = np.bincount(inverse, weights=np.nan_to_num(cells[name])) / count
    weight = np.where(np.isfinite(cells["thickness_mm"]), cells["crust_cells"], 0.0)
    crust = np.bincount(inverse, weights=weight)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["thickness_mm"] = np.where(crust > 0, np.bincount(inverse, weights=weight * np.nan_to_num(
            cells["thickness_mm"])) / crust, np.nan)
    return out


def upscale_maps(maps: Mapping[str, xr.Dataset], cell_m: float, *, map_cell_m: float = 0.5,
                 min_support_pct: float = 10.0) -> BlockData:
    """The block data from the dives' 0.5 m maps by the rule of this module's docstring."""
    factor = cell_m / map_cell_m
    if abs(factor - round(factor)) > 1e-9 or factor < 1:
        raise CrustflowError(f"block cell {cell_m} m: expected a whole multiple of the {map_cell_m} m map cell")
    cells = _merge_crossings(_map_cells(maps), map_cell_m)
    if not len(cells["x"]):
        return BlockData(np.empty(0), np.empty(0), {v: np.empty(0) for v in VARIABLES}, np.empty(0),
                         np.empty(0, np.int64))
    bi = np.floor(cells["x"] / cell_m).astype(np.int64)
    bj = np.floor(cells["y"] / cell_m).astype(np.int64)
    keys, first, inverse = np.unique(np.stack([bi, bj], 1), axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    count = np.bincount(inverse).astype(float)
    support_pct = 100.0 * count * map_cell_m ** 2 / cell_m ** 2
    values = {name: np.bincount(inverse, weights=cells[name]) / count for name in ("mass_kg_m2", "cover_pct")}
    weight = np.where(np.isfinite(cells["thickness_mm"]), cells["crust_cells"], 0.0)
    crust = np.bincount(inverse, weights=weight)
    with np.errstate(invalid="ignore", divide="ignore"):
        values["thickness_mm"] = np.where(crust > 0, np.bincount(
            inverse, weights=weight * np.nan_to_num(cells["thickness_mm"])) / crust, np.nan)
    n_groups = int(cells["group"].max()) + 1
    per_group = np.zeros((len(keys), n_groups))
    np.add.at(per_group, (inverse, cells["group"].astype(np.int64)), 1)
    data = BlockData((keys[:, 0] + 0.5) * cell_m, (keys[:, 1] + 0.5) * cell_m, values, support_pct,
                     per_group.argmax(axis=1))
    return data.subset(support_pct >= min_support_pct)
