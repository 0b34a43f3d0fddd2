"""The global cell grid shared by every dive and section (method.md §1): cell (i, j) holds the points with
``floor(x / size) == i`` and ``floor(y / size) == j``, so results of different sections and dives line up."""
from __future__ import annotations

from typing import Callable

import numpy as np

from .classes import INVALID


def cell_index(x: np.ndarray, y: np.ndarray, cell_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid indices (i, j) of the cells holding points (x, y)."""
    return np.floor(np.asarray(x) / cell_size_m).astype(np.int64), np.floor(np.asarray(y) / cell_size_m).astype(np.int64)


def cell_classifier(ix: np.ndarray, iy: np.ndarray, codes: np.ndarray, cell_size_m: float) -> Callable:
    """(x, y) -> class code of the cell holding each point (``INVALID`` where the cell is unknown; where a cell
    is given twice, its last code)."""
    keys, known = _cell_keys(np.asarray(ix, np.int64), np.asarray(iy, np.int64))
    order = np.argsort(keys[known], kind="stable")
    keys, codes = keys[known][order], np.asarray(codes)[known][order].astype(np.int8)
    last = np.r_[keys[1:] != keys[:-1], True] if len(keys) else np.zeros(0, bool)
    keys, codes = keys[last], codes[last]

    def classify(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        wanted, inside = _cell_keys(*cell_index(x, y, cell_size_m))     # one search of the sorted cells (#18)
        if len(keys) == 0:
            return np.full(wanted.shape, INVALID, np.int8)
        at = np.minimum(np.searchsorted(keys, wanted), len(keys) - 1)
        return np.where(inside & (keys[at] == wanted), codes[at], INVALID).astype(np.int8)

    return classify


CELL_KEY_LIMIT = 1 << 31         # cells with an index beyond +-2^31 (214,748 km at 0.1 m) are none: INVALID


def _cell_keys(ix: np.ndarray, iy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One int64 per cell (i, j), the same for the same cell, and whether |i| and |j| are under 2^31 (the
    index of a point that is not finite is not)."""
    inside = (ix > -CELL_KEY_LIMIT) & (ix < CELL_KEY_LIMIT) & (iy > -CELL_KEY_LIMIT) & (iy < CELL_KEY_LIMIT)
    return np.where(inside, ((ix + CELL_KEY_LIMIT) << 32) | (iy + CELL_KEY_LIMIT), 0), inside
