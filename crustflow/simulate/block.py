"""A survey block: parallel AUV transects across it, its polygon, and its ground truth (issue #19).

``simulate_cruise(..., block=BlockPlan(transects=4, spacing_m=20))`` flies dive k along the k-th of
``transects`` parallel lines ``spacing_m`` apart, centred on the scene origin, and writes beside the truth
of the dives ``block.geojson`` (the block: the transects' rectangle widened by half a spacing on each side),
``block_truth.nc`` (the true 0.5 m maps inside it) and ``block_truth.json`` (its true tonnes).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..io.polygon import polygon_geojson
from . import _kernels as K
from .scene import Scene
from .vehicle import NAV_RATE_HZ, Track, _smooth_noise

AUV_SPEED_M_S = 0.10


@dataclass(frozen=True)
class BlockPlan:
    """``transects`` parallel lines ``spacing_m`` apart at ``angle_deg`` (east of north), centred on the origin."""

    transects: int = 4
    spacing_m: float = 20.0
    angle_deg: float = 150.0             # across the scene's crust ridge (which runs 60° east of north)

    def offsets_m(self) -> np.ndarray:
        return (np.arange(self.transects) - (self.transects - 1) / 2) * self.spacing_m

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        a = np.radians(self.angle_deg)
        along = np.array([np.sin(a), np.cos(a)])           # (east, north)
        return along, np.array([along[1], -along[0]])

    def polygon(self, scene: Scene, length_m: float) -> list[np.ndarray]:
        """The block: along the transects' length, across their span plus half a spacing each side."""
        along, across = self.axes()
        half_w = self.offsets_m().max() + self.spacing_m / 2
        corners = [(-length_m / 2, -half_w), (length_m / 2, -half_w), (length_m / 2, half_w), (-length_m / 2, half_w)]
        ring = np.array([[scene.origin_x + a * along[0] + c * across[0], scene.origin_y + a * along[1] + c * across[1]]
                         for a, c in corners + corners[:1]])
        return [ring]


def transect_length_m(minutes: float) -> float:
    return AUV_SPEED_M_S * (int(round(minutes * 60 * NAV_RATE_HZ)) - 1) / NAV_RATE_HZ


def block_track(scene: Scene, plan: BlockPlan, index: int, minutes: float, start_time: float,
                rng: np.random.Generator, *, drift_m_per_h: float = 0.0) -> Track:
    """An AUV transect along line ``index`` of the plan (alternating direction), attitude and terrain following
    as in :func:`crustflow.simulate.vehicle.plan_track`."""
    n = int(round(minutes * 60 * NAV_RATE_HZ))
    t = np.arange(n) / NAV_RATE_HZ
    length = AUV_SPEED_M_S * t[-1] if n > 1 else 0.0
    along = (AUV_SPEED_M_S * t - length / 2) * (1 if index % 2 == 0 else -1) + _smooth_noise(rng, t, 0.02, (5.0, 11.0))
    lateral = plan.offsets_m()[index % plan.transects] + _smooth_noise(rng, t, 0.15, (30.0, 90.0))
    a_dir, c_dir = plan.axes()
    x = scene.origin_x + along * a_dir[0] + lateral * c_dir[0]
    y = scene.origin_y + along * a_dir[1] + lateral * c_dir[1]
    heading = np.mod(np.degrees(np.arctan2(np.gradient(x), np.gradient(y))) + _smooth_noise(rng, t, 2.0), 360.0)
    roll = _smooth_noise(rng, t, 1.2, (4.0, 9.0, 23.0))
    pitch = _smooth_noise(rng, t, 1.5, (5.0, 13.0, 29.0))
    floor = scene.elevation(x, y, large=True)
    window = int(3 * NAV_RATE_HZ)
    floor_smooth = np.convolve(np.pad(floor, window, mode="edge"), np.ones(window) / window, mode="same")[window:-window]
    depth = -(floor_smooth + 1.5 + _smooth_noise(rng, t, 0.12, (25.0, 61.0)) + _smooth_noise(rng, t, 0.03, (3.0,)))
    altitude = -depth - scene.elevation(x, y) + rng.normal(0, 0.005, n)
    drift_dir = rng.uniform(0, 2 * np.pi)
    drift = drift_m_per_h * t / 3600.0
    return Track(start_time + t, x, y, depth, roll, pitch, heading, altitude,
                 x + drift * np.sin(drift_dir), y + drift * np.cos(drift_dir))


