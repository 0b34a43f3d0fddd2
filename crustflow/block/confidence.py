"""Measured / indicated / inferred: the confidence class of each block cell.

Two rules (``block_class_rule``):

* ``variance`` (default): the kriging variance of mass per unit area relative to the structured sill (the
  variance the field would have with no data at all). At most ``block_measured_max_rel_var`` (0.5) the data
  explain at least half of the local variability: measured. At most ``block_indicated_max_rel_var`` (0.8):
  indicated. Beyond, the estimate is little more than the block mean: inferred.
* ``distance``: distance from the cell centre to the nearest datum, in shares of the variogram's practical
  range: measured within ``block_measured_max_range_frac`` (1/3), indicated within
  ``block_indicated_max_range_frac`` (1), inferred beyond.

No cell inside the polygon is left unclassified: ground far from every transect is inferred, and its tonnes
are the block mean times its area.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

MEASURED, INDICATED, INFERRED, OUTSIDE = 0, 1, 2, -1
CLASS_NAMES = ("measured", "indicated", "inferred")
CLASS_COLOURS = ("#1a9850", "#fee08b", "#d73027")


def classify_by_variance(variance: np.ndarray, sill: float, measured_max: float, indicated_max: float) -> np.ndarray:
    """Class codes from the kriging variance relative to ``sill`` (NaN variance: OUTSIDE)."""
    rel = variance / sill
    codes = np.where(rel <= measured_max, MEASURED, np.where(rel <= indicated_max, INDICATED, INFERRED))
    return np.where(np.isfinite(variance), codes, OUTSIDE).astype(np.int8)


def nearest_datum_m(tx: np.ndarray, ty: np.ndarray, data_x: np.ndarray, data_y: np.ndarray) -> np.ndarray:
    distance, _ = cKDTree(np.column_stack([data_x, data_y])).query(np.column_stack([tx, ty]))
    return distance


def classify_by_distance(distance_m: np.ndarray, range_m: float, measured_frac: float,
                         indicated_frac: float) -> np.ndarray:
    """Class codes from the distance to the nearest datum in shares of the practical range."""
    rel = distance_m / range_m
    codes = np.where(rel <= measured_frac, MEASURED, np.where(rel <= indicated_frac, INDICATED, INFERRED))
    return np.where(np.isfinite(distance_m), codes, OUTSIDE).astype(np.int8)
