"""The simulator's truth of what a processed store surveyed (shared by eval_fusion and eval_uncertainty).

The truth of a surveyed cell is its true class and crust thickness (normal to
the seafloor, as the simulator defines it). Its true mass per horizontal square
metre is density x thickness / cos(slope), the slope that of the scene's terrain
without its cm-scale texture at the cell centre: crust of normal thickness T on
ground tilted by the slope holds T / cos(slope) of crust over each horizontal
square metre (the vertical column, which fusion's mass uses since #14).
"""
from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np

SLOPE_STEP_M = 0.05          # central differences of the terrain elevation over +-5 cm (half a cell)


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
    from crustflow.simulate.truth import read_truth_table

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
    return {"cover_pct": 100 * crust.mean(), "thickness_mm": float(np.nanmean(rows[crust, 1])),
            "mass_t": float(config.density_kg_m3 * np.nansum(column_mm) / 1000 * cell_m2 / 1000),
            "mass_t_normal_thickness": float(config.density_kg_m3 * np.nansum(rows[crust, 1]) / 1000 * cell_m2 / 1000),
            "cells_with_truth": len(keys), "cells_surveyed": len(surveyed)}


def samples_truth(truth_dir: Path) -> dict[str, float]:
    """Each sample's true thickness (mm) by sample id."""
    samples = json.loads((Path(truth_dir) / "samples_truth.json").read_text())
    return dict(zip(samples["sample_id"], samples["thickness_mm_true"]))