def truth_maps(scene: Scene, x0: float, y0: float, nx: int, ny: int, *, density_kg_m3: float = 1920.0,
               map_cell_m: float = 0.5, cell_m: float = 0.1, keep=None) -> dict[str, np.ndarray]:
    """True 0.5 m maps of the (nx, ny) map cells from (x0, y0) (lower-left corner, multiples of the map cell):
    cover (% of crust 0.1 m cells), thickness (mean over crust cells, mm), mass per unit area
    (density x thickness x crust, mean, kg/m²), crust cells and counted cells, like the fused maps; ``keep(x, y)`` masks
    the 0.1 m cells that count (e.g. inside the polygon; NaN map cells where none does)."""
    f = int(round(map_cell_m / cell_m))
    out = {k: np.full((nx, ny), np.nan) for k in ("cover_pct", "thickness_mm", "mass_kg_m2")}
    out["crust_cells"] = np.zeros((nx, ny))
    out["cells"] = np.zeros((nx, ny))
    rows = max(1, 2_000_000 // (ny * f * f))
    for i0 in range(0, nx, rows):
        i1 = min(nx, i0 + rows)
        cx = x0 + (np.arange((i1 - i0) * f) + 0.5) * cell_m + i0 * map_cell_m
        cy = y0 + (np.arange(ny * f) + 0.5) * cell_m
        gx, gy = np.meshgrid(cx, cy, indexing="ij")
        cls, thickness, _ = scene.truth(gx.ravel(), gy.ravel())
        crust = (cls == K.CRUST).reshape(gx.shape)
        mass = np.where(crust, density_kg_m3 * thickness.reshape(gx.shape), 0.0)
        valid = np.ones_like(crust) if keep is None else keep(gx, gy)

        def block_sum(a):
            return a.reshape(i1 - i0, f, ny, f).sum(axis=(1, 3))

        n = block_sum(valid.astype(float))
        nc = block_sum((crust & valid).astype(float))
        with np.errstate(invalid="ignore", divide="ignore"):
            out["cover_pct"][i0:i1] = np.where(n > 0, 100 * nc / n, np.nan)
            out["mass_kg_m2"][i0:i1] = np.where(n > 0, block_sum(np.where(valid, mass, 0.0)) / n, np.nan)
            out["thickness_mm"][i0:i1] = np.where(
                nc > 0, block_sum(np.where(crust & valid, thickness.reshape(gx.shape) * 1000, 0.0)) / nc, np.nan)
        out["crust_cells"][i0:i1] = nc
        out["cells"][i0:i1] = n
    return out


def block_truth(scene: Scene, rings: list[np.ndarray], *, density_kg_m3: float = 1920.0,
                map_cell_m: float = 0.5) -> tuple[dict[str, np.ndarray], dict]:
    """The true 0.5 m maps over the polygon's bounding box (0.1 m cells counted where their centre is inside)
    and the true tonnes: the sum over the 0.1 m cells inside of density x thickness over crust x 0.01 m²."""
    from matplotlib.path import Path as MplPath

    outer = MplPath(rings[0])

    def inside(gx, gy):
        return outer.contains_points(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)

    lo = np.floor(rings[0].min(axis=0) / map_cell_m) * map_cell_m
    hi = np.ceil(rings[0].max(axis=0) / map_cell_m) * map_cell_m
    nx, ny = np.round((hi - lo) / map_cell_m).astype(int)
    maps = truth_maps(scene, lo[0], lo[1], nx, ny, density_kg_m3=density_kg_m3, map_cell_m=map_cell_m, keep=inside)
    maps["x"] = lo[0] + (np.arange(nx) + 0.5) * map_cell_m
    maps["y"] = lo[1] + (np.arange(ny) + 0.5) * map_cell_m
    # each 0.5 m map cell's mean over its inside 0.1 m cells, times their count: the true sum over the polygon
    counts = np.where(np.isfinite(maps["mass_kg_m2"]), 1, 0)
    weight = maps["cells"]
    total_kg = float(np.nansum(maps["mass_kg_m2"] * weight * 0.01))
    area = float(weight.sum() * 0.01)
    facts = {"total_t": total_kg / 1000.0, "area_m2": area, "mass_kg_m2_mean": total_kg / area,
             "cover_pct_mean": float(np.nansum(maps["cover_pct"] * weight) / weight.sum()),
             "density_kg_m3": density_kg_m3, "map_cells": int(counts.sum())}
    return maps, facts


def write_block_truth(truth_dir: Path, scene: Scene, plan: BlockPlan, minutes: float, *,
                      density_kg_m3: float = 1920.0) -> dict:
    """``block.geojson``, ``block_truth.nc`` (0.5 m maps, dims x, y) and ``block_truth.json`` in ``truth_dir``."""
    import h5netcdf

    rings = plan.polygon(scene, transect_length_m(minutes))
    (truth_dir / "block.geojson").write_text(json.dumps(polygon_geojson(rings)))
    maps, facts = block_truth(scene, rings, density_kg_m3=density_kg_m3)
    with h5netcdf.File(truth_dir / "block_truth.nc", "w") as nc:
        nc.dimensions = {"x": len(maps["x"]), "y": len(maps["y"])}
        for name in ("x", "y"):
            nc.create_variable(name, (name,), data=maps[name])
        for name in ("cover_pct", "thickness_mm", "mass_kg_m2", "crust_cells", "cells"):
            nc.create_variable(name, ("x", "y"), data=maps[name].astype(np.float32))
    facts = {**facts, "plan": asdict(plan), "transect_length_m": transect_length_m(minutes)}
    (truth_dir / "block_truth.json").write_text(json.dumps(facts, indent=1))
    return facts


def swath_truth_maps(scene: Scene, track: Track, *, density_kg_m3: float = 1920.0, map_cell_m: float = 0.5):
    """The true 0.5 m maps of the cells a dive's swath covers (what a perfect survey would map; an
    xarray Dataset shaped like the dives' fused maps). Used by the block benchmark to isolate the
    geostatistics from the errors of the visual and acoustic stages."""
    import xarray as xr

    from .cruise import swath_cells

    cells = swath_cells(scene, track)
    f = int(round(map_cell_m / 0.1))
    bi, bj = np.floor_divide(cells["ix"], f), np.floor_divide(cells["iy"], f)
    i0, j0 = int(bi.min()), int(bj.min())
    shape = (int(bi.max()) - i0 + 1, int(bj.max()) - j0 + 1)
    flat = (bi - i0) * shape[1] + (bj - j0)
    size = shape[0] * shape[1]
    crust = cells["class"] == K.CRUST
    thickness = np.nan_to_num(cells["thickness_mm"].astype(float))
    n = np.bincount(flat, minlength=size)
    nc = np.bincount(flat, weights=crust, minlength=size)
    with np.errstate(invalid="ignore", divide="ignore"):
        maps = {"cover_pct": np.where(n > 0, 100 * nc / n, np.nan),
                "mass_kg_m2": np.where(n > 0, np.bincount(flat, weights=density_kg_m3 * thickness / 1000 * crust,
                                                          minlength=size) / n, np.nan),
                "thickness_mm": np.where(nc > 0, np.bincount(flat, weights=thickness * crust, minlength=size) / nc,
                                         np.nan),
                "crust_cells": nc, "cells": n.astype(float)}
    return xr.Dataset({k: (("x", "y"), v.reshape(shape)) for k, v in maps.items()},
                      coords={"x": (np.arange(shape[0]) + i0 + 0.5) * map_cell_m,
                              "y": (np.arange(shape[1]) + j0 + 0.5) * map_cell_m})
