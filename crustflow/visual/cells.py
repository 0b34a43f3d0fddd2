"""Cells of a section, or of a whole dive, from the store; labels from labels.geojson."""
from __future__ import annotations

import numpy as np
import xarray as xr

from ..config import Config
from ..io.labels import UNLABELLED, Labels
from ..io.store import CruiseStore
from .features import cell_features


def dive_track(store: CruiseStore, dive: str):
    """(k-d tree of the logged track's x/y, along-track distance of each fix), read once per dive."""
    from scipy.spatial import cKDTree

    nav = store.nav_track(dive)
    return cKDTree(np.column_stack([nav["x"].values, nav["y"].values])), nav["along_track_m"].values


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
    points = store.points(dive, t0, t1)
    if points is None or points.sizes["point"] == 0:
        cells = cell_features(*(np.empty(0),) * 3, *(np.empty(0, np.uint8),) * 3, config=config)
    else:
        cells = cell_features(*(points[name].values for name in ("x", "y", "z", "red", "green", "blue")), config=config)
    tree, along = track or dive_track(store, dive)
    _, nearest = tree.query(np.column_stack([cells.x.values, cells.y.values])) if cells.sizes["cell"] else (None, np.empty(0, int))
    s = along[nearest] if cells.sizes["cell"] else np.empty(0)
    s_start, s_end = float(sections["s_start_m"][section]), float(sections["s_end_m"][section])
    last = section == sections.sizes["section"] - 1
    owned = (s >= s_start) & ((s < s_end) | last)
    cells = cells.isel(cell=np.flatnonzero(owned))
    cells = cells.assign_coords(along_track_m=("cell", s[owned]))
    cells.attrs.update({"dive": dive, "section_id": str(sections["section_id"].values[section]), **config.as_record()})
    cells.attrs["config"] = dict(cells.attrs["config"])
    return cells


def dive_cells(store: CruiseStore, dive: str, config: Config | None = None) -> xr.Dataset:
    """All cells of a dive (the concatenation of its sections)."""
    config = config or store.config()
    n = store.sections(dive).sizes["section"]
    track = dive_track(store, dive)
    parts = [section_cells(store, dive, k, config, track) for k in range(n)]
    out = xr.concat(parts, dim="cell", combine_attrs="drop_conflicts")
    out.attrs.pop("section_id", None)
    return out


def label_cells(cells: xr.Dataset, labels: Labels | dict | None) -> np.ndarray:
    """Label of the polygon holding each cell centre (UNLABELLED where none, formats.md)."""
    if labels is None:
        return np.full(cells.sizes["cell"], UNLABELLED, np.int8)
    if isinstance(labels, dict):
        labels = labels_from_geojson(labels)
    return labels.label_points(cells.x.values, cells.y.values)


def labels_from_geojson(doc: dict) -> Labels:
    from ..io.labels import parse_labels

    return parse_labels(doc, "labels (store)")
