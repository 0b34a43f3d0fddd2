"""The visual stage over the store: a section's points in, its classified cells out (thesis 3.2).

Also the cells of a whole dive and their labels, for training.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr
from scipy.spatial import cKDTree

from ..classes import UNLABELLED
from ..config import Config
from ..errors import CrustflowError
from ..grid import cell_index
from ..io.labels import Labels, parse_labels
from ..sections import piece_range
from ..store import CruiseStore
from ..visual.classifier import SvmModel
from ..visual.classify import classify_cells, percent_cover
from ..visual.features import IMAGE, cell_features


def dive_track(store: CruiseStore, dive: str):
    """(k-d tree of the logged track's x/y, along-track distance of each fix), built once per dive and process."""
    def build():
        nav = store.nav_track(dive)
        return cKDTree(np.column_stack([nav["x"].values, nav["y"].values])), nav["along_track_m"].values

    return store.memo(("track-tree", store.nav_part(dive)), build)


def section_cells(store: CruiseStore, dive: str, section: int, config: Config | None = None,
                  track=None) -> xr.Dataset:
    """Cells owned by one section, with their features.

    A cell belongs to the section whose along-track range holds the nearest
    navigation fix to the cell centre, so every cell of a dive is computed
    once and whole (its points are read from a margin around the section's
    time range).
    """
    config = config or store.config()
    sections = store.sections(dive)
    t0 = float(sections["t_start"][section]) - config.section_margin_s
    t1 = float(sections["t_end"][section]) + config.section_margin_s
    points = store.point_arrays(dive, t0, t1, ["x", "y", "z", "red", "green", "blue", "time"])
    tree, along = track or dive_track(store, dive)
    s_start, s_end = piece_range(sections["s_start_m"].values, sections["s_end_m"].values, section)

    def owned(x: np.ndarray, y: np.ndarray):
        """The cells whose nearest fix lies in the section, and their along-track distance."""
        s = along[tree.query(np.column_stack([x, y]))[1]] if len(x) else np.empty(0)
        mine = np.flatnonzero((s >= s_start) & (s < s_end))
        return mine, {"along_track_m": (s[mine], {})}

    if points is None:
        points = {**{name: np.empty(0) for name in ("x", "y", "z", "time")},
                  **{name: np.empty(0, np.uint8) for name in ("red", "green", "blue")}}
    cells = cell_features(*(points[name] for name in ("x", "y", "z", "red", "green", "blue")), config=config,
                          keep=owned)
    cells = _flag_colourless(cells, points, store.colourless_spans(dive), config)
    cells.attrs.update({"dive": dive, "section_id": str(sections["section_id"].values[section]), **config.as_record()})
    cells.attrs["config"] = dict(cells.attrs["config"])
    return cells


def _flag_colourless(cells: xr.Dataset, points: dict[str, np.ndarray], spans: list[tuple[float, float]],
                     config: Config) -> xr.Dataset:
    """Colour features (f5-f13) NaN in every cell holding points (``x``, ``y``, ``time`` arrays) of a tile without
    colour: its stored colour is zeros, not a measurement; such cells cannot be classified by a model that needs
    colour (docs/formats.md)."""
    time = points["time"]
    if not spans or len(time) == 0:
        return cells
    colourless = np.zeros(len(time), bool)
    for t_min, t_max in spans:
        colourless |= (time >= t_min) & (time <= t_max)
    if not colourless.any():
        return cells
    ix, iy = cell_index(points["x"][colourless], points["y"][colourless], config.cell_size_m)
    hit = np.isin(cells.ix.values.astype(np.int64) * (1 << 32) + cells.iy.values.astype(np.int64),
                  ix.astype(np.int64) * (1 << 32) + iy.astype(np.int64))
    cells = cells.copy()
    for name in IMAGE:
        cells[name] = cells[name].where(~xr.DataArray(hit, dims="cell"))
    cells.attrs["colour_unavailable_cells"] = int(hit.sum())
    cells.attrs["colour_note"] = (f"{int(hit.sum())} cells hold points of tiles without colour: their colour features "
                                  "(f5-f13) are unavailable, and a model that uses them leaves these cells unclassified")
    return cells


def dive_cells(store: CruiseStore, dive: str, config: Config | None = None) -> xr.Dataset:
    """All cells of a dive (the concatenation of its sections)."""
    config = config or store.config()
    track = dive_track(store, dive)
    parts = [section_cells(store, dive, k, config, track) for k in range(store.n_sections(dive))]
    out = xr.concat(parts, dim="cell", combine_attrs="drop_conflicts")
    out.attrs.pop("section_id", None)
    return out


def label_cells(cells: xr.Dataset, labels: Labels | dict | None) -> np.ndarray:
    """Label of the polygon holding each cell centre (UNLABELLED where none)."""
    if labels is None:
        return np.full(cells.sizes["cell"], UNLABELLED, np.int8)
    if isinstance(labels, dict):
        labels = parse_labels(labels, "labels (store)")
    return labels.label_points(cells.x.values, cells.y.values)


def labelled_cells(store: CruiseStore, dive: str) -> tuple[xr.Dataset, np.ndarray]:
    """All cells of a labelled dive and their labels."""
    doc = store.labels_geojson(dive)
    if doc is None:
        raise CrustflowError(f"{store.path}: dive {dive!r} has no labels.geojson; train on a labelled dive")
    cells = dive_cells(store, dive)
    return cells, label_cells(cells, doc)


def open_section_cells(store: CruiseStore, dive: str, section: int) -> xr.Dataset:
    """A section's classified cells, loaded."""
    return store.open_section_result(dive, "visual", section)


def run(store: CruiseStore, dive: str, section: int, config: Config, model: SvmModel, inputs: dict) -> dict[str, Any]:
    """The visual stage of one section: features, classes (with probabilities for calibrated models), written."""
    cells = classify_cells(section_cells(store, dive, section, config), model,
                           probabilities=model.calibration_coef is not None)     # models from `train` are calibrated
    store.write_section_result(cells, dive, "visual", section)
    return {"cells": int(cells.sizes["cell"]), "valid": int(cells.valid.sum()), "cover_pct": percent_cover(cells)}
