"""The simulator's truth of what a processed store surveyed (shared by eval_fusion and eval_uncertainty).

Two truths of the tonnes: those of the surveyed cells themselves (``mass_t``), and those the surveyed
area would hold at the mean mass per square metre of the ground in a band around the tracks
(``mass_t_regional``: the ground the transects are a sample of, which is what a block bootstrap of the
window series speaks about).

The truth of a surveyed cell is its true class and crust thickness (normal to
the seafloor, as the simulator defines it). Its true mass per horizontal square
metre is density x thickness / cos(slope), the slope that of the scene's terrain
without its cm-scale texture at the cell centre: crust of normal thickness T on
ground tilted by the slope holds T / cos(slope) of crust over each horizontal
square metre (the vertical column, which fusion's mass uses since #14).

The density is the cruise's true one: the simulator's systematic draw when it made one
(``simulate_cruise(systematic_errors=True)``, recorded in ``scene.json``), else the config's.
"""
from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np

SLOPE_STEP_M = 0.05          # central differences of the terrain elevation over +-5 cm (half a cell)
REGION_HALF_WIDTH_M = 10.0   # the band around the tracks whose ground the transects sample


def surveyed_cells(store) -> set[tuple[int, int]]:
    """(ix, iy) of every valid (classified) cell of every dive of the store."""
    from crustflow.stages.visual import open_section_cells

    surveyed = set()
    for dive in store.dives():
        for k in range(store.sections(dive).sizes["section"]):
            cells = open_section_cells(store, dive, k)[["class_code"]].load()
            ok = cells.class_code.values >= 0
            surveyed |= set(zip(cells.ix.values[ok].tolist(), cells.iy.values[ok].tolist()))
    return surveyed


def scene_of(truth_dir: Path):
    """The simulator's scene, rebuilt from the truth folder's ``scene.json``."""
    from crustflow.simulate import Scene

    saved = json.loads((Path(truth_dir) / "scene.json").read_text())["scene"]
    names = {f.name for f in fields(Scene)}

    def as_tuple(v):
        return tuple(as_tuple(x) for x in v) if isinstance(v, list) else v

    return Scene(**{k: as_tuple(v) for k, v in saved.items() if k in names})


def cos_slope(scene, x, y) -> np.ndarray:
    """cos of the terrain slope at CRS positions (the scene's elevation without cm-scale texture)."""
    h = SLOPE_STEP_M
    zx = (scene.elevation(x + h, y, large=True) - scene.elevation(x - h, y, large=True)) / (2 * h)
    zy = (scene.elevation(x, y + h, large=True) - scene.elevation(x, y - h, large=True)) / (2 * h)
    return 1.0 / np.sqrt(1.0 + zx ** 2 + zy ** 2)


def surveyed_truth(store, truth_dir: Path, config) -> dict:
    """True cover (%), mean crust thickness (mm, normal to the seafloor) and tonnes (from the vertical column)
    of the store's surveyed cells, with the number of cells that have a truth."""
    from crustflow.simulate.systematic import read_systematic, true_density_kg_m3
    from crustflow.simulate.truth import read_truth_table

    density = true_density_kg_m3(truth_dir, config.density_kg_m3)
    draw = read_systematic(truth_dir)
    surveyed = surveyed_cells(store)
    table = {}
    for dive in store.dives():
        t = read_truth_table(truth_dir, dive, "cells")
        table.update(zip(zip(t["ix"].tolist(), t["iy"].tolist()), zip(t["class"].tolist(), t["thickness_mm"].tolist())))
    keys = [c for c in surveyed if c in table]
    rows = np.array([table[c] for c in keys])
    crust = rows[:, 0] == 0
    ij = np.array(keys, float)[crust]
    cos = cos_slope(scene_of(truth_dir), (ij[:, 0] + 0.5) * config.cell_size_m, (ij[:, 1] + 0.5) * config.cell_size_m)
    column_mm = rows[crust, 1] / cos
    cell_m2 = config.cell_size_m ** 2
    regional = regional_mass_kg_m2(store, truth_dir, config)
    return {"cover_pct": 100 * crust.mean(), "thickness_mm": float(np.nanmean(rows[crust, 1])),
            "mass_t": float(density * np.nansum(column_mm) / 1000 * cell_m2 / 1000),
            "mass_t_regional": float(regional * len(keys) * cell_m2 / 1000), "regional_kg_m2": regional,
            "mass_t_normal_thickness": float(density * np.nansum(rows[crust, 1]) / 1000 * cell_m2 / 1000),
            "cells_with_truth": len(keys), "cells_surveyed": len(surveyed), "density_kg_m3": density,
            **({"systematic": draw.as_dict()} if draw else {})}


def samples_truth(truth_dir: Path) -> dict[str, float]:
    """Each sample's true thickness (mm) by sample id."""
    samples = json.loads((Path(truth_dir) / "samples_truth.json").read_text())
    return dict(zip(samples["sample_id"], samples["thickness_mm_true"]))


def regional_mass_kg_m2(store, truth_dir: Path, config, half_width_m: float = REGION_HALF_WIDTH_M) -> float:
    """True mean mass per horizontal square metre (from the vertical column) of every cell within
    ``half_width_m`` of a dive's true track."""
    from scipy.spatial import cKDTree

    from crustflow.simulate.systematic import true_density_kg_m3
    from crustflow.simulate.truth import read_truth_table

    scene = scene_of(truth_dir)
    step = config.cell_size_m
    tracks = []
    for dive in store.dives():
        track = read_truth_table(truth_dir, dive, "track")
        x, y = np.asarray(track["x"], float), np.asarray(track["y"], float)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
        at = np.arange(0.0, s[-1], step)
        tracks.append(np.column_stack([np.interp(at, s, x), np.interp(at, s, y)]))
    along = np.concatenate(tracks)
    lo, hi = along.min(0) - half_width_m, along.max(0) + half_width_m
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], step) + step / 2, np.arange(lo[1], hi[1], step) + step / 2,
                         indexing="ij")
    near = cKDTree(along).query(np.column_stack([gx.ravel(), gy.ravel()]), distance_upper_bound=half_width_m)[0]
    cx, cy = gx.ravel()[np.isfinite(near)], gy.ravel()[np.isfinite(near)]
    cls, thickness_m, _ = scene.truth(cx, cy)
    column_m = np.where(cls == 0, thickness_m, 0.0) / cos_slope(scene, cx, cy)
    return float(true_density_kg_m3(truth_dir, config.density_kg_m3) * np.mean(column_m))
