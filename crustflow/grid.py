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
    """(x, y) -> class code of the cell holding each point (``INVALID`` where the cell is unknown)."""
    lookup = dict(zip(zip(np.asarray(ix).tolist(), np.asarray(iy).tolist()), np.asarray(codes).tolist()))

    def classify(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        cx, cy = cell_index(x, y, cell_size_m)
        return np.array([lookup.get(key, INVALID) for key in zip(cx.tolist(), cy.tolist())], np.int8)

    return classify
